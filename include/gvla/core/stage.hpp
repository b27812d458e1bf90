// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The one result shape of every pipeline stage: the stage's report (filled as far
/// as the stage got) plus, on failure, the step that failed and its error.
///
/// Each stage is a free function of its area (`perceive_stage`, `lift_stage`,
/// `retrieve_stage`, `plan_stage`, `grasp_stage`, `assemble_stage`, `learn_stage`) that
/// takes its inputs explicitly and returns `stage_result<its report>`. A failed stage
/// still returns its report: what it computed before the failing step is kept (the
/// candidates and their rejection reasons when selection finds none, the attempts of a
/// planner that gave up), so a caller can always see why.

#include "gvla/core/result.hpp"

#include <optional>
#include <string>
#include <string_view>
#include <utility>

namespace gvla {

/// @brief The step of a stage that failed, and its error.
struct stage_failure {
  /// The step's name within its stage (static storage), e.g. `"segment"`, `"refine"`,
  /// `"sample"`, `"propose"`, `"filter"`, `"select"`, `"complete"`, `"validate"`.
  std::string_view step;
  gvla::error error;

  /// @brief "step: category: code: message ...", for logs.
  [[nodiscard]] std::string what() const { return std::string(step) + ": " + error.what(); }
};

/// @brief A stage's report and its optional failure.
/// @tparam Report the stage's report type (default-constructible).
template <class Report>
struct stage_result {
  Report report{};
  std::optional<stage_failure> failure{};

  [[nodiscard]] bool ok() const noexcept { return !failure.has_value(); }
  explicit operator bool() const noexcept { return ok(); }

  /// @brief Marks the result failed at `step` with `e` (the report is kept).
  stage_result& fail(std::string_view step, gvla::error e) {
    failure = stage_failure{step, std::move(e)};
    return *this;
  }
  /// @brief The same with the `make_error(...)` form.
  stage_result& fail(std::string_view step, tl::unexpected<gvla::error> e) { return fail(step, std::move(e.value())); }
};

}  // namespace gvla
