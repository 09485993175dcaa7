# Builds libpprt from the enclosing source tree and installs it into the Python package `pprt`
# (next to the ctypes module that loads it). Driven by scikit-build-core: pip install ./bindings/python
#
# The main project is built as an ExternalProject rather than add_subdirectory(): its CMake code
# uses CMAKE_SOURCE_DIR for its own paths, so it must be the top-level project of its build.
cmake_minimum_required(VERSION 3.18)
project(pprt_python LANGUAGES C CXX)
include(ExternalProject)

get_filename_component(PPRT_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
if(NOT EXISTS "${PPRT_ROOT}/include/pprt/pprt.h" OR NOT EXISTS "${PPRT_ROOT}/lib/CMakeLists.txt")
  message(FATAL_ERROR "pprt's source tree is not at ${PPRT_ROOT}. Build the bindings from a checkout "
                      "(pip install ./bindings/python), not from an sdist.")
endif()

# The library's major version names its file (libpprt.so.<major>, its SONAME).
file(STRINGS "${PPRT_ROOT}/CMakeLists.txt" _pprt_project REGEX "^project\\(pprt VERSION")
string(REGEX MATCH "VERSION ([0-9]+)\\." _m "${_pprt_project}")
if(_m STREQUAL "")
  message(FATAL_ERROR "cannot read pprt's version from ${PPRT_ROOT}/CMakeLists.txt")
endif()
set(PPRT_SONAME "libpprt.so.${CMAKE_MATCH_1}")
set(PPRT_VIEW_SONAME "libpprt_view.so.${CMAKE_MATCH_1}")  # the viewer (pprt.view), next to it

# Parallel jobs for the library build: $CMAKE_BUILD_PARALLEL_LEVEL, else every core.
if(DEFINED ENV{CMAKE_BUILD_PARALLEL_LEVEL} AND NOT "$ENV{CMAKE_BUILD_PARALLEL_LEVEL}" STREQUAL "")
  set(PPRT_JOBS "$ENV{CMAKE_BUILD_PARALLEL_LEVEL}")
else()
  include(ProcessorCount)
  ProcessorCount(PPRT_JOBS)
  if(PPRT_JOBS EQUAL 0)
    set(PPRT_JOBS 2)
  endif()
endif()

set(PPRT_LIB_BINARY_DIR "${CMAKE_CURRENT_BINARY_DIR}/libpprt-build")
set(PPRT_STAGED "${CMAKE_CURRENT_BINARY_DIR}/stage/${PPRT_SONAME}")
set(PPRT_VIEW_STAGED "${CMAKE_CURRENT_BINARY_DIR}/stage/${PPRT_VIEW_SONAME}")
ExternalProject_Add(libpprt
  SOURCE_DIR "${PPRT_ROOT}"
  BINARY_DIR "${PPRT_LIB_BINARY_DIR}"
  CMAKE_ARGS
    -DCMAKE_BUILD_TYPE=Release
    -DCMAKE_C_COMPILER=${CMAKE_C_COMPILER}
    -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
    -DPPRT_BUILD_TESTS=OFF
    -DPPRT_BUILD_APPS=OFF
    -DPPRT_BUILD_CLUSTER=OFF
    -DPPRT_WERROR=OFF
  BUILD_COMMAND ${CMAKE_COMMAND} --build "${PPRT_LIB_BINARY_DIR}" --target pprt pprt_view --parallel ${PPRT_JOBS}
  # `cmake -E copy` follows the libpprt.so.N -> libpprt.so.N.M.P symlink: the wheel gets one real file.
  INSTALL_COMMAND ${CMAKE_COMMAND} -E copy "${PPRT_LIB_BINARY_DIR}/lib/${PPRT_SONAME}" "${PPRT_STAGED}"
          COMMAND ${CMAKE_COMMAND} -E copy "${PPRT_LIB_BINARY_DIR}/lib/view/${PPRT_VIEW_SONAME}" "${PPRT_VIEW_STAGED}"
  BUILD_ALWAYS ON
  USES_TERMINAL_BUILD ON)

install(FILES "${PPRT_STAGED}" "${PPRT_VIEW_STAGED}" DESTINATION pprt)
