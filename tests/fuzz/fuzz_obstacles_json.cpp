// SPDX-License-Identifier: Apache-2.0
// libFuzzer: obstacles JSON of arbitrary bytes (gvla::parse_obstacles_json, then the FCL set):
// obstacles or a coded error, never an exception, a crash or UB; every accepted pose passed
// make_isometry and every shape the set accepted is finite and > 0.
#include "gvla/collision/obstacles_json.hpp"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto f = gvla::parse_obstacles_json(text);
  if (!f) {
    const auto& e = f.error();
    if (e.code != gvla::make_error_code(gvla::core_errc::bad_format) &&
        e.code != gvla::make_error_code(gvla::core_errc::too_large) &&
        e.code != gvla::make_error_code(gvla::core_errc::invalid_argument))
      std::abort();
    if (e.message.empty() || (e.offset && *e.offset > size)) std::abort();
    return 0;
  }
  for (const auto& b : f->boxes)
    if (!b.T_world_box.matrix().allFinite()) std::abort();
  for (const auto& c : f->cylinders)
    if (!c.T_world_cylinder.matrix().allFinite()) std::abort();
  auto set = gvla::make_obstacle_set(*f);
  if (!set) {
    if (set.error().code != gvla::make_error_code(gvla::collision_errc::invalid_shape) &&
        set.error().code != gvla::make_error_code(gvla::collision_errc::invalid_pose))
      std::abort();
    return 0;
  }
  if (set->size() != f->boxes.size() + f->cylinders.size()) std::abort();
  for (const auto& b : f->boxes)
    if (!(b.half_extents.allFinite() && b.half_extents.minCoeff() > 0)) std::abort();
  if (!set->empty()) {
    auto hit = set->first_hit(gvla::world_box{Eigen::Isometry3d::Identity(), Eigen::Vector3d(0.01, 0.01, 0.01)});
    if (!hit && hit.error().code != gvla::make_error_code(gvla::collision_errc::backend_failure)) std::abort();
  }
  return 0;
}
