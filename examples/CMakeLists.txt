# SPDX-License-Identifier: Apache-2.0
# The gvla CLI: every examples/cli/*.cpp registers one or more subcommands.
if(TARGET gvla_io)
  file(GLOB cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
  add_executable(gvla_cli ${cli_sources})
  set_target_properties(gvla_cli PROPERTIES OUTPUT_NAME gvla RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  target_link_libraries(gvla_cli PRIVATE gvla_core gvla_io gvla_warnings gvla_sanitize)
  if(TARGET gvla_collision)
    target_link_libraries(gvla_cli PRIVATE gvla_collision)
    target_compile_definitions(gvla_cli PRIVATE GVLA_CLI_HAS_COLLISION=1)
  endif()
  if(TARGET gvla_http)
    target_link_libraries(gvla_cli PRIVATE gvla_http)
    target_compile_definitions(gvla_cli PRIVATE GVLA_CLI_HAS_HTTP=1)
  endif()
  target_include_directories(gvla_cli PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cli)
  # Three translation units, not one: a single unity TU of the whole CLI was the longest
  # job of the build (8 min under the sanitizers), so the two cores sat half idle.
  set_target_properties(gvla_cli PROPERTIES UNITY_BUILD ${GVLA_UNITY_BUILD} UNITY_BUILD_BATCH_SIZE 3)
endif()

# Other examples: one folder each with a main.cpp.
file(GLOB example_dirs LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${example_dirs})
  get_filename_component(name ${dir} NAME)
  if(IS_DIRECTORY ${dir} AND NOT name STREQUAL "cli" AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
