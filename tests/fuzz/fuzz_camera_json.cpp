// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: camera JSON parsing, and the write -> read round trip of what parsed.
#include "gvla/io/camera_json.hpp"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto c = gvla::io::parse_camera_json(std::string_view(reinterpret_cast<const char*>(data), size));
  if (!c) return 0;
  const auto& K = c->cam.intrinsics;
  if (!(K.fx > 0 && K.fy > 0 && K.width > 0 && K.height > 0)) __builtin_trap();
  auto back = gvla::io::parse_camera_json(gvla::io::camera_to_json(*c).dump());
  if (!back) __builtin_trap();
  const auto& B = back->cam.intrinsics;
  if (B.fx != K.fx || B.fy != K.fy || B.cx != K.cx || B.cy != K.cy || B.width != K.width || B.height != K.height)
    __builtin_trap();
  if (back->depth_scale != c->depth_scale || back->has_T_world_camera != c->has_T_world_camera) __builtin_trap();
  return 0;
}
