# SPDX-License-Identifier: Apache-2.0
# One doctest executable per area (tests/<area>/*.cpp, one file per header), registered
# with CTest. A new file in an area directory is picked up on the next configure.
find_package(doctest REQUIRED)

add_library(gvla_doctest_main OBJECT doctest_main.cpp)
target_link_libraries(gvla_doctest_main PUBLIC doctest::doctest gvla_core gvla_warnings gvla_sanitize)

# One precompiled header shared by every test executable (GVLA_TEST_PCH=OFF to disable).
option(GVLA_TEST_PCH "Precompile the common test headers" ON)
if(GVLA_TEST_PCH)
  add_library(gvla_test_pch OBJECT test_pch.cpp)
  target_link_libraries(gvla_test_pch PRIVATE doctest::doctest gvla_core gvla_warnings gvla_sanitize)
  target_compile_definitions(gvla_test_pch PRIVATE GVLA_TEST_BINARY_DIR="${CMAKE_CURRENT_BINARY_DIR}"
                                                   GVLA_TEST_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  target_precompile_headers(gvla_test_pch PRIVATE test_pch.hpp)
endif()

# gvla_add_test_area(<area> [LIBS <targets>...])
function(gvla_add_test_area area)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*.cpp)
  if(NOT sources)
    return()
  endif()
  add_executable(test_${area} ${sources} $<TARGET_OBJECTS:gvla_doctest_main>)
  target_link_libraries(test_${area} PRIVATE doctest::doctest gvla_core gvla_warnings gvla_sanitize ${ARG_LIBS})
  target_include_directories(test_${area} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(test_${area} PRIVATE GVLA_TEST_BINARY_DIR="${CMAKE_CURRENT_BINARY_DIR}"
                                                  GVLA_TEST_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  if(GVLA_TEST_PCH)
    target_precompile_headers(test_${area} REUSE_FROM gvla_test_pch)
  endif()
  # One translation unit per area (GVLA_UNITY_BUILD): the area's files share their
  # template instantiations, so helpers used by two files live in a shared header.
  set_target_properties(test_${area} PROPERTIES UNITY_BUILD ${GVLA_UNITY_BUILD})
  add_test(NAME ${area} COMMAND test_${area})
  set_tests_properties(${area} PROPERTIES TIMEOUT 900)
endfunction()

gvla_add_test_area(core)
gvla_add_test_area(geometry)
gvla_add_test_area(sim)
gvla_add_test_area(perception)
gvla_add_test_area(planning)
gvla_add_test_area(knowledge)
gvla_add_test_area(grasp)
gvla_add_test_area(trajectory)
if(TARGET gvla_io)
  gvla_add_test_area(io LIBS gvla_io)
endif()
if(TARGET gvla_collision)
  gvla_add_test_area(collision LIBS gvla_collision)
endif()
if(TARGET gvla_http)
  # The loopback test servers are cpp-httplib servers (the library itself does not use it).
  pkg_check_modules(gvla_httplib REQUIRED IMPORTED_TARGET cpp-httplib)
  gvla_add_test_area(http LIBS gvla_http PkgConfig::gvla_httplib)
endif()
set(pipeline_libs)
foreach(t gvla_io gvla_collision gvla_http)
  if(TARGET ${t})
    list(APPEND pipeline_libs ${t})
  endif()
endforeach()
gvla_add_test_area(pipeline LIBS ${pipeline_libs})

# The pipeline, the path parser and the JSON answers again, against gvla::compiled (the
# headers without the compiled functions' bodies, the library's definitions): the same
# tests pass in both builds. Its own executable: no unity build, no shared precompiled
# header (that one is header-only).
if(TARGET gvla_compiled)
  set(gvla_compiled_test_sources pipeline/test_pipeline.cpp planning/test_path_parser.cpp planning/test_grammar.cpp)
  list(TRANSFORM gvla_compiled_test_sources PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
  add_executable(test_compiled ${gvla_compiled_test_sources} doctest_main.cpp)
  target_link_libraries(test_compiled PRIVATE doctest::doctest gvla_compiled gvla_warnings gvla_sanitize ${pipeline_libs})
  target_include_directories(test_compiled PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(test_compiled PRIVATE GVLA_TEST_BINARY_DIR="${CMAKE_CURRENT_BINARY_DIR}"
                                                   GVLA_TEST_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  add_test(NAME compiled COMMAND test_compiled)
  set_tests_properties(compiled PROPERTIES TIMEOUT 900)
endif()

# The suites that run threads, as one program for ThreadSanitizer (.ci/run): the knowledge
# bank (threads adding and retrieving, processes appending), the episode writer, and the
# pipeline (concurrent branches, parallel episodes). Built only when asked for.
set(gvla_thread_test_sources knowledge/test_bank.cpp knowledge/test_jsonl.cpp pipeline/test_episode.cpp
                             pipeline/test_pipeline.cpp)
list(TRANSFORM gvla_thread_test_sources PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
add_executable(test_threads EXCLUDE_FROM_ALL ${gvla_thread_test_sources} $<TARGET_OBJECTS:gvla_doctest_main>)
target_link_libraries(test_threads PRIVATE doctest::doctest gvla_core gvla_warnings gvla_sanitize ${pipeline_libs})
target_include_directories(test_threads PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(test_threads PRIVATE GVLA_TEST_BINARY_DIR="${CMAKE_CURRENT_BINARY_DIR}"
                                                GVLA_TEST_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

# Compile-only concept tests: building them is the test.
file(GLOB static_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/static/*.cpp)
if(NOT TARGET gvla_collision)
  list(FILTER static_sources EXCLUDE REGEX "/collision_[^/]*\\.cpp$")
endif()
if(static_sources)
  add_library(gvla_static_tests OBJECT ${static_sources})
  target_link_libraries(gvla_static_tests PRIVATE gvla_core gvla_warnings gvla_sanitize)
  if(TARGET gvla_collision)
    target_link_libraries(gvla_static_tests PRIVATE gvla_collision)
  endif()
  set_target_properties(gvla_static_tests PROPERTIES UNITY_BUILD ${GVLA_UNITY_BUILD})
endif()

# Compile-fail tests: each tests/compile_fail/<name>.cpp holds one line
# `// expect: <regex>`; the test compiles it with -fsyntax-only and passes when the
# compiler fails with a diagnostic that matches.
file(GLOB fail_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/*.cpp)
get_target_property(eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
foreach(src ${fail_sources})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME compile_fail.${name}
           COMMAND ${CMAKE_COMMAND} -DCXX=${CMAKE_CXX_COMPILER} -DSRC=${src}
                   "-DINCLUDES=${PROJECT_SOURCE_DIR}/include;${eigen_inc}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/check.cmake)
endforeach()

# gvla's JSON schemas against a standard validator (python3-jsonschema), in agreement
# with gvla's JSON answer parsers on generated valid and invalid answers.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import jsonschema" RESULT_VARIABLE gvla_jsonschema_missing
                  OUTPUT_QUIET ERROR_QUIET)
  if(gvla_jsonschema_missing EQUAL 0)
    add_executable(gvla_json_answer_tool json_schema/json_answer_tool.cpp)
    target_link_libraries(gvla_json_answer_tool PRIVATE gvla_core gvla_warnings gvla_sanitize)
    add_test(NAME json_schema.agreement
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/json_schema/check_schemas.py
                     $<TARGET_FILE:gvla_json_answer_tool>)
    set_tests_properties(json_schema.agreement PROPERTIES TIMEOUT 600)
  else()
    message(STATUS "python3-jsonschema not found: test json_schema.agreement skipped")
  endif()
endif()

# Packaging: a consumer that uses find_package against an install into a temporary
# prefix, and one that uses add_subdirectory.
add_test(NAME consumer.find_package
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_fp
                 -DMODE=find_package -DCXX=${CMAKE_CXX_COMPILER} -DGENERATOR=${CMAKE_GENERATOR}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
add_test(NAME consumer.add_subdirectory
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_as
                 -DMODE=add_subdirectory -DCXX=${CMAKE_CXX_COMPILER} -DGENERATOR=${CMAKE_GENERATOR}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
set_tests_properties(consumer.find_package consumer.add_subdirectory PROPERTIES TIMEOUT 600)

# CLI and example runs. tests/ is configured before examples/, so the guard is the
# condition examples/CMakeLists.txt creates gvla_cli under (if(TARGET gvla_cli) is not
# yet true here); the targets themselves are resolved at generate time.
if(GVLA_BUILD_EXAMPLES AND TARGET gvla_io)
  set(cli_out ${CMAKE_CURRENT_BINARY_DIR}/cli)
  add_test(NAME cli.demo
           COMMAND $<TARGET_FILE:gvla_cli> demo --width 320 --height 240 --json --out ${cli_out}/demo)
  add_test(NAME cli.demo.text
           COMMAND $<TARGET_FILE:gvla_cli> demo --width 320 --height 240 --out ${cli_out}/demo_text)
  set_tests_properties(cli.demo.text PROPERTIES PASS_REGULAR_EXPRESSION "chosen #[0-9]+: TCP")
  add_test(NAME cli.demo.episodes
           COMMAND $<TARGET_FILE:gvla_cli> demo --episodes 4 --threads 2 --width 320 --height 240 --seed 7
                   --out ${cli_out}/demo_episodes)
  set_tests_properties(cli.demo.episodes PROPERTIES PASS_REGULAR_EXPRESSION "episodes: 4 .*successes: ")
  add_test(NAME cli.demo.no_colour
           COMMAND $<TARGET_FILE:gvla_cli> demo --width 320 --height 240 --no-files --task "pick up the block")
  set_tests_properties(cli.demo.no_colour PROPERTIES PASS_REGULAR_EXPRESSION "\"category\":\"gvla.perception\"")
  add_test(NAME cli.demo.usage COMMAND $<TARGET_FILE:gvla_cli> demo --episodes many)
  set_tests_properties(cli.demo.usage PROPERTIES PASS_REGULAR_EXPRESSION "\"name\":\"usage\"")
  # filter-grasps on a scene the script writes: counts, rejections, the choice, the FCL
  # obstacle check, and the errors for a truncated PLY, broken JSON and a missing file.
  if(TARGET gvla_collision)
    set(cli_fcl ON)
  else()
    set(cli_fcl OFF)
  endif()
  add_test(NAME cli.filter_grasps
           COMMAND ${CMAKE_COMMAND} -DGVLA=$<TARGET_FILE:gvla_cli> -DOUT=${cli_out}/filter_grasps -DWITH_FCL=${cli_fcl}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/filter_grasps.cmake)
  # Hostile inputs through every subcommand: exit 0/1/2 only, one JSON error, bounded memory.
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_Interpreter_FOUND)
    add_test(NAME cli.hostile_inputs
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli/hostile_inputs.py $<TARGET_FILE:gvla_cli>
                     ${cli_out}/hostile_inputs)
    set_tests_properties(cli.hostile_inputs PROPERTIES TIMEOUT 600)
    # gvla eval on the built-in scene's files, checked against the scene's exact truth.
    add_test(NAME cli.eval
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli/eval_synthetic.py $<TARGET_FILE:gvla_cli>
                     ${cli_out}/eval)
    set_tests_properties(cli.eval PROPERTIES TIMEOUT 600)
    # gvla segment on the built-in scene's files: the mask PNG, the evaluation, error codes.
    add_test(NAME cli.segment
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli/segment_synthetic.py $<TARGET_FILE:gvla_cli>
                     ${cli_out}/segment)
    set_tests_properties(cli.segment PROPERTIES TIMEOUT 600)
    # The point front end: a VLM text -> masks -> grasp, recorded and replayed; clicks; errors.
    add_test(NAME cli.demo.front_end
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli/front_end_demo.py $<TARGET_FILE:gvla_cli>
                     ${cli_out}/front_end)
    set_tests_properties(cli.demo.front_end PROPERTIES TIMEOUT 600)
  endif()
endif()
if(GVLA_BUILD_EXAMPLES)
  add_test(NAME example.custom_backend COMMAND $<TARGET_FILE:gvla_example_custom_backend>)
  set_tests_properties(example.custom_backend PROPERTIES PASS_REGULAR_EXPRESSION "grasp .*closed")
  if(TARGET gvla_compiled)
    # Header-only and compiled: the same trajectory, to the printed digit.
    add_test(NAME example.custom_backend.compiled
             COMMAND ${CMAKE_COMMAND} -DA=$<TARGET_FILE:gvla_example_custom_backend>
                     -DB=$<TARGET_FILE:gvla_example_custom_backend_compiled> -P ${CMAKE_CURRENT_SOURCE_DIR}/same_output.cmake)
  endif()
  add_test(NAME example.geometry COMMAND $<TARGET_FILE:gvla_example_geometry>)
  set_tests_properties(example.geometry PROPERTIES PASS_REGULAR_EXPRESSION "kd-tree over [0-9]+ points")
  if(TARGET gvla_http)
    add_test(NAME example.http_llm.no_server COMMAND $<TARGET_FILE:gvla_example_http_llm>)
    if(TARGET gvla_io)
      # No server at the URL: the error as JSON, exit 1 (two tests: the text, then the exit code).
      set(vlm_no_server $<TARGET_FILE:gvla_example_http_vlm> --url http://127.0.0.1:9 --instruction "pick up the cube"
                        --http-attempts 1 --timeout 5)
      add_test(NAME example.http_vlm.no_server COMMAND ${vlm_no_server})
      set_tests_properties(example.http_vlm.no_server PROPERTIES
                           PASS_REGULAR_EXPRESSION "\"category\":\"gvla.backend\".*\"name\":\"backend unavailable\"")
      add_test(NAME example.http_vlm.no_server.exit_code COMMAND ${vlm_no_server})
      set_tests_properties(example.http_vlm.no_server.exit_code PROPERTIES WILL_FAIL TRUE)
      if(Python3_Interpreter_FOUND)
        # Against a fake VLM on 127.0.0.1: the request's shape, a re-ask, the JSON output.
        add_test(NAME example.http_vlm.fake_server
                 COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/examples/http_vlm_fake_server.py
                         $<TARGET_FILE:gvla_example_http_vlm>)
        set_tests_properties(example.http_vlm.fake_server PROPERTIES TIMEOUT 300)
      endif()
    endif()
  endif()
endif()
