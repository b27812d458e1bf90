// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Scene objects: what perception hands to planning and grasping.

#include <Eigen/Core>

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

  /// @brief Centroid of the world points (the "object centre" of the grasp rule).
  /// @pre `!points_world.empty()`.
  [[nodiscard]] Eigen::Vector3d centre_world() const {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : points_world) c += p;
    return c / static_cast<double>(points_world.size());
  }
};

}  // namespace gvla
