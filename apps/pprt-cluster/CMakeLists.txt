# pprt-cluster: the MPI bake (run with mpiexec), and its helper commands.
add_executable(pprt-cluster main.cpp)
target_link_libraries(pprt-cluster PRIVATE pprt_cluster CLI11::CLI11)
target_compile_options(pprt-cluster PRIVATE ${PPRT_WARNINGS})
install(TARGETS pprt-cluster RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
