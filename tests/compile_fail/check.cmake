# SPDX-License-Identifier: Apache-2.0
# Compiles SRC with -fsyntax-only; passes when compilation fails and the diagnostics
# match the regex on the source's `// expect: <regex>` line.
file(STRINGS ${SRC} expect_line REGEX "^// expect: ")
if(NOT expect_line)
  message(FATAL_ERROR "${SRC} has no '// expect: <regex>' line")
endif()
string(REGEX REPLACE "^// expect: " "" expect "${expect_line}")
set(inc_flags)
foreach(dir ${INCLUDES})
  list(APPEND inc_flags -isystem ${dir})
endforeach()
execute_process(COMMAND ${CXX} -std=c++20 -fsyntax-only ${inc_flags} -I/usr/include/eigen3 ${SRC}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc EQUAL 0)
  message(FATAL_ERROR "${SRC} compiled, but it must not")
endif()
if(NOT "${out}${err}" MATCHES "${expect}")
  message(FATAL_ERROR "${SRC} failed to compile, but without the expected diagnostic '${expect}':\n${err}")
endif()
message(STATUS "${SRC}: failed as expected ('${expect}')")
