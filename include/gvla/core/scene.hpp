// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Scene objects: what perception hands to planning and grasping.

#include "gvla/core/config.hpp"
#include <Eigen/Core>

#include <cstdio>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief What an object is for in the task.
enum class object_role : unsigned char {
  target,    ///< to be manipulated (grasped, pushed, ...)
  obstacle,  ///< to be avoided
  other,     ///< task-related but neither (a goal location such as a mat, a container, ...)
};

[[nodiscard]] constexpr std::string_view to_string(object_role r) noexcept {
  switch (r) {
    case object_role::target: return "target";
    case object_role::obstacle: return "obstacle";
    case object_role::other: return "other";
  }
  return "other";
}

/// @brief One task-related object: its label, role, the pixel points that mark it and
/// their 3D lifts.
///
/// `points_px[i]` (continuous pixel coordinates, see camera.hpp) lifts to
/// `points_camera[i]` (optical frame) and `points_world[i]`; points whose depth could
/// not be recovered are dropped from all three together, so the sizes always agree.
struct scene_object {
  std::string label;
  object_role role{object_role::target};
  double score{1.0};
  std::vector<Eigen::Vector2d> points_px;
  std::vector<Eigen::Vector3d> points_camera;
  std::vector<Eigen::Vector3d> points_world;
  /// The centroid of the object's visible surface: its mask's scene points within its
  /// robust depth band (set by the lift stage; unset when lifted from points alone).
  std::optional<Eigen::Vector3d> cloud_centre_world{};

  /// @brief The object's centre: `cloud_centre_world` when set, else the centroid of the
  /// world points. @pre one of them is available (`!points_world.empty()`).
  [[nodiscard]] Eigen::Vector3d centre_world() const {
    if (cloud_centre_world) return *cloud_centre_world;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : points_world) c += p;
    return c / static_cast<double>(points_world.size());
  }
};

/// @brief The objects as text, one a line: "- label (role) at (x, y, z) m" (the centre;
/// no position for an object without points). What the judge and the extractor read.
[[nodiscard]] GVLA_INLINE std::string describe_objects(std::span<const scene_object> objects)
#if GVLA_HEADER_BODIES
{
  std::string s;
  for (const auto& o : objects) {
    s += "- " + o.label + " (" + std::string(to_string(o.role)) + ")";
    if (!o.points_world.empty()) {
      const Eigen::Vector3d c = o.centre_world();
      char buf[128];
      const int n = std::snprintf(buf, sizeof buf, " at (%.3f, %.3f, %.3f) m", c.x(), c.y(), c.z());
      if (n > 0) s.append(buf, static_cast<std::size_t>(n) < sizeof buf ? static_cast<std::size_t>(n) : sizeof buf - 1);
    }
    s += "\n";
  }
  return s;
}
#else
;
#endif

}  // namespace gvla
