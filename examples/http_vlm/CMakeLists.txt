# SPDX-License-Identifier: Apache-2.0
# A VLM behind an OpenAI-compatible server locating the instruction's objects on a frame
# (needs gvla::http and gvla::io).
if(TARGET gvla_http AND TARGET gvla_io)
  add_executable(gvla_example_http_vlm main.cpp)
  target_link_libraries(gvla_example_http_vlm PRIVATE gvla_core gvla_http gvla_io gvla_warnings gvla_sanitize)
endif()
