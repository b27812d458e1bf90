// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The point front end's plug-in points: `mask_predictor` (points / a box -> masks,
/// what SAM's predictor does) and `object_locator` (a VLM that answers labelled points for
/// an instruction, the ASM answer). With a `point_locator` (perception/concepts.hpp) for the
/// zoom-in crops they make the paper's affordance segmentation module:
/// VLM points -> masks -> click refinement (perception/locate_stage.hpp).
///
/// Coordinates: clicks and boxes are **pixels** of the frame (x right, y down, pixel centres
/// at integers); locators answer **normalised** points (origin bottom-left, see
/// core/camera.hpp), converted by the stage.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/object_mask.hpp"
#include "gvla/text/answer.hpp"

#include <Eigen/Core>

#include <concepts>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief What a mask predictor sees of the frame.
///
/// `rgb` is always set. `depth_m` (metres; 0, negative or non-finite = no reading) and `cam`
/// are set when the frame has depth: `depth_m` then has `rgb`'s size and `cam` its
/// intrinsics (`cam->T_world_camera` the frame's pose). A colour-only model ignores them.
struct mask_frame {
  image_view<rgb8> rgb{};
  image_view<float> depth_m{};
  std::optional<camera> cam{};

  [[nodiscard]] bool has_depth() const noexcept { return !depth_m.empty() && cam.has_value(); }
};

/// @brief A pixel box `[x0, x1) x [y0, y1)` (SAM's box prompt).
struct pixel_box {
  int x0{0}, y0{0}, x1{0}, y1{0};
  friend constexpr bool operator==(const pixel_box&, const pixel_box&) = default;
};

/// @brief The prompt of one prediction: positive / negative clicks, optionally a box and the
/// previous mask (SAM's mask input, for refinement).
struct mask_prompt {
  std::span<const click> clicks{};       ///< pixel coordinates of `rgb`, at least one positive
  std::optional<pixel_box> box{};        ///< within the image when set
  image_view<std::uint8_t> previous{};   ///< `rgb`'s size (non-zero = set), or empty
  bool multimask{false};                 ///< ask for several candidate masks (SAM's multimask_output)
};

/// @brief One predicted mask with the model's score (higher is better; [0, 1] by convention).
struct scored_mask {
  image<std::uint8_t> mask;
  double score{1.0};
};

/// @brief A model that turns points (and optionally a box) into masks.
///
/// Requirements, for `const P& p`, `const mask_frame& f`, `const mask_prompt& q`:
///  1. `p.predict(f, q)` returns something convertible to `result<std::vector<gvla::scored_mask>>`.
///  2. Every mask has exactly `f.rgb`'s size (the loops check: `core_errc::shape_mismatch`).
///  3. The masks are ordered best first; the loops take the first (or the best scored when
///     `q.multimask`). An empty vector means "nothing here" (`perception_errc::no_segments`).
///  4. Negative clicks mark pixels that must not be in the mask; a mask holding one is the
///     model's choice and is not rejected.
///  5. A model failure is an error, never an exception. Bad prompts (no positive click, a
///     click off the image) may be refused with `perception_errc::bad_feedback`; the loops
///     check clicks before calling.
///
/// Semantics the syntax cannot state: `predict` is const; no reference to `f`'s pixels or
/// `q`'s clicks is kept after it returns.
template <class P>
concept mask_predictor = requires(const P& p, const mask_frame& f, const mask_prompt& q) {
  { p.predict(f, q) } -> std::convertible_to<result<std::vector<gvla::scored_mask>>>;
};

/// @brief One object a locator found.
struct located_object {
  std::string label;
  object_role role{object_role::target};
  std::vector<Eigen::Vector2d> points_n;     ///< normalised, [0, 1], origin bottom-left
  std::vector<Eigen::Vector2d> negatives_n{};  ///< points that are not this object (negative clicks), normalised
};

/// @brief A locator's answer: the objects, the parser's tolerated deviations and the model's
/// raw texts (one per attempt, the last one parsed).
struct location_answer {
  std::vector<located_object> objects;
  std::vector<parse_warning> warnings;
  std::vector<std::string> texts;
};

/// @brief A VLM that answers labelled points for an instruction (the ASM answer).
///
/// Requirements, for `const L& l`, `image_view<rgb8> rgb`, `std::string_view instruction`:
///  1. `l.locate_objects(rgb, instruction)` returns something convertible to
///     `result<gvla::location_answer>`.
///  2. Points are normalised coordinates of `rgb` (the loops reject others:
///     `perception_errc::bad_feedback`); the first object is the task's target unless roles
///     say otherwise.
///  3. A model failure is an error, never an exception.
template <class L>
concept object_locator = requires(const L& l, image_view<rgb8> rgb, std::string_view instruction) {
  { l.locate_objects(rgb, instruction) } -> std::convertible_to<result<gvla::location_answer>>;
};

}  // namespace gvla
