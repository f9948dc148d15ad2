# The command-line layer of every binary (apps/cli/cli.h). version_info.cpp, the facts --version prints, is
# regenerated on every build by version.cmake but rewritten only when they change.
find_package(Git QUIET)
string(TOUPPER "${CMAKE_BUILD_TYPE}" build_type)
get_directory_property(compile_options COMPILE_OPTIONS)
list(FILTER compile_options EXCLUDE REGEX "^-W")
set(flags ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${build_type}} ${compile_options})
string(JOIN " " flags ${flags})

set(version_cpp ${CMAKE_CURRENT_BINARY_DIR}/version_info.cpp)
add_custom_target(cli_version
  COMMAND ${CMAKE_COMMAND} -DOUT=${version_cpp} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DGIT=${GIT_EXECUTABLE}
          -DVERSION=${PROJECT_VERSION} -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
          "-DCOMPILER=${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}" "-DFLAGS=${flags}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/version.cmake
  BYPRODUCTS ${version_cpp}
  VERBATIM)

add_library(cli STATIC cli.cpp help.cpp heap.cpp paths.cpp signals.cpp ${version_cpp})
add_dependencies(cli cli_version)
target_include_directories(cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(cli PRIVATE core)
