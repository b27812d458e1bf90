// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `pipeline_settings`: the stages' settings, one member per stage, and their
/// validation before a run.

#include "gvla/core/result.hpp"
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/grasp/grasp_stage.hpp"
#include "gvla/knowledge/learn.hpp"
#include "gvla/knowledge/retrieve_stage.hpp"
#include "gvla/perception/lift.hpp"
#include "gvla/perception/lift_stage.hpp"
#include "gvla/perception/locate_stage.hpp"
#include "gvla/perception/refine.hpp"
#include "gvla/pipeline/report.hpp"
#include "gvla/planning/plan_stage.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>

namespace gvla {

/// @brief What the pipeline does when the planned path's `Grasp` point and the chosen
/// grasp disagree (see `plan_grasp_settings`).
enum class plan_grasp_policy : std::uint8_t {
  warn,    ///< keep the path; a warning in `pipeline_report::warnings` names both points and the distance
  replan,  ///< plan once more with the grasp's position in the task text, then check again (a second
           ///< mismatch, or a failing replan, is a warning and the first consistent-or-last path is used)
  fail,    ///< the assemble stage fails at step "consistency" with `pipeline_errc::plan_grasp_mismatch`
};

[[nodiscard]] constexpr std::string_view to_string(plan_grasp_policy p) noexcept {
  switch (p) {
    case plan_grasp_policy::warn: return "warn";
    case plan_grasp_policy::replan: return "replan";
    case plan_grasp_policy::fail: return "fail";
  }
  return "warn";
}

/// @brief Plan-grasp consistency: the path point just before the first `Grasp` action
/// (world frame, after denormalisation: `plan_report::path->path_world`) against the
/// chosen grasp's TCP (`grasp_candidate::tcp_world()`). The assembled trajectory puts the
/// grasp pose where that path point was, so a large gap means the plan was made for
/// another place (another object) than the one the gripper will close on.
/// A path without `Grasp` (a push) is not checked.
struct plan_grasp_settings {
  /// Largest accepted distance, metres (finite, > 0). Default 5 cm: about the half size of
  /// a graspable object, so a path at the right object passes and one at a neighbour does not.
  double max_distance_m{0.05};
  plan_grasp_policy policy{plan_grasp_policy::warn};  ///< warn (default), replan or fail

  /// @brief `pipeline_errc::invalid_settings` naming the field unless `max_distance_m` is
  /// finite and > 0 and `policy` is one of the enumerators.
  [[nodiscard]] result<void> validate() const {
    if (!(std::isfinite(max_distance_m) && max_distance_m > 0.0))
      return setting_error(pipeline_errc::invalid_settings, "plan_grasp_settings::max_distance_m",
                           "must be finite and > 0", max_distance_m);
    if (static_cast<std::uint8_t>(policy) > static_cast<std::uint8_t>(plan_grasp_policy::fail))
      return setting_error(pipeline_errc::invalid_settings, "plan_grasp_settings::policy",
                           "must be warn (0), replan (1) or fail (2)", policy);
    return {};
  }
};

/// @brief Settings of the pipeline: plain values, one member per stage.
struct pipeline_settings {
  scene_depth_range scene{};          ///< depth range of the scene cloud (back-projected once per run)
  locate_options locate{};            ///< perceive: the point front end (`point_front_end` only): zoom, negatives
  refine_options refine{};            ///< perceive: the click refinement loop (interactive segmenters, point front end)
  lift_options lift{};                ///< lift: mask -> points -> 3D
  depth_band_options depth_band{};    ///< lift: each object's robust depth band (outliers at mask edges dropped)
  retrieve_settings knowledge{};      ///< retrieve: items for the planner (k = 0: none) and their rendering
  plan_stage_settings plan{};         ///< plan: workspace, prompt, parser, validator, attempts
  grasp_stage_settings grasp{};       ///< grasp: scene stride, crop, gripper, filter, selection, centre rule
  trajectory_settings trajectory{};   ///< assemble
  plan_grasp_settings plan_grasp{};   ///< assemble: the path's Grasp point against the chosen grasp (warn / replan / fail)
  learn_options learn{};              ///< learn (run_and_learn only)
  bool concurrent_branches{false};    ///< run the grasp branch on a second thread
  /// lift: a target whose points (its mask's scene points in its depth band) span more than
  /// this, metres (the diagonal of their box), is a run warning: its mask likely holds the
  /// supporting surface or the background (a click on the table). > 0, not NaN; +inf: off.
  double target_extent_warn_m{0.5};

  /// @brief `pipeline_errc::invalid_settings` when a stage's settings are invalid; the
  /// message names the member (`pipeline_settings.grasp: ...`) and carries the stage's own error.
  [[nodiscard]] result<void> validate() const {
    const auto wrap = [](std::string_view member, const error& e) {
      return make_error(pipeline_errc::invalid_settings, "pipeline_settings." + std::string(member) + ": " + e.what());
    };
    if (auto ok = scene.validate(); !ok) return wrap("scene", ok.error());
    if (auto ok = locate.validate(); !ok) return wrap("locate", ok.error());
    if (auto ok = refine.validate(); !ok) return wrap("refine", ok.error());
    if (auto ok = lift.validate(); !ok) return wrap("lift", ok.error());
    if (auto ok = depth_band.validate(); !ok) return wrap("depth_band", ok.error());
    if (auto ok = knowledge.validate(); !ok) return wrap("knowledge", ok.error());
    if (auto ok = plan.validate(); !ok) return wrap("plan", ok.error());
    if (auto ok = grasp.validate(); !ok) return wrap("grasp", ok.error());
    if (auto ok = trajectory.validate(); !ok) return wrap("trajectory", ok.error());
    if (auto ok = learn.validate(); !ok) return wrap("learn", ok.error());
    if (auto ok = plan_grasp.validate(); !ok) return wrap("plan_grasp", ok.error());
    if (!(target_extent_warn_m > 0.0))
      return setting_error(pipeline_errc::invalid_settings, "pipeline_settings::target_extent_warn_m",
                           "must be > 0 (+inf: off) and not NaN", target_extent_warn_m);
    return {};
  }
};

}  // namespace gvla
