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
#include "gvla/perception/refine.hpp"
#include "gvla/pipeline/report.hpp"
#include "gvla/planning/plan_stage.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include <string>
#include <string_view>

namespace gvla {

/// @brief Settings of the pipeline: plain values, one member per stage.
struct pipeline_settings {
  scene_depth_range scene{};          ///< depth range of the scene cloud (back-projected once per run)
  refine_options refine{};            ///< perceive: the click refinement loop (interactive segmenters only)
  lift_options lift{};                ///< lift: mask -> points -> 3D
  depth_band_options depth_band{};    ///< lift: each object's robust depth band (outliers at mask edges dropped)
  retrieve_settings knowledge{};      ///< retrieve: items for the planner (k = 0: none) and their rendering
  plan_stage_settings plan{};         ///< plan: workspace, prompt, parser, validator, attempts
  grasp_stage_settings grasp{};       ///< grasp: scene stride, crop, gripper, filter, selection, centre rule
  trajectory_settings trajectory{};   ///< assemble
  learn_options learn{};              ///< learn (run_and_learn only)
  bool concurrent_branches{false};    ///< run the grasp branch on a second thread

  /// @brief `pipeline_errc::invalid_settings` when a stage's settings are invalid; the
  /// message names the member (`pipeline_settings.grasp: ...`) and carries the stage's own error.
  [[nodiscard]] result<void> validate() const {
    const auto wrap = [](std::string_view member, const error& e) {
      return make_error(pipeline_errc::invalid_settings, "pipeline_settings." + std::string(member) + ": " + e.what());
    };
    if (auto ok = scene.validate(); !ok) return wrap("scene", ok.error());
    if (auto ok = refine.validate(); !ok) return wrap("refine", ok.error());
    if (auto ok = lift.validate(); !ok) return wrap("lift", ok.error());
    if (auto ok = depth_band.validate(); !ok) return wrap("depth_band", ok.error());
    if (auto ok = knowledge.validate(); !ok) return wrap("knowledge", ok.error());
    if (auto ok = plan.validate(); !ok) return wrap("plan", ok.error());
    if (auto ok = grasp.validate(); !ok) return wrap("grasp", ok.error());
    if (auto ok = trajectory.validate(); !ok) return wrap("trajectory", ok.error());
    if (auto ok = learn.validate(); !ok) return wrap("learn", ok.error());
    return {};
  }
};

}  // namespace gvla
