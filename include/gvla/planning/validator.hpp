// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Path validation: every finding about a parsed path, each with its step index,
/// so the planner can tell the model precisely what to fix.
///
/// Checks, in one pass over the steps:
///  1. 1..`max_points` points (`no_points`, `too_many_points` at the first extra point);
///  2. finite coordinates (`non_finite_point`);
///  3. inside [0, 1]^3: within `tolerance` a point is clamped (a note); beyond it the
///     `bounds` policy rejects (`outside_workspace`) or clamps (a note);
///  4. gripper logic, starting from `start_open`: Close Gripper / Grasp on a closed
///     gripper (`gripper_already_closed`), Open Gripper on an open one
///     (`gripper_already_open`), a Grasp with no point before it in the path
///     (`action_before_point`);
///  5. world length of every segment between consecutive points <= `max_step_m`
///     (`step_too_long`);
///  6. world clearance of every segment from every obstacle point >= `clearance_m`
///     (`obstacle_too_close`): a radius query of (half segment length + clearance)
///     around the segment midpoint through the kd-tree, then exact point-to-segment
///     distances; a path that cuts through an obstacle is flagged at the segment's
///     end step.
/// Checks 5 and 6 use the clamped points; segments with a non-finite end are skipped.

#include "gvla/core/config.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/core/workspace.hpp"
#include "gvla/geometry/kdtree.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/text/number.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <limits>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace gvla {

/// @brief What to do with a point beyond the bounds tolerance.
enum class bounds_policy : unsigned char {
  reject,  ///< an `outside_workspace` finding
  clamp,   ///< clamp into [0, 1]^3 and add a note
};

/// @brief Settings of the path validator.
struct path_validation_settings {
  std::size_t max_points{vocabulary::default_max_points};  ///< most points in a path (>= 1)
  double tolerance{0.0};   ///< unit-cube units, finite and >= 0: points within [-tol, 1 + tol] are clamped silently (a note)
  bounds_policy bounds{bounds_policy::reject};  ///< beyond the tolerance
  double max_step_m{std::numeric_limits<double>::infinity()};  ///< metres, world length of a segment, > 0; inf = off
  double clearance_m{0.0};  ///< metres, least distance of a segment from an obstacle point, finite and >= 0; 0 = off
  bool start_open{true};    ///< the gripper state before the first step

  /// @brief Nothing, or `planning_errc::invalid_settings` naming the first field outside
  /// its domain. A validator given bad settings reports this error as its only finding
  /// (step index = the path's size) and checks nothing else.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = planning_errc::invalid_settings;
    if (max_points < 1) return setting_error(code, "path_validation_settings::max_points", "must be >= 1", max_points);
    if (!(std::isfinite(tolerance) && tolerance >= 0.0))
      return setting_error(code, "path_validation_settings::tolerance", "must be finite and >= 0", tolerance);
    if (bounds != bounds_policy::reject && bounds != bounds_policy::clamp)
      return setting_error(code, "path_validation_settings::bounds", "must be reject or clamp", bounds);
    if (!(max_step_m > 0.0))
      return setting_error(code, "path_validation_settings::max_step_m", "must be > 0 (inf = off)", max_step_m);
    if (!(std::isfinite(clearance_m) && clearance_m >= 0.0))
      return setting_error(code, "path_validation_settings::clearance_m", "must be finite and >= 0", clearance_m);
    return {};
  }
};

/// @brief One finding (or note) about a path.
struct path_finding {
  planning_errc code{};
  std::size_t step{0};  ///< index into the path's steps (`path.size()` for "the path as a whole")
  std::string message;  ///< precise, for people and for the model ("step 3: ...")
};

/// @brief The validator's report.
struct path_validation {
  unit_path path;                      ///< the checked path, clamped where the policy clamps
  std::vector<path_finding> findings;  ///< everything wrong, in step order per check
  std::vector<path_finding> notes;     ///< tolerated fixes (clamped points)
  [[nodiscard]] bool ok() const noexcept { return findings.empty(); }
};

namespace detail {

/// @brief `v` with 3 decimals; any double (1e308, denormals, NaN, inf) gives printable ASCII.
inline void append_num(std::string& out, double v) { text::append_fixed(out, v, 3); }

[[nodiscard]] GVLA_INLINE std::string format_point(const Eigen::Vector3d& p)
#if GVLA_HEADER_BODIES
{
  std::string s = "(";
  for (int a = 0; a < 3; ++a) {
    if (a) s += ", ";
    if (std::isfinite(p[a])) append_num(s, p[a]);
    else s += std::isnan(p[a]) ? "nan" : (p[a] > 0 ? "inf" : "-inf");
  }
  return s + ")";
}
#else
;
#endif

[[nodiscard]] inline std::string step_prefix(std::size_t i) { return "step " + std::to_string(i) + ": "; }

/// @brief Exact distance from `q` to segment [a, b] (a == b allowed).
[[nodiscard]] GVLA_INLINE float point_segment_distance(const Eigen::Vector3f& q, const Eigen::Vector3f& a,
                                                  const Eigen::Vector3f& b) noexcept
#if GVLA_HEADER_BODIES
{
  const Eigen::Vector3f ab = b - a;
  const float l2 = ab.squaredNorm();
  float t = l2 > 0.0f ? (q - a).dot(ab) / l2 : 0.0f;
  t = std::clamp(t, 0.0f, 1.0f);
  return (q - (a + t * ab)).norm();
}
#else
;
#endif

/// @brief Checks 1-5 (everything but clearance); the segments for check 6 are returned
/// as (end step, start world, end world).
struct segment_world {
  std::size_t end_step;
  std::size_t start_step;
  Eigen::Vector3d a_world;
  Eigen::Vector3d b_world;
};

GVLA_INLINE void validate_steps(const unit_path& in, const workspace& ws, const path_validation_settings& st,
                           path_validation& out, std::vector<segment_world>& segments)
#if GVLA_HEADER_BODIES
{
  out.path = in;
  if (auto ok = st.validate(); !ok) {
    out.findings.push_back({planning_errc::invalid_settings, in.size(), ok.error().message});
    return;
  }
  std::size_t points = 0;
  bool open = st.start_open;
  std::optional<std::size_t> prev_point;  // step index of the previous finite point
  std::optional<std::size_t> first_point;
  for (std::size_t i = 0; i < out.path.size(); ++i) {
    path_step& s = out.path[i];
    if (s.is_action()) {
      const std::string name(to_string(s.action));
      switch (s.action) {
        case gripper_action::grasp:
          if (points == 0)
            out.findings.push_back({planning_errc::action_before_point, i,
                                    step_prefix(i) + "Grasp has no point before it; put the grasp point first"});
          [[fallthrough]];
        case gripper_action::close_gripper:
          if (!open)
            out.findings.push_back({planning_errc::gripper_already_closed, i,
                                    step_prefix(i) + name + " but the gripper is already closed"});
          open = false;
          break;
        case gripper_action::open_gripper:
          if (open)
            out.findings.push_back({planning_errc::gripper_already_open, i,
                                    step_prefix(i) + "Open Gripper but the gripper is already open"});
          open = true;
          break;
      }
      continue;
    }
    ++points;
    if (points == st.max_points + 1)
      out.findings.push_back({planning_errc::too_many_points, i,
                              step_prefix(i) + "point " + std::to_string(points) + " exceeds the limit of " +
                                  std::to_string(st.max_points) + " points"});
    if (!s.p_unit.allFinite()) {
      out.findings.push_back({planning_errc::non_finite_point, i,
                              step_prefix(i) + "point " + format_point(s.p_unit) + " is not finite"});
      prev_point.reset();
      continue;
    }
    const bool inside = (s.p_unit.array() >= 0.0).all() && (s.p_unit.array() <= 1.0).all();
    if (!inside) {
      const bool within = (s.p_unit.array() >= -st.tolerance).all() && (s.p_unit.array() <= 1.0 + st.tolerance).all();
      const Eigen::Vector3d clamped = s.p_unit.cwiseMax(0.0).cwiseMin(1.0);
      if (within || st.bounds == bounds_policy::clamp) {
        out.notes.push_back({planning_errc::outside_workspace, i,
                             step_prefix(i) + "point " + format_point(s.p_unit) + " clamped to " + format_point(clamped)});
        s.p_unit = clamped;
      } else {
        out.findings.push_back({planning_errc::outside_workspace, i,
                                step_prefix(i) + "point " + format_point(s.p_unit) +
                                    " is outside the workspace; every coordinate must be between 0 and 1"});
      }
    }
    if (prev_point) {
      const Eigen::Vector3d a = out.path[*prev_point].p_unit;
      const double len = ws.world_distance(a, s.p_unit);
      if (len > st.max_step_m) {
        std::string m = step_prefix(i) + "the move from step " + std::to_string(*prev_point) + " is ";
        append_num(m, len);
        m += " m long, more than the maximum of ";
        append_num(m, st.max_step_m);
        m += " m; add intermediate points";
        out.findings.push_back({planning_errc::step_too_long, i, std::move(m)});
      }
      segments.push_back({i, *prev_point, ws.from_unit(a), ws.from_unit(s.p_unit)});
    }
    if (!first_point) first_point = i;
    prev_point = i;
  }
  // A path without any segment (one finite point) checks that point as a degenerate segment.
  if (segments.empty() && first_point) {
    const Eigen::Vector3d p = ws.from_unit(out.path[*first_point].p_unit);
    segments.push_back({*first_point, *first_point, p, p});
  }
  if (points == 0)
    out.findings.push_back({planning_errc::no_points, out.path.size(), "the path has no point; give at least one (x, y, z)"});
}
#else
;
#endif

template <class Tree, class C>
void check_clearance(const Tree& tree, const C& cloud, const std::vector<segment_world>& segments, double clearance_m,
                     path_validation& out) {
  std::vector<neighbor> hits;
  std::vector<path_finding> found;
  for (const auto& seg : segments) {
    const Eigen::Vector3f a = seg.a_world.cast<float>();
    const Eigen::Vector3f b = seg.b_world.cast<float>();
    const Eigen::Vector3f mid = 0.5f * (a + b);
    // A little slack for float rounding; the exact distance below decides.
    const float r = 0.5f * (b - a).norm() + static_cast<float>(clearance_m) * 1.0001f + 1e-5f;
    hits.clear();
    tree.radius(mid, r, hits, false);
    float best = std::numeric_limits<float>::infinity();
    std::uint32_t best_index = 0;
    for (const auto& h : hits) {
      const float d = point_segment_distance(traits::point(cloud, h.index), a, b);
      if (d < best || (d == best && h.index < best_index)) {
        best = d;
        best_index = h.index;
      }
    }
    if (best < static_cast<float>(clearance_m)) {
      std::string m = step_prefix(seg.end_step);
      m += seg.start_step == seg.end_step ? "the point" : "the move from step " + std::to_string(seg.start_step);
      m += " passes ";
      append_num(m, static_cast<double>(best));
      m += " m from an obstacle (point " + std::to_string(best_index) + "), less than the clearance of ";
      append_num(m, clearance_m);
      m += " m; go around or above it";
      found.push_back({planning_errc::obstacle_too_close, seg.end_step, std::move(m)});
    }
  }
  out.findings.insert(out.findings.end(), found.begin(), found.end());
}

}  // namespace detail

/// @brief Validates paths against a workspace and an obstacle cloud; the kd-tree over
/// the obstacles is built once and reused for every path (the planner validates each
/// attempt).
///
/// Does not own the obstacle cloud: it must outlive the validator and not change.
/// `validate` is const and thread-safe.
/// @tparam C a `point_cloud_like` obstacle cloud, world frame, metres.
template <point_cloud_like C>
class path_validator {
 public:
  /// @param ws the workspace of the unit coordinates.
  /// @param obstacles_world obstacle points (world, metres); may be empty (no clearance check).
  /// @param s the settings (a public member, may be changed between calls).
  path_validator(const workspace& ws, const C& obstacles_world, path_validation_settings s = {})
      : settings(s), ws_(ws), obstacles_(&obstacles_world) {
    if (traits::size(obstacles_world) > 0) tree_.emplace(obstacles_world);
  }
  path_validator(const path_validator&) = delete;
  path_validator& operator=(const path_validator&) = delete;

  /// @brief All findings about `path` (see the file doc for the checks).
  [[nodiscard]] path_validation validate(const unit_path& path) const {
    path_validation out;
    std::vector<detail::segment_world> segments;
    detail::validate_steps(path, ws_, settings, out, segments);
    if (settings.clearance_m > 0.0 && tree_) detail::check_clearance(*tree_, *obstacles_, segments, settings.clearance_m, out);
    std::stable_sort(out.findings.begin(), out.findings.end(),
                     [](const path_finding& x, const path_finding& y) { return x.step < y.step; });
    return out;
  }

  /// @brief As `validate(path)`, plus a swept check of every path segment against known
  /// obstacles (e.g. `gvla::swept_checker` over FCL boxes, cylinders and meshes in
  /// collision/swept.hpp).
  /// @param segment_free called as `segment_free(a_world, b_world)` for each segment between
  /// consecutive finite points (world frame, metres); returns `result<bool>`, true = free.
  /// A `false` is a `segment_hits_obstacle` finding at the segment's end step; an error is an
  /// `obstacle_check_failed` finding carrying the checker's message.
  template <class SegmentCheck>
    requires requires(const SegmentCheck& f, const Eigen::Vector3d& a) {
      { f(a, a) } -> std::convertible_to<result<bool>>;
    }
  [[nodiscard]] path_validation validate(const unit_path& path, const SegmentCheck& segment_free) const {
    path_validation out;
    std::vector<detail::segment_world> segments;
    detail::validate_steps(path, ws_, settings, out, segments);
    if (settings.clearance_m > 0.0 && tree_) detail::check_clearance(*tree_, *obstacles_, segments, settings.clearance_m, out);
    for (const auto& seg : segments) {
      const result<bool> free = segment_free(seg.a_world, seg.b_world);
      if (!free)
        out.findings.push_back({planning_errc::obstacle_check_failed, seg.end_step,
                                "step " + std::to_string(seg.end_step) + ": the obstacle check failed: " + free.error().what()});
      else if (!*free)
        out.findings.push_back({planning_errc::segment_hits_obstacle, seg.end_step,
                                "step " + std::to_string(seg.end_step) + ": the segment from step " +
                                    std::to_string(seg.start_step) + " hits an obstacle"});
    }
    std::stable_sort(out.findings.begin(), out.findings.end(),
                     [](const path_finding& x, const path_finding& y) { return x.step < y.step; });
    return out;
  }

  [[nodiscard]] const workspace& space() const noexcept { return ws_; }

  path_validation_settings settings;

 private:
  workspace ws_;
  const C* obstacles_;
  std::optional<kdtree<C>> tree_;
};

/// @brief The world points of the scene's obstacles (`object_role::obstacle`), in object order.
[[nodiscard]] GVLA_INLINE std::vector<Eigen::Vector3f> obstacle_points(std::span<const scene_object> objects)
#if GVLA_HEADER_BODIES
{
  std::vector<Eigen::Vector3f> out;
  for (const auto& o : objects)
    if (o.role == object_role::obstacle)
      for (const auto& p : o.points_world)
        if (p.allFinite()) out.push_back(p.cast<float>());
  return out;
}
#else
;
#endif

/// @brief Validates `path` without obstacles (checks 1-5).
[[nodiscard]] GVLA_INLINE path_validation validate_path(const unit_path& path, const workspace& ws,
                                                   const path_validation_settings& settings = {})
#if GVLA_HEADER_BODIES
{
  path_validation out;
  std::vector<detail::segment_world> segments;
  detail::validate_steps(path, ws, settings, out, segments);
  std::stable_sort(out.findings.begin(), out.findings.end(),
                   [](const path_finding& x, const path_finding& y) { return x.step < y.step; });
  return out;
}
#else
;
#endif

/// @brief Validates `path` with obstacle points (builds a kd-tree for this call; use a
/// `path_validator` to reuse it).
template <point_cloud_like C>
[[nodiscard]] path_validation validate_path(const unit_path& path, const workspace& ws, const C& obstacles_world,
                                            const path_validation_settings& settings = {}) {
  const path_validator<C> v(ws, obstacles_world, settings);
  return v.validate(path);
}

/// @brief The world path of a clean validation, else `invalid_path` with the first
/// finding's message and step index.
[[nodiscard]] GVLA_INLINE result<std::vector<world_step>> to_world(const path_validation& v, const workspace& ws)
#if GVLA_HEADER_BODIES
{
  if (!v.ok())
    return make_error(planning_errc::invalid_path,
                      v.findings.front().message + (v.findings.size() > 1 ? " (and " + std::to_string(v.findings.size() - 1) + " more)" : ""),
                      std::nullopt, v.findings.front().step);
  return to_world(v.path, ws);
}
#else
;
#endif

}  // namespace gvla
