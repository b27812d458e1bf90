# SPDX-License-Identifier: Apache-2.0
# The pipeline planning with an OpenAI-compatible server (needs gvla::http).
if(TARGET gvla_http)
  add_executable(gvla_example_http_llm main.cpp)
  target_link_libraries(gvla_example_http_llm PRIVATE gvla_core gvla_http gvla_warnings gvla_sanitize)
endif()
