// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Stage `perceive`: the segmenter's masks for an instruction, refined by the
/// click loop when a refiner is given.
///
/// Steps (`stage_failure::step`): `"input"` (no RGB image), `"segment"` (the segmenter's
/// error, or a segment that fails `check_segment`), `"refine"` (the refinement loop).
///
/// A refiner needs a segmenter that takes clicks (`interactive_segmenter`): pairing a real
/// refiner with a plain segmenter is a compile error, not a refiner that silently does
/// nothing. Thread-safety: as the backends' const members.

#include "gvla/core/image.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/refine.hpp"
#include "gvla/perception/object_mask.hpp"
#include "gvla/perception/zoom.hpp"
#include "gvla/text/answer.hpp"

#include <Eigen/Core>

#include <string>

#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Where the point front end (perception/locate_stage.hpp) put one segment's clicks.
struct located_points {
  std::string label;
  object_role role{object_role::target};
  std::vector<Eigen::Vector2d> points_px;  ///< the positive clicks sent to the mask predictor, full-image pixels
  std::vector<zoom_trace> zoom;            ///< per point, when zoom-in re-localisation ran
};

/// @brief What the `perceive` stage produced.
struct perceive_report {
  std::vector<object_mask> segments;        ///< final segments (after refinement), segmenter order
  std::vector<refine_outcome> refinement;   ///< per segment, when the refinement loop ran
  /// The point front end only (`locate_stage`): per segment, the located points; the
  /// locator's parser warnings and raw texts; the stage's own warnings (an object without
  /// a mask dropped, a zoom that stopped early).
  std::vector<located_points> located;
  std::vector<parse_warning> answer_warnings;
  std::vector<std::string> texts;
  std::vector<std::string> warnings;
};

/// @brief True when `R` is the null refiner (refinement off).
template <class R>
inline constexpr bool is_no_refiner_v = std::is_same_v<std::remove_cvref_t<R>, no_refiner>;

/// @brief True when a refiner of type `R` can be used with a segmenter of type `S`:
/// refinement is off (`no_refiner`), or the segmenter takes clicks.
template <class S, class R>
inline constexpr bool refiner_fits_segmenter_v = is_no_refiner_v<R> || interactive_segmenter<S>;

/// @brief Runs the segmenter (and the click refinement loop when `refiner` is not `no_refiner`).
/// @param seg a `segmenter` (an `interactive_segmenter` when a refiner is given)
/// @param refiner a `point_refiner`, or `no_refiner{}`
/// @param rgb the frame's colour image (non-empty)
/// @param instruction the task text the segmenter reads
/// @param opt the refinement loop's settings (used only with a refiner)
/// Example: `auto p = gvla::perceive_stage(my_sam, gvla::no_refiner{}, frame.rgb, "pick up the cup");`
template <class S, class R>
[[nodiscard]] stage_result<perceive_report> perceive_stage(const S& seg, const R& refiner, image_view<rgb8> rgb,
                                                           std::string_view instruction,
                                                           const refine_options& opt = {}) {
  static_assert(segmenter<S>,
                "gvla::perceive_stage: the segmenter must model gvla::segmenter: segment(image_view<rgb8>, "
                "std::string_view) -> result<std::vector<object_mask>>");
  static_assert(point_refiner<R>, "gvla::perceive_stage: the refiner must model gvla::point_refiner (or be gvla::no_refiner)");
  static_assert(refiner_fits_segmenter_v<S, R>,
                "gvla: a point refiner needs an interactive segmenter (one with resegment(rgb, query, clicks, "
                "previous_mask)); use gvla::no_refiner with a plain segmenter");
  stage_result<perceive_report> out;
  if (rgb.empty()) return std::move(out.fail("input", make_error(core_errc::empty_input, "the segmenter needs the RGB image")));
  if constexpr (!is_no_refiner_v<R>) {
    auto outs = segment_and_refine(seg, refiner, rgb, instruction, opt);
    if (!outs) return std::move(out.fail("refine", std::move(outs.error())));
    for (auto& o : *outs) out.report.segments.push_back(o.final_segment);
    out.report.refinement = std::move(*outs);
  } else {
    auto segs = segment_checked(seg, rgb, instruction);
    if (!segs) return std::move(out.fail("segment", std::move(segs.error())));
    out.report.segments = std::move(*segs);
  }
  return out;
}

}  // namespace gvla
