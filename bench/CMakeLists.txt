# Benchmarks: commands that print figures and write CSV (not timed tests). They may use internals.
add_executable(pprt-bench bench_core.cpp)
target_link_libraries(pprt-bench PRIVATE pprt_core)
target_compile_options(pprt-bench PRIVATE ${PPRT_WARNINGS})
