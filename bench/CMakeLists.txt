# Benchmarks: commands that print figures and write CSV (not timed tests). They may use internals.
add_executable(pprt-bench bench_core.cpp)
target_link_libraries(pprt-bench PRIVATE pprt_core)
target_compile_options(pprt-bench PRIVATE ${PPRT_WARNINGS})
add_executable(pprt-bench-trace bench_trace.cpp)
target_link_libraries(pprt-bench-trace PRIVATE pprt_core)
target_compile_options(pprt-bench-trace PRIVATE ${PPRT_WARNINGS})
add_executable(pprt-bench-skips bench_skips.cpp)
target_link_libraries(pprt-bench-skips PRIVATE pprt_core)
target_compile_options(pprt-bench-skips PRIVATE ${PPRT_WARNINGS})
add_executable(pprt-bench-progressive bench_progressive.cpp)
target_link_libraries(pprt-bench-progressive PRIVATE pprt_core)
target_compile_options(pprt-bench-progressive PRIVATE ${PPRT_WARNINGS})
# Run time against error (issue 7): reference, sweep, CSV + markdown under docs/ (plot_time_vs_error.py
# draws the PNG). Long: not a test. The reference tracer is in the tools library.
add_executable(pprt-time-vs-error time_vs_error.cpp)
target_link_libraries(pprt-time-vs-error PRIVATE pprt_tools)
target_compile_options(pprt-time-vs-error PRIVATE ${PPRT_WARNINGS})
# pprt-cluster (issue 5): MPI runs on this machine, the model's error, broadcasts, P = 1..4, the paper's
# cluster predicted; writes docs/cluster_bench.md. Long: a target to run by hand, not a test.
if(TARGET pprt-cluster)
  add_custom_target(cluster-bench COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cluster_bench.sh ${CMAKE_BINARY_DIR}
    DEPENDS pprt-cluster USES_TERMINAL)
  # MPI_Bcast timing for the emulated cluster (bench/netcluster.sh, docs/netcluster.md).
  find_package(MPI REQUIRED COMPONENTS C)
  add_executable(pprt-bcast-bench bcast_bench.c)
  target_link_libraries(pprt-bcast-bench PRIVATE MPI::MPI_C)
endif()
# Compact transports (issue 20): size against relight error and relight time per frame; CSV, and
# bench/plot_compress.py for the plot.
add_executable(pprt-bench-compress bench_compress.cpp)
target_link_libraries(pprt-bench-compress PRIVATE pprt_core)
target_compile_options(pprt-bench-compress PRIVATE ${PPRT_WARNINGS})
