// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Grasp candidates against known obstacles: the gripper model
/// (`parallel_jaw_gripper::boxes`) as FCL boxes, and `fcl_obstacle_check`, the predicate
/// that plugs into the collision filter's obstacle hook (`grasp_filter<fcl_obstacle_check>`),
/// so a candidate whose fingers, palm or corridor overlap an obstacle is rejected with
/// `rejection_reason::obstacle`.
///
/// Thread-safety: const and safe to call concurrently (see obstacles.hpp).

#include "gvla/collision/obstacles.hpp"
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/gripper.hpp"

#include <array>
#include <cstddef>
#include <optional>
#include <span>

namespace gvla {

/// @brief The gripper's boxes for a canonical candidate, in the world frame.
struct gripper_world_boxes {
  std::array<world_box, 4> boxes{};
  std::array<gripper_part, 4> parts{};
  std::size_t count{0};
  [[nodiscard]] std::span<const world_box> span() const noexcept { return {boxes.data(), count}; }
};

/// @brief The fingers, palm and (when present) corridor of `gripper` at candidate `c`, as world
/// boxes, each grown by `margin_m` on every side.
/// @pre `c` is canonical and valid for the gripper, `margin_m >= 0` (the filter checks candidates
/// before its obstacle hook runs).
[[nodiscard]] inline gripper_world_boxes gripper_boxes_world(const parallel_jaw_gripper& gripper,
                                                             const grasp_candidate& c, double margin_m = 0.0) {
  gripper_world_boxes out;
  for (const gripper_box& b : gripper.boxes(c.width_m)) {
    world_box& o = out.boxes[out.count];
    o.T_world_box = Eigen::Isometry3d::Identity();
    o.T_world_box.linear() = c.T_world_grasp.linear() * b.R_grasp_box;
    o.T_world_box.translation() = c.T_world_grasp * b.centre_grasp;
    o.half_extents = b.half_extents_m.array() + margin_m;
    out.parts[out.count] = b.part;
    ++out.count;
  }
  return out;
}

/// @brief Which obstacle (if any) the gripper at `c` overlaps, and with which part.
struct gripper_obstacle_hit {
  std::size_t obstacle{0};
  gripper_part part{gripper_part::none};
};

/// @brief Tests the gripper at `c` against `obstacles` (fingers first, then palm, corridor).
/// @return the first hit, `nullopt` when free, or the query's error (`collision_errc`).
[[nodiscard]] inline result<std::optional<gripper_obstacle_hit>> gripper_hits_obstacle(
    const obstacle_set& obstacles, const parallel_jaw_gripper& gripper, const grasp_candidate& c,
    double margin_m = 0.0) {
  if (!(std::isfinite(margin_m) && margin_m >= 0.0))
    return make_error(collision_errc::invalid_shape, "margin_m must be finite and >= 0");
  const gripper_world_boxes w = gripper_boxes_world(gripper, c, margin_m);
  for (std::size_t i = 0; i < w.count; ++i) {
    auto h = obstacles.first_hit(w.boxes[i]);
    if (!h) {
      error e = std::move(h.error());
      e.index = i;
      return forward_error(std::move(e));
    }
    if (*h) return std::optional<gripper_obstacle_hit>{gripper_obstacle_hit{**h, w.parts[i]}};
  }
  return std::optional<gripper_obstacle_hit>{};
}

/// @brief The collision filter's obstacle hook backed by FCL: `true` ("collides") when the
/// gripper at the candidate overlaps an obstacle. Does not own the obstacle set (keep it alive).
///
/// A candidate the FCL query refuses (a non-finite pose, which the filter rejects before the
/// hook runs) counts as colliding: the check never throws and never lets a bad pose through.
/// A null `obstacles` means no obstacles.
///
/// Example:
/// ```
/// gvla::grasp_filter<gvla::fcl_obstacle_check> f;
/// f.obstacle = {&obstacles, f.gripper, 0.005};
/// auto r = f.filter(candidates, scene, object);   // r->counts.obstacle counts FCL rejections
/// ```
struct fcl_obstacle_check {
  const obstacle_set* obstacles{nullptr};
  parallel_jaw_gripper gripper{};
  double margin_m{0.0};  ///< safety margin grown on every gripper box, metres (>= 0)

  [[nodiscard]] bool operator()(const grasp_candidate& c) const noexcept {
    if (obstacles == nullptr || obstacles->empty()) return false;
    try {
      auto h = gripper_hits_obstacle(*obstacles, gripper, c, margin_m);
      return !h || h->has_value();
    } catch (...) {
      return true;
    }
  }
};
static_assert(grasp_obstacle_check<fcl_obstacle_check>, "fcl_obstacle_check must model grasp_obstacle_check");

}  // namespace gvla
