// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Stage `assemble`: the planned path and the chosen grasp become validated 6-DoF
/// end-effector waypoints (`assemble_trajectory`, then `validate_trajectory`).
///
/// Steps (`stage_failure::step`): `"assemble"`, `"validate"` (`trajectory_errc`).
/// Thread-safety: a pure function.

#include "gvla/core/config.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include <optional>
#include <span>
#include <utility>

namespace gvla {

/// @brief Stage `assemble` (see the file doc). The report is the trajectory (empty on failure).
/// Example: `auto t = gvla::assemble_stage(planned.report.path->path_world, grasped.report.chosen());`
[[nodiscard]] GVLA_INLINE stage_result<trajectory> assemble_stage(std::span<const world_step> path,
                                                             const std::optional<grasp_candidate>& chosen,
                                                             const trajectory_settings& settings = {})
#if GVLA_HEADER_BODIES
{
  stage_result<trajectory> out;
  auto t = assemble_trajectory(path, chosen, settings);
  if (!t) return std::move(out.fail("assemble", std::move(t.error())));
  if (auto ok = validate_trajectory(*t, settings.start_open); !ok) return std::move(out.fail("validate", std::move(ok.error())));
  out.report = std::move(*t);
  return out;
}
#else
;
#endif

}  // namespace gvla
