find_package(Catch2 REQUIRED)
add_library(pprt_catch_main STATIC catch_main.cpp)
target_link_libraries(pprt_catch_main PUBLIC Catch2::Catch2)
add_library(pprt_test_support STATIC support.cpp)
target_link_libraries(pprt_test_support PUBLIC pprt_scene pprt_catch_main)
target_compile_definitions(pprt_test_support PRIVATE PPRT_TEST_DATA_DIR="${CMAKE_SOURCE_DIR}/../shared/data")

# Every tests/test_*.cpp is one Catch2 executable and one ctest entry. test_<module>*.cpp links only
# that stage's module (pprt_sphere, pprt_scene, pprt_envmap, pprt_io) when one exists, else
# everything (pprt_core), so numeric tests reach the stages directly.
file(GLOB PPRT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${PPRT_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "^test_([a-z]+).*" "pprt_\\1" module ${name})
  if(NOT TARGET ${module} OR module STREQUAL "pprt_core")
    set(module pprt_core)
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ${module} pprt_test_support)
  target_compile_options(${name} PRIVATE ${PPRT_WARNINGS})
  target_compile_definitions(${name} PRIVATE PPRT_TEST_DATA_DIR="${CMAKE_SOURCE_DIR}/../shared/data"
    PPRT_TESTS_DIR="${CMAKE_CURRENT_SOURCE_DIR}" PPRT_BINARY_DIR="${CMAKE_BINARY_DIR}")
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "POCL_MAX_PTHREAD_COUNT=2" TIMEOUT 600)
endforeach()

# pprt.h must be valid C99 on its own.
add_library(pprt_api_c99 OBJECT api_c99.c)
target_include_directories(pprt_api_c99 PRIVATE ${CMAKE_SOURCE_DIR}/include ${CMAKE_BINARY_DIR}/include)
set_target_properties(pprt_api_c99 PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(pprt_api_c99 PRIVATE -Wall -Wextra -pedantic -Werror)

# CLI end-to-end and install tests are shell scripts under tests/. They read real data from
# $PPRT_DATA_DIR at test time, defaulting to ../shared/data next to the source tree.
if(DEFINED ENV{PPRT_DATA_DIR})
  set(PPRT_SHELL_DATA_DIR "$ENV{PPRT_DATA_DIR}")
else()
  get_filename_component(PPRT_SHELL_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" ABSOLUTE)
endif()
set(PPRT_SHELL_TESTS "")
if(TARGET pprt_cli)
  file(GLOB PPRT_SHELL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli_*.sh)
endif()
foreach(script ${PPRT_SHELL_TESTS})
  get_filename_component(name ${script} NAME_WE)
  add_test(NAME ${name} COMMAND bash ${script})
  set_tests_properties(${name} PROPERTIES TIMEOUT 900 ENVIRONMENT
    "PPRT_BIN=$<TARGET_FILE_DIR:pprt_cli>;PPRT_SOURCE_DIR=${CMAKE_SOURCE_DIR};PPRT_BUILD_DIR=${CMAKE_BINARY_DIR};POCL_MAX_PTHREAD_COUNT=2;PPRT_DATA_DIR=${PPRT_SHELL_DATA_DIR}")
endforeach()
