// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Trajectory assembly: the planned path and the chosen grasp become 6-DoF
/// end-effector waypoints with gripper states.
///
/// The end-effector pose of a waypoint is the pose of the **canonical grasp frame**
/// (grasp/grasp.hpp: z = approach, x = closing, origin at the TCP) in the world:
/// `p_world` is the TCP, `q_world_tcp` its orientation.
///
/// Rules (`assemble_trajectory`):
///  1. The path is walked in order; the gripper starts open (`start_open`).
///  2. The `Grasp` action marks where the grasp pose goes: the path point just before it
///     is replaced by a **pre-grasp** waypoint (the grasp TCP backed off along the
///     approach axis by `pre_grasp_backoff_m`, open), the **grasp** waypoint (the grasp
///     pose, open) and a **close** waypoint (the grasp pose, closed). Only the first
///     `Grasp` takes the grasp pose; a later one is `trajectory_errc::bad_path`.
///  3. Points before the grasp get the grasp orientation (`orientation_mode::hold`), or
///     an orientation slerped from `start_orientation` to the grasp orientation by path
///     length (`orientation_mode::interpolate`).
///  4. Points after the grasp keep the grasp orientation (the object is held rigidly);
///     with `carry_offset` they are shifted by `grasp TCP - path grasp point`, so the
///     object ends up where the path meant it to go.
///  5. `Open Gripper` / `Close Gripper` add a waypoint at the current pose with the new
///     gripper state; nothing else changes the state.
///  6. A path with no `Grasp` (e.g. a push) uses the grasp orientation when a grasp is
///     given, else `start_orientation`, and takes points as they are.
///
/// `validate_trajectory` checks the result: finite positions, unit quaternions, and that
/// the gripper state changes only at `close` / `open` waypoints.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/planning/path.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief Codes of trajectory assembly and the pipeline.
enum class trajectory_errc : std::uint8_t {
  empty_path = 1,   ///< the path has no point
  bad_path,         ///< a path that cannot be assembled (a second Grasp, a non-finite point, ...)
  bad_grasp,        ///< the grasp pose is not finite / not orthonormal
  invalid_settings, ///< a setting outside its domain
  invalid_trajectory,  ///< `validate_trajectory` found a NaN, a non-unit quaternion or a stray gripper change
};

[[nodiscard]] constexpr const char* category_name(trajectory_errc) noexcept { return "gvla.trajectory"; }
[[nodiscard]] constexpr std::string_view describe(trajectory_errc e) noexcept {
  switch (e) {
    case trajectory_errc::empty_path: return "empty path";
    case trajectory_errc::bad_path: return "bad path";
    case trajectory_errc::bad_grasp: return "bad grasp";
    case trajectory_errc::invalid_settings: return "invalid settings";
    case trajectory_errc::invalid_trajectory: return "invalid trajectory";
  }
  return "unknown trajectory error";
}
[[nodiscard]] inline std::error_code make_error_code(trajectory_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<trajectory_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::trajectory_errc> : std::true_type {};

namespace gvla {

/// @brief What a waypoint is for.
enum class waypoint_kind : std::uint8_t { path, pre_grasp, grasp, close, open };

[[nodiscard]] constexpr std::string_view to_string(waypoint_kind k) noexcept {
  switch (k) {
    case waypoint_kind::path: return "path";
    case waypoint_kind::pre_grasp: return "pre_grasp";
    case waypoint_kind::grasp: return "grasp";
    case waypoint_kind::close: return "close";
    case waypoint_kind::open: return "open";
  }
  return "path";
}

/// @brief One 6-DoF end-effector waypoint (TCP pose in the world, gripper state after it).
struct ee_waypoint {
  Eigen::Vector3d p_world{Eigen::Vector3d::Zero()};                  ///< TCP, metres
  Eigen::Quaterniond q_world_tcp{Eigen::Quaterniond::Identity()};    ///< canonical grasp frame orientation
  bool gripper_closed{false};
  waypoint_kind kind{waypoint_kind::path};
  std::size_t source_step{0};   ///< index of the path step (point or action) the waypoint comes from
};

/// @brief An assembled trajectory.
struct trajectory {
  std::vector<ee_waypoint> waypoints;
  std::optional<std::size_t> grasp_waypoint{};  ///< index of the `grasp` waypoint, when the path grasps
};

enum class orientation_mode : std::uint8_t {
  hold,         ///< the grasp orientation everywhere
  interpolate,  ///< before the grasp: slerp from `start_orientation` to the grasp orientation
};

/// @brief Settings of the assembly.
struct trajectory_settings {
  double pre_grasp_backoff_m{0.10};   ///< pre-grasp distance along -approach from the grasp TCP, metres (finite, >= 0)
  orientation_mode orientation{orientation_mode::hold};  ///< `hold` or `interpolate`
  /// Orientation without a grasp, and the start of the interpolation: top-down
  /// (approach = world -z, closing = world +x). Finite and non-zero (normalised on use).
  Eigen::Quaterniond start_orientation{Eigen::Quaterniond(
      (Eigen::Matrix3d() << 1, 0, 0, 0, -1, 0, 0, 0, -1).finished())};
  bool carry_offset{true};            ///< shift post-grasp points by the grasp offset (rule 4)
  bool start_open{true};

  /// @brief Nothing, or `trajectory_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = trajectory_errc::invalid_settings;
    if (!(std::isfinite(pre_grasp_backoff_m) && pre_grasp_backoff_m >= 0.0))
      return setting_error(code, "trajectory_settings::pre_grasp_backoff_m", "must be finite and >= 0",
                           pre_grasp_backoff_m);
    if (orientation != orientation_mode::hold && orientation != orientation_mode::interpolate)
      return setting_error(code, "trajectory_settings::orientation", "must be hold or interpolate", orientation);
    if (!start_orientation.coeffs().allFinite() || !(start_orientation.norm() >= 1e-9))
      return setting_error(code, "trajectory_settings::start_orientation", "must be a finite non-zero quaternion (norm)",
                           start_orientation.norm());
    return {};
  }
};

/// @brief The trajectory as text, one waypoint a line ("pre_grasp at (x, y, z)", "close at
/// (...) Grasp / Close Gripper", ...), metres: what the judge and the extractor read.
[[nodiscard]] GVLA_INLINE std::string describe_trajectory(const trajectory& t)
#if GVLA_HEADER_BODIES
{
  std::string s;
  for (std::size_t i = 0; i < t.waypoints.size(); ++i) {
    const ee_waypoint& w = t.waypoints[i];
    const char* note = "";
    if (w.kind == waypoint_kind::close)
      note = i > 0 && t.waypoints[i - 1].kind == waypoint_kind::grasp ? " Grasp / Close Gripper" : " Close Gripper";
    else if (w.kind == waypoint_kind::open)
      note = " Open Gripper";
    char buf[160];
    const int n = std::snprintf(buf, sizeof buf, "%s at (%.3f, %.3f, %.3f)%s\n", std::string(to_string(w.kind)).c_str(),
                                w.p_world.x(), w.p_world.y(), w.p_world.z(), note);
    if (n > 0) s.append(buf, static_cast<std::size_t>(n) < sizeof buf ? static_cast<std::size_t>(n) : sizeof buf - 1);
  }
  return s;
}
#else
;
#endif

/// @brief Assembles path + grasp (see the file doc).
/// @param path the validated path in the world frame (planning/path.hpp `to_world`)
/// @param grasp the chosen grasp, canonical convention; may be empty for paths without `Grasp`
/// @return the trajectory, or `empty_path`, `bad_path` (index = step), `bad_grasp`
///   (a `Grasp` in the path but no grasp given, or a bad pose), `invalid_settings` (`s.validate()`).
[[nodiscard]] GVLA_INLINE result<trajectory> assemble_trajectory(std::span<const world_step> path,
                                                            const std::optional<grasp_candidate>& grasp,
                                                            const trajectory_settings& s = {})
#if GVLA_HEADER_BODIES
{
  if (auto ok = s.validate(); !ok) return forward_error(ok.error());
  std::size_t points = 0, grasp_steps = 0;
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (path[i].is_point()) {
      if (!path[i].p_world.allFinite()) return make_error(trajectory_errc::bad_path, "non-finite path point", std::nullopt, i);
      ++points;
    } else if (path[i].action == gripper_action::grasp) {
      ++grasp_steps;
      if (grasp_steps > 1)
        return make_error(trajectory_errc::bad_path, "a second Grasp action: only one grasp pose is known", std::nullopt, i);
      bool point_before = false;
      for (std::size_t j = 0; j < i; ++j) point_before = point_before || path[j].is_point();
      if (!point_before) return make_error(trajectory_errc::bad_path, "Grasp has no point before it", std::nullopt, i);
    }
  }
  if (points == 0) return make_error(trajectory_errc::empty_path, "the path has no point");
  Eigen::Quaterniond q_grasp = s.start_orientation.normalized();
  if (grasp) {
    if (!grasp->T_world_grasp.matrix().allFinite())
      return make_error(trajectory_errc::bad_grasp, "the grasp pose is not finite");
    if (auto ok = check_rotation(grasp->T_world_grasp.linear()); !ok)
      return make_error(trajectory_errc::bad_grasp, ok.error().message);
    q_grasp = Eigen::Quaterniond(grasp->T_world_grasp.linear()).normalized();
  } else if (grasp_steps > 0) {
    return make_error(trajectory_errc::bad_grasp, "the path has a Grasp action but no grasp was chosen");
  }

  // The path point that the grasp pose replaces: the last point before the Grasp action.
  std::optional<std::size_t> grasp_point_step;
  for (std::size_t i = 0; i < path.size(); ++i)
    if (!path[i].is_point() && path[i].action == gripper_action::grasp) {
      for (std::size_t j = i; j-- > 0;)
        if (path[j].is_point()) {
          grasp_point_step = j;
          break;
        }
      break;
    }

  // Path length before the grasp point, for the interpolation.
  std::vector<double> along(path.size(), 0.0);
  double pre_len = 0.0;
  {
    std::optional<Eigen::Vector3d> prev;
    for (std::size_t i = 0; i < path.size(); ++i) {
      if (!path[i].is_point()) {
        along[i] = pre_len;
        continue;
      }
      if (prev) pre_len += (path[i].p_world - *prev).norm();
      along[i] = pre_len;
      prev = path[i].p_world;
      if (grasp_point_step && i == *grasp_point_step) break;
    }
    if (grasp_point_step) pre_len = along[*grasp_point_step];
  }

  trajectory out;
  bool closed = !s.start_open;
  bool grasped = false;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_current = grasp ? q_grasp : s.start_orientation.normalized();
  Eigen::Vector3d p_current = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < path.size(); ++i) {
    const world_step& st = path[i];
    if (st.is_point()) {
      if (grasp_point_step && i == *grasp_point_step) {
        const Eigen::Vector3d tcp = grasp->tcp_world();
        const Eigen::Vector3d approach = grasp->approach_world();
        out.waypoints.push_back({tcp - approach * s.pre_grasp_backoff_m, q_grasp, closed, waypoint_kind::pre_grasp, i});
        out.waypoints.push_back({tcp, q_grasp, closed, waypoint_kind::grasp, i});
        out.grasp_waypoint = out.waypoints.size() - 1;
        offset = s.carry_offset ? Eigen::Vector3d(tcp - st.p_world) : Eigen::Vector3d::Zero();
        p_current = tcp;
        q_current = q_grasp;
        continue;
      }
      Eigen::Quaterniond q = q_current;
      if (!grasped && grasp && s.orientation == orientation_mode::interpolate && grasp_point_step) {
        const double t = pre_len > 0 ? std::clamp(along[i] / pre_len, 0.0, 1.0) : 1.0;
        q = s.start_orientation.normalized().slerp(t, q_grasp).normalized();
      } else if (grasp) {
        q = q_grasp;
      }
      p_current = st.p_world + (grasped ? offset : Eigen::Vector3d::Zero());
      q_current = q;
      out.waypoints.push_back({p_current, q, closed, waypoint_kind::path, i});
      continue;
    }
    switch (st.action) {
      case gripper_action::grasp:
        closed = true;
        grasped = true;
        out.waypoints.push_back({p_current, q_current, true, waypoint_kind::close, i});
        break;
      case gripper_action::close_gripper:
        closed = true;
        out.waypoints.push_back({p_current, q_current, true, waypoint_kind::close, i});
        break;
      case gripper_action::open_gripper:
        closed = false;
        out.waypoints.push_back({p_current, q_current, false, waypoint_kind::open, i});
        break;
    }
  }
  return out;
}
#else
;
#endif

/// @brief Checks an assembled trajectory: finite positions, unit quaternions (to 1e-9),
/// gripper state changes only at `close` (to closed) and `open` (to open) waypoints.
/// @return `trajectory_errc::invalid_trajectory` with the waypoint index.
[[nodiscard]] GVLA_INLINE result<void> validate_trajectory(const trajectory& t, bool start_open = true)
#if GVLA_HEADER_BODIES
{
  bool closed = !start_open;
  for (std::size_t i = 0; i < t.waypoints.size(); ++i) {
    const ee_waypoint& w = t.waypoints[i];
    if (!w.p_world.allFinite()) return make_error(trajectory_errc::invalid_trajectory, "non-finite position", std::nullopt, i);
    if (!w.q_world_tcp.coeffs().allFinite() || std::abs(w.q_world_tcp.norm() - 1.0) > 1e-9)
      return make_error(trajectory_errc::invalid_trajectory, "orientation is not a unit quaternion", std::nullopt, i);
    if (w.gripper_closed != closed) {
      const bool allowed = (w.kind == waypoint_kind::close && w.gripper_closed) || (w.kind == waypoint_kind::open && !w.gripper_closed);
      if (!allowed)
        return make_error(trajectory_errc::invalid_trajectory, "gripper state changes at a waypoint that does not ask for it",
                          std::nullopt, i);
      closed = w.gripper_closed;
    }
  }
  return {};
}
#else
;
#endif

}  // namespace gvla
