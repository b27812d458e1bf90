# SPDX-License-Identifier: Apache-2.0
# The geometry kernels alone on the built-in scene (needs only gvla::core).
add_executable(gvla_example_geometry main.cpp)
target_link_libraries(gvla_example_geometry PRIVATE gvla_core gvla_warnings gvla_sanitize)
