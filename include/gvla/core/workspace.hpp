// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `workspace`: an axis-aligned box in the world frame, mapped to and from
/// the unit cube [0, 1]^3 the planner (3DAgent) speaks.
///
/// `to_unit(p_world) = (p_world - min) / (max - min)` per axis, and `from_unit`
/// is its inverse. Points outside the box map outside [0, 1]^3; nothing clamps
/// silently. Thread-safe (immutable after construction).

#include "gvla/core/result.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace gvla {

/// @brief The longest side `workspace::create` accepts: 100 m. The planner speaks the
/// unit cube with 3 decimals, so a side of 100 m is already 10 cm a step; a longer one is
/// a box in the wrong unit (millimetres for metres) or a corrupt point.
inline constexpr double max_workspace_side_m = 100.0;

class workspace {
 public:
  /// @brief Validated: finite corners, `min < max` on every axis and no side longer than
  /// `max_workspace_side_m`, else `core_errc::invalid_argument`.
  /// Example: `auto ws = gvla::workspace::create({-0.5, -0.5, 0.0}, {0.5, 0.5, 0.6});`
  [[nodiscard]] static result<workspace> create(const Eigen::Vector3d& min_world, const Eigen::Vector3d& max_world) {
    if (!min_world.allFinite() || !max_world.allFinite())
      return make_error(core_errc::invalid_argument, "workspace corners must be finite");
    if (!(min_world.array() < max_world.array()).all())
      return make_error(core_errc::invalid_argument, "workspace min must be < max on every axis");
    // Corners of opposite sign near the double range give an extent that overflows: the
    // normalised coordinates the planner sees would all be NaN.
    if (!(max_world - min_world).allFinite())
      return make_error(core_errc::invalid_argument, "workspace extent (max - min) overflows");
    if ((max_world - min_world).maxCoeff() > max_workspace_side_m)
      return make_error(core_errc::invalid_argument,
                        "a workspace side is longer than gvla::max_workspace_side_m (100 m): is the box in metres?");
    workspace w;
    w.min_ = min_world;
    w.max_ = max_world;
    w.extent_ = max_world - min_world;
    return w;
  }

  /// @brief The workspace that holds all points, grown by `margin` metres on every side
  /// (a zero extent axis is grown to at least `2 * margin`, or 1 mm when margin is 0).
  template <class Points>
  [[nodiscard]] static result<workspace> bounding(const Points& p_world, double margin) {
    Eigen::AlignedBox3d box;
    for (const auto& p : p_world) {
      const Eigen::Vector3d q = p.template cast<double>();
      if (q.allFinite()) box.extend(q);
    }
    if (box.isEmpty()) return make_error(core_errc::empty_input, "no finite point to bound");
    const double m = margin > 0 ? margin : 5e-4;
    return create(box.min().array() - m, box.max().array() + m);
  }

  [[nodiscard]] const Eigen::Vector3d& min() const noexcept { return min_; }
  [[nodiscard]] const Eigen::Vector3d& max() const noexcept { return max_; }
  [[nodiscard]] Eigen::Vector3d extent() const noexcept { return extent_; }

  /// @brief World point (metres) to unit-cube coordinates.
  [[nodiscard]] Eigen::Vector3d to_unit(const Eigen::Vector3d& p_world) const noexcept {
    return ((p_world - min_).array() / extent_.array()).matrix();
  }
  /// @brief Unit-cube coordinates to a world point (metres).
  [[nodiscard]] Eigen::Vector3d from_unit(const Eigen::Vector3d& p_unit) const noexcept {
    return (min_.array() + p_unit.array() * extent_.array()).matrix();
  }
  /// @brief A length in unit-cube coordinates along a direction is not isotropic; this gives the
  /// world distance between two unit-cube points.
  [[nodiscard]] double world_distance(const Eigen::Vector3d& a_unit, const Eigen::Vector3d& b_unit) const noexcept {
    return ((a_unit - b_unit).array() * extent_.array()).matrix().norm();
  }
  [[nodiscard]] bool contains(const Eigen::Vector3d& p_world) const noexcept {
    return (p_world.array() >= min_.array()).all() && (p_world.array() <= max_.array()).all();
  }

 private:
  workspace() = default;
  Eigen::Vector3d min_{Eigen::Vector3d::Zero()};
  Eigen::Vector3d max_{Eigen::Vector3d::Ones()};
  Eigen::Vector3d extent_{Eigen::Vector3d::Ones()};
};

}  // namespace gvla
