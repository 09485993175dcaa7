# libpprt_view: the browser viewer (pprt view, pprt.view) on top of libpprt's public API only.
# The page (lib/view/page) is embedded at build time like the kernels; three.js is read at run time
# from Debian's libjs-three. HTTP: cpp-httplib (Debian's libcpp-httplib-dev).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
file(GLOB PPRT_VIEW_PAGE CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/page/*)
set(PPRT_VIEW_PAGE_CPP ${CMAKE_CURRENT_BINARY_DIR}/view_page_embedded.cpp)
string(REPLACE ";" "|" PPRT_VIEW_PAGE_ARG "${PPRT_VIEW_PAGE}")
add_custom_command(OUTPUT ${PPRT_VIEW_PAGE_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${PPRT_VIEW_PAGE_CPP} "-DSOURCES=${PPRT_VIEW_PAGE_ARG}"
          -DNAMESPACE=pprt_view -DFUNCTION=embeddedPageFile -P ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${PPRT_VIEW_PAGE} ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding the viewer's page" VERBATIM)
file(GLOB PPRT_VIEW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# Compiled once, linked twice: into libpprt_view.so over libpprt.so (Python, C users), and into the
# CLI, which carries the engine statically through the tools (pprt_tools.h: never both engines in
# one process). So the objects see pprt's headers only, not a library to link.
add_library(pprt_view_objects OBJECT ${PPRT_VIEW_SOURCES} ${PPRT_VIEW_PAGE_CPP})
target_include_directories(pprt_view_objects PUBLIC ${CMAKE_SOURCE_DIR}/include ${CMAKE_BINARY_DIR}/include)
target_link_libraries(pprt_view_objects PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
target_link_libraries(pprt_view_objects INTERFACE Threads::Threads)
target_compile_options(pprt_view_objects PRIVATE ${PPRT_WARNINGS})
set_target_properties(pprt_view_objects PROPERTIES POSITION_INDEPENDENT_CODE ON
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
add_library(pprt_view SHARED $<TARGET_OBJECTS:pprt_view_objects>)
target_include_directories(pprt_view PUBLIC
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(pprt_view PUBLIC pprt PRIVATE PkgConfig::HTTPLIB Threads::Threads)
# Only pprt* symbols are exported (as libpprt: no template instantiations of std or httplib).
target_link_options(pprt_view PRIVATE -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/pprt_view.map)
set_target_properties(pprt_view PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pprt_view.map)
install(TARGETS pprt_view EXPORT pprtTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
