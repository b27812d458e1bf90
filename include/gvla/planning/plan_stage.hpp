// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Stage `plan`: the workspace of the planner's normalised coordinates (given, or
/// the lifted objects' box grown by margins), then the retrying 3DAgent planner.
///
/// Steps (`stage_failure::step`): `"settings"`, `"workspace"` (`planning_errc::no_objects` when no
/// object has a point to derive it from, or the workspace's own errors), and the
/// planner's `"prompt"`, `"complete"`, `"attempts"` (see `planner::plan`). Object points
/// outside the workspace (coordinates outside [0, 1] in the prompt) are listed in
/// `plan_report::outside_workspace`, never sent silently.
/// Thread-safety: as the LLM backend's `complete`.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/core/workspace.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/planning/planner.hpp"

#include <Eigen/Core>

#include <cmath>
#include <cstdio>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of the plan stage.
struct plan_stage_settings {
  /// The workspace of the planner's normalised coordinates. Unset: the box of the lifted
  /// objects' points grown by `auto_workspace_margin_m` (and `auto_workspace_height_m` up).
  std::optional<workspace> workspace_world{};
  double auto_workspace_margin_m{0.20};  ///< metres, finite and >= 0
  double auto_workspace_height_m{0.40};  ///< metres, finite and >= 0
  planner_settings planner{};            ///< prompt, parser, validator, attempts

  /// @brief `planning_errc::invalid_settings` naming the field unless the margins are
  /// finite and >= 0 (the planner's settings are checked by the planner).
  [[nodiscard]] result<void> validate() const {
    if (!(std::isfinite(auto_workspace_margin_m) && auto_workspace_margin_m >= 0.0))
      return make_error(planning_errc::invalid_settings, "plan_stage_settings::auto_workspace_margin_m must be finite and >= 0");
    if (!(std::isfinite(auto_workspace_height_m) && auto_workspace_height_m >= 0.0))
      return make_error(planning_errc::invalid_settings, "plan_stage_settings::auto_workspace_height_m must be finite and >= 0");
    return {};
  }
};

/// @brief The workspace the plan stage uses for `objects` (see `plan_stage_settings`).
[[nodiscard]] GVLA_INLINE result<workspace> plan_workspace(std::span<const scene_object> objects,
                                                      const plan_stage_settings& settings)
#if GVLA_HEADER_BODIES
{
  if (settings.workspace_world) return *settings.workspace_world;
  std::vector<Eigen::Vector3d> pts;
  for (const auto& o : objects) pts.insert(pts.end(), o.points_world.begin(), o.points_world.end());
  if (pts.empty()) return make_error(planning_errc::no_objects, "no object points to derive a workspace from");
  auto ws = workspace::bounding(pts, settings.auto_workspace_margin_m);
  if (!ws) return ws;
  Eigen::Vector3d hi = ws->max();
  hi.z() += settings.auto_workspace_height_m;
  return workspace::create(ws->min(), hi);
}
#else
;
#endif

/// @brief Stage `plan` (see the file doc).
/// @param llm an `llm_backend`
/// @param objects the lifted objects (world points; obstacles are the validator's obstacle cloud)
/// @param instruction the task text
/// @param knowledge_block retrieved knowledge, already rendered (may be empty)
/// Example: `auto planned = gvla::plan_stage(my_llm, lifted.report.objects, "lift the cup", "", {});`
template <class Llm>
[[nodiscard]] stage_result<plan_report> plan_stage(const Llm& llm, std::span<const scene_object> objects,
                                                   std::string_view instruction, std::string_view knowledge_block,
                                                   const plan_stage_settings& settings) {
  static_assert(llm_backend<Llm>,
                "gvla::plan_stage: the LLM must model gvla::llm_backend: complete(std::span<const chat_message>, "
                "const completion_options&) -> result<completion>");
  if (auto ok = settings.validate(); !ok) return std::move(stage_result<plan_report>{}.fail("settings", ok.error()));
  auto ws = plan_workspace(objects, settings);
  if (!ws) return std::move(stage_result<plan_report>{}.fail("workspace", std::move(ws.error())));
  // The prompt promises coordinates in [0, 1]: say which object points break that.
  std::vector<std::string> outside;
  for (std::size_t i = 0; i < objects.size(); ++i)
    for (std::size_t j = 0; j < objects[i].points_world.size(); ++j) {
      const Eigen::Vector3d u = ws->to_unit(objects[i].points_world[j]);
      if ((u.array() >= 0.0).all() && (u.array() <= 1.0).all()) continue;
      char buf[96];
      const int n = std::snprintf(buf, sizeof buf, " at (%.3f, %.3f, %.3f)", u.x(), u.y(), u.z());
      outside.push_back("object " + std::to_string(i) + " '" + objects[i].label + "' point " + std::to_string(j) +
                        (n > 0 && static_cast<std::size_t>(n) < sizeof buf ? std::string(buf) : std::string(" (far outside)")));
    }
  planner<const Llm&> p(llm, settings.planner);
  auto out = p.plan(objects, *ws, instruction, knowledge_block);
  out.report.outside_workspace = std::move(outside);
  return out;
}

}  // namespace gvla
