// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The end-effector path the 3DAgent answers: points in normalised workspace
/// coordinates ([0, 1]^3, see `gvla::workspace`) with gripper actions between them,
/// the answer vocabulary shared by the prompt, the parser and the grammars, and the
/// planning area's error codes.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/workspace.hpp"

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <system_error>
#include <vector>

namespace gvla {

/// @brief A gripper action between path points.
enum class gripper_action : std::uint8_t {
  open_gripper,   ///< "Open Gripper": release
  close_gripper,  ///< "Close Gripper": close on what is between the fingers
  grasp,          ///< "Grasp": grasp the object at the previous point (close, with a grasp pose)
};

/// @brief The answer vocabulary. The prompt, the parser and the grammars read these
/// definitions, so the grammar can only produce what the strict parser accepts.
namespace vocabulary {
inline constexpr std::string_view answer_open = "<ans>";
inline constexpr std::string_view answer_close = "</ans>";
inline constexpr std::string_view action_open = "<action>";
inline constexpr std::string_view action_close = "</action>";
/// The canonical action names, in `gripper_action` order.
inline constexpr std::array<std::string_view, 3> action_names{"Open Gripper", "Close Gripper", "Grasp"};
/// The default limit on path points (the paper's "should not exceed 20").
inline constexpr std::size_t default_max_points = 20;
}  // namespace vocabulary

[[nodiscard]] constexpr std::string_view to_string(gripper_action a) noexcept {
  return vocabulary::action_names[static_cast<std::size_t>(a)];
}

/// @brief One step of a path: a point or a gripper action.
///
/// `p_unit` is in normalised workspace coordinates (meaningful when `is_point()`);
/// `offset` is the byte offset of the step in the answer text it was parsed from (0
/// when the step was not parsed).
struct path_step {
  enum class kind : std::uint8_t { point, action };
  kind type{kind::point};
  Eigen::Vector3d p_unit{Eigen::Vector3d::Zero()};
  gripper_action action{gripper_action::open_gripper};
  std::size_t offset{0};

  [[nodiscard]] static path_step point(const Eigen::Vector3d& p_unit, std::size_t offset = 0) {
    return path_step{kind::point, p_unit, gripper_action::open_gripper, offset};
  }
  [[nodiscard]] static path_step act(gripper_action a, std::size_t offset = 0) {
    return path_step{kind::action, Eigen::Vector3d::Zero(), a, offset};
  }
  [[nodiscard]] bool is_point() const noexcept { return type == kind::point; }
  [[nodiscard]] bool is_action() const noexcept { return type == kind::action; }

  /// @brief Same step (kind, exact coordinates or action); the offset is not compared.
  [[nodiscard]] bool same_as(const path_step& o) const noexcept {
    if (type != o.type) return false;
    return is_point() ? p_unit == o.p_unit : action == o.action;
  }
};

/// @brief A path in normalised workspace coordinates.
using unit_path = std::vector<path_step>;

/// @brief A step of a path in the world frame (metres).
struct world_step {
  path_step::kind type{path_step::kind::point};
  Eigen::Vector3d p_world{Eigen::Vector3d::Zero()};
  gripper_action action{gripper_action::open_gripper};
  [[nodiscard]] bool is_point() const noexcept { return type == path_step::kind::point; }
};

/// @brief Number of point steps.
[[nodiscard]] inline std::size_t point_count(const unit_path& path) noexcept {
  std::size_t n = 0;
  for (const auto& s : path) n += s.is_point() ? 1 : 0;
  return n;
}

/// @brief The path in world coordinates: `p_world = ws.from_unit(p_unit)`; actions kept in order.
[[nodiscard]] GVLA_INLINE std::vector<world_step> to_world(const unit_path& path, const workspace& ws)
#if GVLA_HEADER_BODIES
{
  std::vector<world_step> out;
  out.reserve(path.size());
  for (const auto& s : path)
    out.push_back(world_step{s.type, s.is_point() ? ws.from_unit(s.p_unit) : Eigen::Vector3d::Zero(), s.action});
  return out;
}
#else
;
#endif

/// @brief Codes of the planning area (prompt, validator, planner). Parser codes are
/// `gvla::parse_errc` (text/answer.hpp).
enum class planning_errc : std::uint8_t {
  too_few_object_points = 1,  ///< prompt: an object has fewer 3D points than the prompt needs
  non_finite_input,           ///< prompt: an object point (or the workspace) is NaN / inf
  empty_task,                 ///< prompt: no task text
  no_points,                  ///< validator: the path has no point
  too_many_points,            ///< validator: more points than the limit (default 20)
  non_finite_point,           ///< validator: a NaN / inf coordinate
  outside_workspace,          ///< validator: a point outside [0, 1]^3 beyond the tolerance
  gripper_already_closed,     ///< validator: Close Gripper / Grasp while the gripper is closed
  gripper_already_open,       ///< validator: Open Gripper while the gripper is open
  action_before_point,        ///< validator: Grasp (or a gripper action) with no point before it
  step_too_long,              ///< validator: a segment longer than the maximum step length
  obstacle_too_close,         ///< validator: a segment passes closer to an obstacle point than the clearance
  truncated_answer,           ///< planner: the completion hit the token limit (finish reason "length")
  invalid_answer,             ///< planner: the last attempt's answer did not parse
  invalid_path,               ///< planner: the last attempt's path did not validate
  segment_hits_obstacle,      ///< validator: a swept segment hits a known (e.g. FCL) obstacle
  obstacle_check_failed,      ///< validator: the swept-segment check itself failed (its error is in the message)
  invalid_settings,           ///< a planning setting outside its domain (the message names the field)
  no_objects,                 ///< plan stage: no object point to derive the workspace from
};

[[nodiscard]] constexpr const char* category_name(planning_errc) noexcept { return "gvla.planning"; }

[[nodiscard]] constexpr std::string_view describe(planning_errc e) noexcept {
  switch (e) {
    case planning_errc::too_few_object_points: return "too few object points";
    case planning_errc::non_finite_input: return "non-finite input";
    case planning_errc::empty_task: return "empty task";
    case planning_errc::no_points: return "path has no point";
    case planning_errc::too_many_points: return "too many path points";
    case planning_errc::non_finite_point: return "non-finite path point";
    case planning_errc::outside_workspace: return "path point outside the workspace";
    case planning_errc::gripper_already_closed: return "gripper already closed";
    case planning_errc::gripper_already_open: return "gripper already open";
    case planning_errc::action_before_point: return "gripper action before any point";
    case planning_errc::step_too_long: return "path step too long";
    case planning_errc::obstacle_too_close: return "path too close to an obstacle";
    case planning_errc::truncated_answer: return "answer truncated";
    case planning_errc::invalid_answer: return "answer did not parse";
    case planning_errc::invalid_path: return "path did not validate";
    case planning_errc::segment_hits_obstacle: return "path segment hits an obstacle";
    case planning_errc::obstacle_check_failed: return "obstacle check failed";
    case planning_errc::invalid_settings: return "invalid settings";
    case planning_errc::no_objects: return "no object points";
  }
  return "unknown planning error";
}

[[nodiscard]] inline std::error_code make_error_code(planning_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<planning_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::planning_errc> : std::true_type {};
