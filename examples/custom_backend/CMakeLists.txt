# SPDX-License-Identifier: Apache-2.0
# Your own segmenter and LLM in the pipeline (header-only: needs only gvla::core).
add_executable(gvla_example_custom_backend main.cpp)
target_link_libraries(gvla_example_custom_backend PRIVATE gvla_core gvla_warnings gvla_sanitize)

# The same program against gvla::compiled (the library's non-template code compiled once):
# the host's own translation unit then compiles in about a third of the time and memory.
if(TARGET gvla_compiled)
  add_executable(gvla_example_custom_backend_compiled main.cpp)
  target_link_libraries(gvla_example_custom_backend_compiled PRIVATE gvla_compiled gvla_warnings gvla_sanitize)
endif()
