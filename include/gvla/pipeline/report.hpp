// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief What a pipeline run reports: every stage's report, the timings, and which stage
/// (and step) failed with what error; the pipeline's stages, error codes and observer.

#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/grasp/grasp_stage.hpp"
#include "gvla/knowledge/learn.hpp"
#include "gvla/knowledge/retrieve_stage.hpp"
#include "gvla/perception/lift_stage.hpp"
#include "gvla/perception/perceive_stage.hpp"
#include "gvla/planning/planner.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Codes of the pipeline itself.
enum class pipeline_errc : std::uint8_t {
  no_target = 1,     ///< no lifted object has the `target` role (reported by the lift stage as perception_errc::no_target)
  invalid_settings,  ///< a pipeline setting outside its domain (the message names the field)
  not_run,           ///< a stage was not reached because an earlier one failed
  plan_grasp_mismatch,  ///< assemble, step "consistency": the path's Grasp point is too far from the chosen grasp (policy `fail`)
};

[[nodiscard]] constexpr const char* category_name(pipeline_errc) noexcept { return "gvla.pipeline"; }
[[nodiscard]] constexpr std::string_view describe(pipeline_errc e) noexcept {
  switch (e) {
    case pipeline_errc::no_target: return "no target object";
    case pipeline_errc::invalid_settings: return "invalid settings";
    case pipeline_errc::not_run: return "stage not run";
    case pipeline_errc::plan_grasp_mismatch: return "plan and grasp disagree";
  }
  return "unknown pipeline error";
}
[[nodiscard]] inline std::error_code make_error_code(pipeline_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<pipeline_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::pipeline_errc> : std::true_type {};

namespace gvla {

/// @brief The stages, in order.
enum class stage : std::uint8_t { validate, perceive, lift, retrieve, plan, grasp, assemble, learn };

[[nodiscard]] constexpr std::string_view to_string(stage s) noexcept {
  switch (s) {
    case stage::validate: return "validate";
    case stage::perceive: return "perceive";
    case stage::lift: return "lift";
    case stage::retrieve: return "retrieve";
    case stage::plan: return "plan";
    case stage::grasp: return "grasp";
    case stage::assemble: return "assemble";
    case stage::learn: return "learn";
  }
  return "validate";
}

/// @brief Receives stage events (progress display, logging). Default: ignore everything.
/// Calls are serialised by the pipeline; an observer must not throw.
class pipeline_observer {
 public:
  virtual ~pipeline_observer() = default;
  virtual void on_stage_start(stage) {}
  /// @param failure the stage's error, or nullptr when it succeeded
  virtual void on_stage_finish(stage, double /*seconds*/, const error* /*failure*/) {}
};

/// @brief Wall time of one stage.
struct stage_timing {
  stage which{stage::validate};
  double seconds{0.0};
};

/// @brief One plan-grasp consistency check (see `plan_grasp_settings`), world frame, metres.
struct plan_grasp_check {
  std::size_t plan_attempt{1};     ///< 1: the first plan, 2: the replan
  Eigen::Vector3d path_grasp_world{Eigen::Vector3d::Zero()};  ///< the path point just before the first Grasp
  Eigen::Vector3d grasp_tcp_world{Eigen::Vector3d::Zero()};   ///< the chosen grasp's TCP
  double distance_m{0.0};          ///< |path_grasp_world - grasp_tcp_world|
  bool within{true};               ///< distance_m <= plan_grasp_settings::max_distance_m
};

/// @brief What the plan-grasp consistency check found and did.
struct plan_grasp_report {
  std::vector<plan_grasp_check> checks;  ///< one per checked plan (empty: the path has no Grasp, or no run got there)
  bool replanned{false};                 ///< the `replan` policy called the planner a second time
  /// The first plan when a replan was made (`pipeline_report::plan` is then the plan used).
  std::optional<plan_report> first_plan{};
  std::optional<error> replan_error{};   ///< why the replan gave no path, when it did not
  [[nodiscard]] bool consistent() const noexcept { return checks.empty() || checks.back().within; }
};

/// @brief Everything a run produced, for debugging: every stage's report, the timings,
/// and which stage failed, at which step, with what error.
struct pipeline_report {
  std::string instruction;
  perceive_report perception;               ///< segments (and the refinement loop's outcomes)
  lift_report lifted;                       ///< objects (segment order), their mask clouds, the target
  retrieve_report knowledge;                ///< retrieved items and their prompt block
  plan_report plan;                         ///< the path and every planning attempt
  grasp_report grasp;                       ///< candidates, reasons, the chosen grasp
  plan_grasp_report plan_grasp;             ///< the path's Grasp point against the chosen grasp (and a replan)
  std::optional<trajectory> trajectory_world{};
  std::optional<learn_report> learned{};
  /// Things a run did not fail on but a user must see: a plan-grasp mismatch ("the path
  /// grasps at (x, y, z), 0.061 m from the chosen grasp's TCP at (...)", `warn` policy),
  /// object points outside the workspace (`plan_report::outside_workspace`).
  std::vector<std::string> warnings;
  std::vector<stage_timing> timings;
  std::optional<stage> failed_stage{};
  std::optional<stage_failure> failure{};   ///< the failing step and its error (`failure->what()` for logs)
  /// Failures of stages after the first (the other branch, learn).
  std::vector<std::pair<stage, stage_failure>> other_failures;

  [[nodiscard]] bool ok() const noexcept { return !failed_stage.has_value(); }
  [[nodiscard]] double seconds(stage s) const noexcept {
    double t = 0;
    for (const auto& x : timings)
      if (x.which == s) t += x.seconds;
    return t;
  }
  /// @brief The target object, when lifting got that far.
  [[nodiscard]] const scene_object* target() const noexcept { return lifted.target_object(); }
  /// @brief The lifted objects (segment order).
  [[nodiscard]] const std::vector<scene_object>& objects() const noexcept { return lifted.objects; }
  /// @brief Records a stage's failure (the first becomes `failure`, later ones `other_failures`).
  void record_failure(stage s, stage_failure f) {
    if (!failed_stage) {
      failed_stage = s;
      failure = std::move(f);
    } else {
      other_failures.emplace_back(s, std::move(f));
    }
  }
};

}  // namespace gvla
