// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Segmentation and the SegAgent-style refinement loop: segment, ask the
/// refiner for feedback, segment again with the accumulated positive / negative clicks
/// and the previous mask, at most `max_iterations` times.
///
/// A single pass over- or under-segments and the error propagates into 3D; the loop
/// lets a critic (a `point_refiner`) correct the mask with clicks. It stops when the
/// refiner marks no error (no negative click, or `done`), at the iteration limit, or
/// when a model fails, and then returns the **most recent valid mask** (a failure in
/// the middle never loses the mask found so far).
///
/// Thread-safety: the functions are pure apart from what the models do.

#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/object_mask.hpp"

#include <cstddef>
#include <optional>
#include <span>
#include <stdexcept>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Why the refinement loop stopped.
enum class refine_stop : unsigned char {
  converged,        ///< the refiner marked no error (no negative click, or `done`)
  iteration_limit,  ///< `max_iterations` refiner calls without convergence
  refiner_error,    ///< the refiner failed or answered bad clicks; the last mask is kept
  segmenter_error,  ///< re-segmentation failed or returned a bad mask; the last mask is kept
};

[[nodiscard]] constexpr std::string_view to_string(refine_stop s) noexcept {
  switch (s) {
    case refine_stop::converged: return "converged";
    case refine_stop::iteration_limit: return "iteration_limit";
    case refine_stop::refiner_error: return "refiner_error";
    case refine_stop::segmenter_error: return "segmenter_error";
  }
  return "unknown";
}

/// @brief Loop settings.
struct refine_options {
  int max_iterations{5};  ///< refiner calls at most (>= 0; 0 = no refinement)

  /// @brief Nothing, or `perception_errc::invalid_settings` for a negative `max_iterations`.
  [[nodiscard]] result<void> validate() const {
    if (max_iterations < 0)
      return setting_error(perception_errc::invalid_settings, "refine_options::max_iterations", "must be >= 0",
                           max_iterations);
    return {};
  }
};

/// @brief What the loop produced.
struct refine_outcome {
  gvla::object_mask final_segment;      ///< the most recent valid segment (mask of the image's size, non-empty)
  std::vector<click> clicks;        ///< every click sent to the segmenter, in order (the click history)
  std::vector<feedback> feedbacks;  ///< each refiner answer, in order
  int iterations{0};                ///< refiner calls made
  int resegmentations{0};           ///< successful re-segmentations
  refine_stop reason{refine_stop::converged};
  std::optional<error> stop_error;  ///< the model's error when `reason` is `refiner_error` / `segmenter_error`
};

/// @brief Runs the segmenter and checks its answer.
/// @return the segments, or the segmenter's error, `perception_errc::no_segments` (empty
/// answer), `core_errc::shape_mismatch` (a mask not of the image's size; index = segment)
/// or `perception_errc::empty_mask` (index = segment).
template <class S>
[[nodiscard]] result<std::vector<gvla::object_mask>> segment_checked(const S& seg, image_view<rgb8> rgb,
                                                                 std::string_view query) {
  static_assert(segmenter<S>,
                "S must provide segment(image_view<rgb8>, std::string_view) -> result<std::vector<object_mask>>");
  result<std::vector<gvla::object_mask>> r = seg.segment(rgb, query);
  if (!r) return r;
  if (r->empty()) return make_error(perception_errc::no_segments, "the segmenter found nothing for the query");
  for (std::size_t i = 0; i < r->size(); ++i) {
    if (auto ok = check_segment((*r)[i], rgb); !ok) {
      error e = ok.error();
      e.index = i;
      return forward_error(std::move(e));
    }
  }
  return r;
}

/// @brief Refines one segment with clicks (see file doc).
///
/// Each iteration: `ref.refine(rgb, query, current, clicks)`; if it fails or answers a
/// click that is not finite / off the image, stop (`refiner_error`). If its feedback has
/// no negative click or says `done`, stop (`converged`; the feedback's clicks are kept in
/// `feedbacks` but not sent). Otherwise append its clicks to the history and call
/// `seg.resegment(rgb, query, clicks, current.mask)`; a failure or a mask of the wrong size
/// or empty stops the loop (`segmenter_error`). After `max_iterations` refiner calls the
/// loop stops with `iteration_limit`.
///
/// @param initial the segment to refine (its mask must be of `rgb`'s size and non-empty).
/// @return the outcome, or an error only when `initial` itself is bad
/// (`core_errc::shape_mismatch`, `perception_errc::empty_mask`) or `opt` is
/// (`perception_errc::invalid_settings`, `opt.validate()`).
/// Example: `auto out = gvla::refine_segment(sam, critic, rgb, "the red cube", segs[0]);`
template <class S, class R>
[[nodiscard]] result<refine_outcome> refine_segment(const S& seg, const R& ref, image_view<rgb8> rgb,
                                                    std::string_view query, gvla::object_mask initial,
                                                    const refine_options& opt = {}) {
  static_assert(segmenter<S>,
                "S must provide segment(image_view<rgb8>, std::string_view) -> result<std::vector<object_mask>>");
  static_assert(interactive_segmenter<S>,
                "S must provide resegment(image_view<rgb8>, std::string_view, std::span<const click>, "
                "image_view<std::uint8_t>) -> result<object_mask> to be refined with clicks");
  static_assert(point_refiner<R>,
                "R must provide refine(image_view<rgb8>, std::string_view, const object_mask&, std::span<const click>) "
                "-> result<feedback>");
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (auto ok = check_segment(initial, rgb); !ok) return forward_error(ok.error());

  refine_outcome out;
  out.final_segment = std::move(initial);
  out.reason = refine_stop::iteration_limit;
  for (int it = 0; it < opt.max_iterations; ++it) {
    result<feedback> fb = ref.refine(rgb, query, std::as_const(out.final_segment),
                                     std::span<const click>(out.clicks.data(), out.clicks.size()));
    ++out.iterations;
    if (!fb) {
      out.reason = refine_stop::refiner_error;
      out.stop_error = std::move(fb.error());
      return out;
    }
    if (auto ok = check_clicks(fb->clicks, rgb.width(), rgb.height()); !ok) {
      out.reason = refine_stop::refiner_error;
      out.stop_error = ok.error();
      out.feedbacks.push_back(std::move(*fb));
      return out;
    }
    const bool accepted = fb->done || fb->negatives() == 0;
    if (accepted) {
      out.feedbacks.push_back(std::move(*fb));
      out.reason = refine_stop::converged;
      return out;
    }
    out.clicks.insert(out.clicks.end(), fb->clicks.begin(), fb->clicks.end());
    out.feedbacks.push_back(std::move(*fb));
    result<gvla::object_mask> next =
        seg.resegment(rgb, query, std::span<const click>(out.clicks.data(), out.clicks.size()),
                      out.final_segment.mask.view());
    if (!next) {
      out.reason = refine_stop::segmenter_error;
      out.stop_error = std::move(next.error());
      return out;
    }
    if (auto ok = check_segment(*next, rgb); !ok) {
      out.reason = refine_stop::segmenter_error;
      out.stop_error = ok.error();
      return out;
    }
    out.final_segment = std::move(*next);
    ++out.resegmentations;
  }
  return out;
}

/// @brief Segments and refines every segment (see `refine_segment`).
/// @return one outcome per segment, in the segmenter's order, or the errors of
/// `segment_checked`, or `perception_errc::invalid_settings` (`opt.validate()`, checked first).
template <class S, class R>
[[nodiscard]] result<std::vector<refine_outcome>> segment_and_refine(const S& seg, const R& ref, image_view<rgb8> rgb,
                                                                     std::string_view query,
                                                                     const refine_options& opt = {}) {
  static_assert(segmenter<S>,
                "S must provide segment(image_view<rgb8>, std::string_view) -> result<std::vector<object_mask>>");
  static_assert(interactive_segmenter<S>,
                "S must provide resegment(image_view<rgb8>, std::string_view, std::span<const click>, "
                "image_view<std::uint8_t>) -> result<object_mask> to be refined with clicks");
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  auto segs = segment_checked(seg, rgb, query);
  if (!segs) return forward_error(std::move(segs.error()));
  std::vector<refine_outcome> outs;
  outs.reserve(segs->size());
  for (auto& s : *segs) {
    auto o = refine_segment(seg, ref, rgb, query, std::move(s), opt);
    if (!o) return forward_error(std::move(o.error()));
    outs.push_back(std::move(*o));
  }
  return outs;
}

}  // namespace gvla
