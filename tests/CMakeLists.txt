# Where the real data lives for the data suite: $PPRT_DATA_DIR at configure time, else ../shared/data
# next to the source tree. The core suite never reads it.
if(DEFINED ENV{PPRT_DATA_DIR})
  set(PPRT_SUITE_DATA_DIR "$ENV{PPRT_DATA_DIR}")
else()
  get_filename_component(PPRT_SUITE_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" ABSOLUTE)
endif()
# Runs a data-suite entry, or reports it skipped (exit 77) when the data is absent.
set(PPRT_DATA_SUITE ${CMAKE_CURRENT_SOURCE_DIR}/data_suite.sh)

find_package(Catch2 REQUIRED)
add_library(pprt_catch_main STATIC catch_main.cpp)
target_link_libraries(pprt_catch_main PUBLIC Catch2::Catch2)
add_library(pprt_test_shapes STATIC shapes.cpp)
target_link_libraries(pprt_test_shapes PUBLIC pprt_scene PRIVATE OpenMeshCore)
# OpenMesh's property vectors trip GCC 12's -Wmaybe-uninitialized inside its own headers.
target_compile_options(pprt_test_shapes PRIVATE ${PPRT_WARNINGS} -Wno-maybe-uninitialized)
add_library(pprt_test_support STATIC support.cpp)
target_link_libraries(pprt_test_support PUBLIC pprt_test_shapes pprt_catch_main)
# The CLI tests' mesh maker (tests/make_mesh.cpp): bakes files the suite wrote itself.
# tests/cli_cluster.sh preloads it into pprt-cluster: MPI calls from a helper thread are counted
# (pprt-cluster asks for MPI_THREAD_FUNNELED).
if(TARGET pprt-cluster)
  find_package(MPI REQUIRED COMPONENTS C)
  add_library(pprt_mpi_thread_check SHARED mpi_thread_check.c)
  target_link_libraries(pprt_mpi_thread_check PRIVATE MPI::MPI_C Threads::Threads)
  set_target_properties(pprt_mpi_thread_check PROPERTIES C_STANDARD 11)
endif()
add_executable(pprt-test-mesh make_mesh.cpp)
target_link_libraries(pprt-test-mesh PRIVATE pprt_test_shapes)
target_compile_options(pprt-test-mesh PRIVATE ${PPRT_WARNINGS})
target_compile_definitions(pprt_test_support PRIVATE PPRT_TEST_DATA_DIR="${PPRT_SUITE_DATA_DIR}")

# Every tests/test_*.cpp is one Catch2 executable. test_<module>*.cpp links only that stage's module
# (pprt_sphere, pprt_scene, pprt_envmap, pprt_io) when one exists, else everything (pprt_core), so
# numeric tests reach the stages directly; a file that includes a tools/ header links pprt_tools.
# Each executable gives two ctest entries:
#   <name>        the cases not tagged [data]: the core suite, which makes everything it reads;
#   <name>_data   the cases tagged [data], which read the public files under PPRT_DATA_DIR: reported
#                 skipped by ctest (SKIP_RETURN_CODE 77) when that folder is absent (label "data").
# Cases tagged [no-sanitizer] measure what a sanitizer changes (RSS, address-space limits) and are
# left out of PPRT_SANITIZE builds, which list them (scripts/test-sanitizers.sh prints the list).
file(GLOB PPRT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
set(PPRT_SANITIZER_EXCLUDED "")
foreach(src ${PPRT_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(name STREQUAL "test_cluster" AND NOT TARGET pprt_cluster)
    continue()  # the cluster layer is not built (PPRT_BUILD_CLUSTER=OFF)
  endif()
  string(REGEX REPLACE "^test_([a-z]+).*" "pprt_\\1" module ${name})
  if(NOT TARGET ${module} OR module STREQUAL "pprt_core")
    set(module pprt_core)
  endif()
  file(READ ${src} body)
  if(body MATCHES "#include \"tools/")
    set(module pprt_tools)  # the tools library (lib/tools) and, through it, the engine
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ${module} pprt_test_support)
  target_compile_options(${name} PRIVATE ${PPRT_WARNINGS})
  target_compile_definitions(${name} PRIVATE PPRT_TEST_DATA_DIR="${PPRT_SUITE_DATA_DIR}"
    PPRT_TESTS_DIR="${CMAKE_CURRENT_SOURCE_DIR}" PPRT_BINARY_DIR="${CMAKE_BINARY_DIR}")
  # Which suites the file's cases belong to, from their tags (TEST_CASE("name", "[tags]")).
  string(REGEX MATCHALL "TEST_CASE\\(\"[^\"]*\"([ \t\r\n]*\"[^\"]*\")*,[ \t\r\n]*\"[^\"]*\"" cases "${body}")
  set(core_cases 0)
  set(data_cases 0)
  foreach(c ${cases})
    string(REGEX REPLACE ".*\"([^\"]*)\"$" "\\1" tags "${c}")
    if(PPRT_SANITIZE AND tags MATCHES "\\[no-sanitizer\\]")
      list(APPEND PPRT_SANITIZER_EXCLUDED "${name}: ${tags}")
    elseif(tags MATCHES "\\[data\\]")
      math(EXPR data_cases "${data_cases} + 1")
    else()
      math(EXPR core_cases "${core_cases} + 1")
    endif()
  endforeach()
  list(LENGTH cases ncases)
  message(DEBUG "pprt: ${name}: ${ncases} cases, ${core_cases} core, ${data_cases} data")
  # --warn NoTests: a selection that matches no case fails instead of passing.
  set(spec_suffix "")
  if(PPRT_SANITIZE)
    set(spec_suffix "~[no-sanitizer]")
  endif()
  set(env "POCL_MAX_PTHREAD_COUNT=2;PPRT_DATA_DIR=${PPRT_SUITE_DATA_DIR}")
  if(core_cases GREATER 0)
    add_test(NAME ${name} COMMAND ${name} "~[data]${spec_suffix}" --warn NoTests)
    set_tests_properties(${name} PROPERTIES ENVIRONMENT "${env}" TIMEOUT 600 LABELS core)
  endif()
  if(data_cases GREATER 0)
    add_test(NAME ${name}_data COMMAND bash ${PPRT_DATA_SUITE} $<TARGET_FILE:${name}> "[data]${spec_suffix}" --warn NoTests)
    set_tests_properties(${name}_data PROPERTIES ENVIRONMENT "${env}" TIMEOUT 600 LABELS data SKIP_RETURN_CODE 77)
  endif()
endforeach()
# pprt.h and pprt_view.h must be valid C99 on their own.
add_library(pprt_api_c99 OBJECT api_c99.c)
target_include_directories(pprt_api_c99 PRIVATE ${CMAKE_SOURCE_DIR}/include ${CMAKE_BINARY_DIR}/include)
set_target_properties(pprt_api_c99 PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(pprt_api_c99 PRIVATE -Wall -Wextra -pedantic -Werror)
# So must the tools' header.
add_library(pprt_tools_c99 OBJECT tools_c99.c)
target_include_directories(pprt_tools_c99 PRIVATE ${CMAKE_SOURCE_DIR}/lib ${CMAKE_SOURCE_DIR}/include ${CMAKE_BINARY_DIR}/include)
set_target_properties(pprt_tools_c99 PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(pprt_tools_c99 PRIVATE -Wall -Wextra -pedantic -Werror)
# And the viewer's.
add_library(pprt_api_view_c99 OBJECT api_view_c99.c)
target_include_directories(pprt_api_view_c99 PRIVATE ${CMAKE_SOURCE_DIR}/include ${CMAKE_BINARY_DIR}/include)
set_target_properties(pprt_api_view_c99 PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(pprt_api_view_c99 PRIVATE -Wall -Wextra -pedantic -Werror)

# CLI end-to-end and install tests are shell scripts: tests/cli_*.sh make the meshes they bake
# (pprt-test-mesh, tests/make_mesh.cpp) and belong to the core suite; tests/data/cli_*.sh run on the real data and
# are skipped like the [data] cases when it is absent.
set(PPRT_SHELL_TESTS "")
set(PPRT_SHELL_DATA_TESTS "")
if(TARGET pprt_cli)
  file(GLOB PPRT_SHELL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli_*.sh)
  file(GLOB PPRT_SHELL_DATA_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/data/cli_*.sh)
endif()
set(PPRT_SHELL_ENV "PPRT_BIN=$<TARGET_FILE_DIR:pprt_cli>;PPRT_TEST_MESH=$<TARGET_FILE:pprt-test-mesh>;PPRT_SOURCE_DIR=${CMAKE_SOURCE_DIR};PPRT_BUILD_DIR=${CMAKE_BINARY_DIR};POCL_MAX_PTHREAD_COUNT=2;PPRT_DATA_DIR=${PPRT_SUITE_DATA_DIR}")
foreach(script ${PPRT_SHELL_TESTS})
  get_filename_component(name ${script} NAME_WE)
  if(name STREQUAL "cli_cluster" AND NOT TARGET pprt-cluster)
    continue()  # PPRT_BUILD_CLUSTER=OFF
  endif()
  if(name STREQUAL "cli_install" AND PPRT_SANITIZE)
    # An instrumented libpprt cannot be linked into examples/minimal.c without the sanitizer runtime.
    list(APPEND PPRT_SANITIZER_EXCLUDED "cli_install")
    continue()
  endif()
  add_test(NAME ${name} COMMAND bash ${script})
  set_tests_properties(${name} PROPERTIES TIMEOUT 900 LABELS core ENVIRONMENT "${PPRT_SHELL_ENV}")
  if(name STREQUAL "cli_cluster")
    # Without mpiexec on PATH the MPI test fails (it must not pass by skipping its runs).
    add_test(NAME cli_cluster_without_mpiexec COMMAND bash -c
      "out=$(env PATH=/nonexistent /bin/bash \"$0\" 2>&1); rc=$?; echo \"$out\"; [ $rc -ne 0 ] && grep -q 'no mpiexec on PATH' <<< \"$out\""
      ${script})
    set_tests_properties(cli_cluster_without_mpiexec PROPERTIES TIMEOUT 60 LABELS core ENVIRONMENT "${PPRT_SHELL_ENV}")
  endif()
endforeach()
foreach(script ${PPRT_SHELL_DATA_TESTS})
  get_filename_component(name ${script} NAME_WE)
  add_test(NAME ${name}_data COMMAND bash ${PPRT_DATA_SUITE} bash ${script})
  set_tests_properties(${name}_data PROPERTIES TIMEOUT 900 LABELS data SKIP_RETURN_CODE 77 ENVIRONMENT "${PPRT_SHELL_ENV}")
endforeach()

# The viewer in a real browser (tests/view/test_view_browser.py): headless Chromium through selenium,
# with Debian's Python (python3-selenium, python3-pytest: scripts/install-deps.sh). A missing piece
# fails the test with what to install.
if(TARGET pprt_cli AND TARGET pprt_view)
  find_program(PPRT_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT PPRT_SYSTEM_PYTHON)
    set(PPRT_SYSTEM_PYTHON python3)
  endif()
  add_test(NAME view_browser COMMAND ${PPRT_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider -rs
    ${CMAKE_CURRENT_SOURCE_DIR}/view/test_view_browser.py)
  set_tests_properties(view_browser PROPERTIES TIMEOUT 900 LABELS core ENVIRONMENT "${PPRT_SHELL_ENV}")
endif()

if(PPRT_SANITIZER_EXCLUDED)
  string(REPLACE ";" ", " excluded "${PPRT_SANITIZER_EXCLUDED}")
  message(STATUS "pprt: cases left out of this sanitizer build: ${excluded}")
  file(WRITE ${CMAKE_BINARY_DIR}/sanitizer-excluded.txt "${excluded}\n")
endif()
