find_package(CLI11 REQUIRED)
# The CLI calls the C API only: pprt.h/pprt.hpp, the viewer's pprt_view.h and the tools' C header
# (lib/tools/pprt_tools.h: pictures, captions, the reference tracer, the measurement switches). The
# tools are not part of libpprt.so, so the CLI links them and, through them, the engine statically;
# the viewer's objects are linked in too (lib/view/CMakeLists.txt), not libpprt_view.so, which
# would bring a second engine.
file(GLOB PPRT_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pprt/*.cpp)
add_executable(pprt_cli ${PPRT_CLI_SOURCES})
set_target_properties(pprt_cli PROPERTIES OUTPUT_NAME pprt)
target_link_libraries(pprt_cli PRIVATE pprt_tools pprt_view_objects CLI11::CLI11 nlohmann_json::nlohmann_json Threads::Threads)
target_compile_options(pprt_cli PRIVATE ${PPRT_WARNINGS})
install(TARGETS pprt_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
if(PPRT_BUILD_CLUSTER AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/pprt-cluster/CMakeLists.txt)
  add_subdirectory(pprt-cluster)
endif()
