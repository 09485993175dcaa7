# The MPI cluster layer (docs/cluster.md): its own static target on top of the engine, so the core
# library (libpprt, pprt_core) never links MPI.
find_package(MPI REQUIRED COMPONENTS CXX)
file(GLOB PPRT_CLUSTER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pprt_cluster STATIC ${PPRT_CLUSTER_SOURCES})
target_link_libraries(pprt_cluster PUBLIC pprt_core MPI::MPI_CXX ZLIB::ZLIB Threads::Threads
  nlohmann_json::nlohmann_json)
target_compile_options(pprt_cluster PRIVATE ${PPRT_WARNINGS})
# Tests that need the cluster layer compile only where it is built.
target_compile_definitions(pprt_cluster PUBLIC PPRT_HAVE_CLUSTER=1)
set_target_properties(pprt_cluster PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
