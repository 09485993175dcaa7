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

# Kernels: kernels/*.cl and the shared header are embedded into the library at build time.
file(GLOB PPRT_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/kernels/*.cl ${CMAKE_SOURCE_DIR}/kernels/*.h)
set(PPRT_EMBEDDED_CPP ${CMAKE_BINARY_DIR}/kernels_embedded.cpp)
add_custom_command(OUTPUT ${PPRT_EMBEDDED_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${PPRT_EMBEDDED_CPP} "-DSOURCES=${PPRT_KERNEL_SOURCES}"
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${PPRT_KERNEL_SOURCES} ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels")

add_subdirectory(lib)
if(PPRT_BUILD_APPS)
  add_subdirectory(apps)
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
configure_file(cmake/pprt.pc.in ${CMAKE_BINARY_DIR}/pprt.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/pprt.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
