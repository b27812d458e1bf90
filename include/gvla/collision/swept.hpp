// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Swept checks of an end-effector path against known obstacles: each segment
/// between consecutive waypoints sweeps a capsule of a given radius (the tool's bounding
/// radius plus a margin), tested exactly against the `obstacle_set` with FCL.
///
/// Used by the path validator when obstacles are known: `check_path` returns every
/// colliding segment with the first obstacle it hits, and `swept_checker` is a small
/// callable (`(p0_world, p1_world) -> result<bool>`) to hand to a validator.
///
/// Thread-safety: all functions are const over the obstacle set (see obstacles.hpp).

#include "gvla/collision/obstacles.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <optional>
#include <span>
#include <vector>

namespace gvla {

/// @brief One colliding path segment: `waypoints[segment] -> waypoints[segment + 1]` hits `obstacle`.
struct segment_hit {
  std::size_t segment{0};
  std::size_t obstacle{0};
  friend bool operator==(const segment_hit&, const segment_hit&) = default;
};

/// @brief The outcome of a swept path check.
struct path_check {
  std::vector<segment_hit> hits;  ///< every colliding segment, in path order (empty = free)
  std::size_t segments_checked{0};
  [[nodiscard]] bool collision_free() const noexcept { return hits.empty(); }
};

/// @brief Sweeps a capsule of `radius_m` along the path and reports every colliding segment.
///
/// A path of one waypoint is checked as a sphere (a zero-length segment). Consecutive equal
/// waypoints are a zero-length segment (a sphere), not an error.
/// @param obstacles the known obstacles (world frame)
/// @param waypoints_world the path, metres, world frame
/// @param radius_m the swept radius, metres, finite and > 0
/// @return the hits, or `collision_errc::invalid_query` for an empty path or a non-finite waypoint
/// (`index` = the waypoint), `invalid_shape` for a bad radius, `backend_failure` when FCL throws.
///
/// Example: `auto c = gvla::check_path(obstacles, path_world, 0.06); if (c && c->collision_free()) ...`
[[nodiscard]] inline result<path_check> check_path(const obstacle_set& obstacles,
                                                   std::span<const Eigen::Vector3d> waypoints_world, double radius_m) {
  if (waypoints_world.empty()) return make_error(collision_errc::invalid_query, "the path has no waypoints");
  for (std::size_t i = 0; i < waypoints_world.size(); ++i)
    if (!detail::finite_and_bounded(waypoints_world[i]))
      return make_error(collision_errc::invalid_query, "waypoint is not finite (or absurdly far)", std::nullopt, i);
  path_check out;
  const std::size_t n_segments = waypoints_world.size() == 1 ? 1 : waypoints_world.size() - 1;
  for (std::size_t s = 0; s < n_segments; ++s) {
    const Eigen::Vector3d& a = waypoints_world[s];
    const Eigen::Vector3d& b = waypoints_world.size() == 1 ? a : waypoints_world[s + 1];
    auto hit = obstacles.first_capsule_hit(a, b, radius_m);
    if (!hit) {
      error e = std::move(hit.error());
      e.index = s;
      return forward_error(std::move(e));
    }
    if (*hit) out.hits.push_back(segment_hit{s, **hit});
    ++out.segments_checked;
  }
  return out;
}

/// @brief A segment predicate for a path validator: `checker(p0, p1)` is `true` when the capsule
/// swept from `p0` to `p1` is free of every obstacle. Does not own the obstacle set (keep it alive).
struct swept_checker {
  const obstacle_set* obstacles{nullptr};
  double radius_m{0.05};  ///< swept radius, metres (tool bounding radius + margin)

  /// @return `true` when free, `false` on a hit; errors as `obstacle_set::first_capsule_hit`,
  /// and `collision_errc::invalid_query` when no obstacle set is bound (a path is never
  /// passed as free unchecked; the validator reports it as `obstacle_check_failed`).
  [[nodiscard]] result<bool> operator()(const Eigen::Vector3d& p0_world, const Eigen::Vector3d& p1_world) const {
    if (obstacles == nullptr) return make_error(collision_errc::invalid_query, "swept_checker: no obstacle set bound");
    auto hit = obstacles->first_capsule_hit(p0_world, p1_world, radius_m);
    if (!hit) return forward_error(std::move(hit.error()));
    return !hit->has_value();
  }
};

}  // namespace gvla
