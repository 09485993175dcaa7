cmake_minimum_required(VERSION 3.18)
project(pprt VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_C_STANDARD 99)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PPRT_WERROR "Treat warnings as errors" OFF)
option(PPRT_BUILD_TESTS "Build the Catch2 tests" ON)
option(PPRT_BUILD_APPS "Build the command-line tools" ON)
option(PPRT_BUILD_CLUSTER "Build pprt-cluster (MPI)" ON)
option(PPRT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

# Instruction set of the host code (the trace's packet set-up, cell classification, row merging):
# AUTO builds for x86-64-v3 (AVX2, FMA; Haswell and Zen or later) when the building machine has
# it, NONE for the compiler's default target; anything else is passed as -march=VALUE (native,
# x86-64-v4, ...). Bunny, progressive level 3: ~3% faster with x86-64-v3 (docs/bench). Floating-
# point contraction stays off whatever the choice, so every build gives the same bits.
# OpenCL kernels are compiled by the device's own compiler at run time and are not affected.
set(PPRT_SIMD "AUTO" CACHE STRING "Host instruction set: AUTO, NONE or a -march value")
add_compile_options(-ffp-contract=off)
set(PPRT_MARCH "")
if(PPRT_SIMD STREQUAL "AUTO")
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$" AND NOT CMAKE_CROSSCOMPILING)
    try_run(PPRT_HOST_V3_RUN PPRT_HOST_V3_COMPILE ${CMAKE_BINARY_DIR}/simd_check
      ${CMAKE_SOURCE_DIR}/cmake/host_x86_64_v3.c)
    if(PPRT_HOST_V3_COMPILE AND PPRT_HOST_V3_RUN EQUAL 0)
      set(PPRT_MARCH "x86-64-v3")
    endif()
  endif()
elseif(NOT PPRT_SIMD STREQUAL "NONE")
  set(PPRT_MARCH "${PPRT_SIMD}")
endif()
if(PPRT_MARCH)
  add_compile_options(-march=${PPRT_MARCH})
endif()
message(STATUS "pprt host code: -march=${PPRT_MARCH} (PPRT_SIMD=${PPRT_SIMD})")

set(PPRT_WARNINGS -Wall -Wextra -Wno-unused-parameter)
if(PPRT_WERROR)
  list(APPEND PPRT_WARNINGS -Werror)
endif()
if(PPRT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
find_package(OpenCL REQUIRED)
find_package(embree 3 REQUIRED)
find_package(OpenMesh REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)

configure_file(include/pprt/pprt_version.h.in ${CMAKE_BINARY_DIR}/include/pprt/pprt_version.h @ONLY)

add_subdirectory(lib)
if(PPRT_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(PPRT_BUILD_APPS)
  add_subdirectory(bench)
endif()
if(PPRT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# Installation: header, versioned shared library, CMake package, pkg-config file.
include(CMakePackageConfigHelpers)
install(DIRECTORY include/pprt DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.h" PATTERN "*.hpp")
install(FILES ${CMAKE_BINARY_DIR}/include/pprt/pprt_version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/pprt)
install(EXPORT pprtTargets NAMESPACE pprt:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pprt)
configure_package_config_file(cmake/pprtConfig.cmake.in ${CMAKE_BINARY_DIR}/pprtConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pprt)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/pprtConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_BINARY_DIR}/pprtConfig.cmake ${CMAKE_BINARY_DIR}/pprtConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/pprt)
# pprt.pc finds its prefix relative to itself, so an installed tree can be moved.
file(RELATIVE_PATH PPRT_PC_UP "/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/")
configure_file(cmake/pprt.pc.in ${CMAKE_BINARY_DIR}/pprt.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/pprt.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
