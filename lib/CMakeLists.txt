# The core library, one static module per stage (so each stage and its tests build on their own),
# combined into the shared library libpprt. The MPI cluster layer (lib/cluster) is its own target.
# Kernels: kernels/*.cl and the shared header are embedded into the library at build time.
file(GLOB PPRT_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/kernels/*.cl ${CMAKE_SOURCE_DIR}/kernels/*.h)
set(PPRT_EMBEDDED_CPP ${CMAKE_CURRENT_BINARY_DIR}/kernels_embedded.cpp)
string(REPLACE ";" "|" PPRT_KERNEL_SOURCES_ARG "${PPRT_KERNEL_SOURCES}")
add_custom_command(OUTPUT ${PPRT_EMBEDDED_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${PPRT_EMBEDDED_CPP} "-DSOURCES=${PPRT_KERNEL_SOURCES_ARG}"
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${PPRT_KERNEL_SOURCES} ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels" VERBATIM)

function(pprt_module name)
  cmake_parse_arguments(M "" "" "DIRS;LINKS;EXTRA" ${ARGN})
  set(globs "")
  foreach(d ${M_DIRS})
    list(APPEND globs ${CMAKE_CURRENT_SOURCE_DIR}/${d}/*.cpp)
  endforeach()
  file(GLOB srcs CONFIGURE_DEPENDS ${globs})
  if(NOT srcs AND NOT M_EXTRA)
    # A stage with no sources yet still gets a (empty) target, so the others build.
    set(stub ${CMAKE_CURRENT_BINARY_DIR}/${name}_empty.cpp)
    file(WRITE ${stub} "// empty stage\n")
    set(srcs ${stub})
  endif()
  add_library(${name} STATIC ${srcs} ${M_EXTRA})
  target_include_directories(${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/lib>
    $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${CMAKE_BINARY_DIR}/include>
    $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/kernels>)
  target_compile_options(${name} PRIVATE ${PPRT_WARNINGS})
  target_compile_definitions(${name} PUBLIC CL_TARGET_OPENCL_VERSION=120
    PPRT_SOURCE_KERNEL_DIR="${CMAKE_SOURCE_DIR}/kernels")
  target_link_libraries(${name} PUBLIC ${M_LINKS})
  set_target_properties(${name} PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
endfunction()

pprt_module(pprt_base DIRS core LINKS Threads::Threads nlohmann_json::nlohmann_json)
pprt_module(pprt_sphere DIRS sphere LINKS pprt_base)
pprt_module(pprt_scene DIRS scene LINKS pprt_base OpenMeshCore)
pprt_module(pprt_envmap DIRS envmap LINKS pprt_sphere OpenEXR::OpenEXR PkgConfig::STB)
pprt_module(pprt_compact DIRS compact LINKS pprt_base)
pprt_module(pprt_io DIRS io LINKS pprt_compact ZLIB::ZLIB)
# sh (SH exports) sits in the engine: its C API tests need the whole library.
pprt_module(pprt_engine DIRS device visibility transport progressive sh api
  EXTRA ${PPRT_EMBEDDED_CPP}
  LINKS pprt_sphere pprt_scene pprt_envmap pprt_io OpenCL::OpenCL embree)

# Everything, for tests and internal tools.
add_library(pprt_core INTERFACE)
target_link_libraries(pprt_core INTERFACE pprt_engine)

# The tools (lib/tools/pprt_tools.h): pictures, text, image writers, the reference path tracer and the
# bake's measurement switches, for the CLI, pprt-cluster, the benchmarks and the tests. Static and not
# installed: none of it is libpprt's ABI. It links the engine statically because the renderer and the
# reference tracer read the scene and environment internals.
# Only what uses them builds them: the Python wheel (no apps, no tests) needs no FreeType.
if(PPRT_BUILD_APPS OR PPRT_BUILD_TESTS)
  pkg_check_modules(FREETYPE REQUIRED IMPORTED_TARGET freetype2)
  pprt_module(pprt_tools DIRS tools
    LINKS pprt_engine OpenEXR::OpenEXR PkgConfig::STB PkgConfig::FREETYPE)
endif()

# The public shared library: only pprt* symbols are exported (linker version script); the tools'
# pprt* functions live in pprt_tools, not in this library.
add_library(pprt SHARED api/export.c)
target_link_libraries(pprt PRIVATE -Wl,--whole-archive pprt_engine -Wl,--no-whole-archive pprt_engine)
target_link_options(pprt PRIVATE -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/pprt.map)
target_include_directories(pprt PUBLIC
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(pprt PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pprt.map)
install(TARGETS pprt EXPORT pprtTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

if(PPRT_BUILD_CLUSTER AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/cluster/CMakeLists.txt)
  add_subdirectory(cluster)
endif()
add_subdirectory(view)
