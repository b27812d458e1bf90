# SPDX-License-Identifier: Apache-2.0
# cmake -DA=<program> -DB=<program> -P same_output.cmake: runs both; passes when both exit 0
# and print the same standard output.
execute_process(COMMAND ${A} OUTPUT_VARIABLE out_a RESULT_VARIABLE rc_a)
execute_process(COMMAND ${B} OUTPUT_VARIABLE out_b RESULT_VARIABLE rc_b)
if(NOT rc_a EQUAL 0 OR NOT rc_b EQUAL 0)
  message(FATAL_ERROR "exit codes ${rc_a} (${A}) and ${rc_b} (${B})")
endif()
if(NOT out_a STREQUAL out_b)
  message(FATAL_ERROR "different output:\n${A}:\n${out_a}\n${B}:\n${out_b}")
endif()
message(STATUS "same output:\n${out_a}")
