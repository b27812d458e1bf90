# SPDX-License-Identifier: Apache-2.0
# Your own segmenter and LLM in the pipeline (header-only: needs only gvla::core).
add_executable(gvla_example_custom_backend main.cpp)
target_link_libraries(gvla_example_custom_backend PRIVATE gvla_core gvla_warnings gvla_sanitize)
