// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The perception plug-in points: `segmenter` (VLM + SAM), its detectable
/// `interactive_segmenter` refinement (segment again from clicks), `point_refiner`
/// (a SegAgent-style critic) and `point_locator` (a VLM that answers points, used for
/// zoom-in re-localisation). gvla owns the protocol and the loops; the models are the
/// user's.

#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/object_mask.hpp"

#include <Eigen/Core>

#include <concepts>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief A model that segments the task-relevant objects of an RGB view.
///
/// Requirements, for `const S& s`, `image_view<rgb8> rgb`, `std::string_view query`:
///  1. `s.segment(rgb, query)` returns something convertible to
///     `result<std::vector<gvla::object_mask>>`.
///  2. Every returned mask has exactly the size of `rgb` (the loops check this and
///     return `core_errc::shape_mismatch` otherwise, never reading out of bounds).
///  3. Each segment carries a label, a role (target / obstacle / other) and a score.
///     Finding nothing is either an empty vector or an error; the loops turn an empty
///     vector into `perception_errc::no_segments`.
///  4. A model failure (network, server) is an error, never an exception.
///
/// Semantics the syntax cannot state: `segment` is const; the model must not keep
/// references to `rgb`'s pixels or to `query` after returning. Thread-safety is the
/// model's to document (the pipeline calls it from one thread).
///
/// Note: inside a class whose member function is named `segment`, the type is spelt
/// `gvla::object_mask`.
template <class S>
concept segmenter = requires(const S& s, image_view<rgb8> rgb, std::string_view query) {
  { s.segment(rgb, query) } -> std::convertible_to<result<std::vector<gvla::object_mask>>>;
};

/// @brief A `segmenter` that can also segment again from clicks (what SAM does with
/// positive / negative points and a previous mask).
///
/// Requirements, in addition to `segmenter`, for `std::span<const click> clicks` and
/// `image_view<std::uint8_t> previous_mask`:
///  1. `s.resegment(rgb, query, clicks, previous_mask)` returns something convertible
///     to `result<gvla::object_mask>`: the one object the clicks describe.
///  2. `clicks` are in pixel coordinates of `rgb` (all clicks so far, in order);
///     `previous_mask` has `rgb`'s size (non-zero = set), or is empty on the first call.
///  3. The returned mask has `rgb`'s size (checked by the loops).
///
/// Detect the capability with `if constexpr (interactive_segmenter<S>)`.
template <class S>
concept interactive_segmenter =
    segmenter<S> && requires(const S& s, image_view<rgb8> rgb, std::string_view query, std::span<const click> clicks,
                             image_view<std::uint8_t> previous_mask) {
      { s.resegment(rgb, query, clicks, previous_mask) } -> std::convertible_to<result<gvla::object_mask>>;
    };

/// @brief A critic that judges a segment and answers with clicks.
///
/// Requirements, for `const R& r`, `image_view<rgb8> rgb`, `std::string_view query`,
/// `const object_mask& current`, `std::span<const click> history`:
///  1. `r.refine(rgb, query, current, history)` returns something convertible to
///     `result<feedback>`.
///  2. Feedback clicks are in pixel coordinates of `rgb`, finite and on the image (the
///     loops check this: `perception_errc::bad_feedback`). Positive clicks mark correct
///     regions, negative clicks mark errors; no negative click (or `done`) means the
///     segment is accepted.
///  3. `history` holds every click sent to the segmenter so far, in order.
///  4. A model failure is an error, never an exception.
///
/// Semantics: `refine` is const; no references to the arguments are kept.
template <class R>
concept point_refiner = requires(const R& r, image_view<rgb8> rgb, std::string_view query,
                                 const gvla::object_mask& current, std::span<const click> history) {
  { r.refine(rgb, query, current, history) } -> std::convertible_to<result<feedback>>;
};

/// @brief A model that answers points for a query on an image (or a crop of it), as
/// the zoom-in re-localisation needs.
///
/// Requirements, for `const L& l`, `image_view<rgb8> rgb`, `std::string_view query`:
///  1. `l.locate(rgb, query)` returns something convertible to
///     `result<std::vector<Eigen::Vector2d>>`.
///  2. The points are **normalised** coordinates of the given view: [0, 1], origin at
///     the view's bottom-left (the ASM convention, see core/camera.hpp); values outside
///     are rejected by the loops (`perception_errc::bad_feedback`).
///  3. A model failure is an error, never an exception.
///
/// Semantics: `locate` is const; `rgb` may be a strided sub-view of a larger image.
template <class L>
concept point_locator = requires(const L& l, image_view<rgb8> rgb, std::string_view query) {
  { l.locate(rgb, query) } -> std::convertible_to<result<std::vector<Eigen::Vector2d>>>;
};

/// @brief The null refiner: accepts every segment at once (makes refinement optional).
struct no_refiner {
  [[nodiscard]] result<feedback> refine(image_view<rgb8>, std::string_view, const gvla::object_mask&,
                                        std::span<const click>) const {
    return feedback{{}, true};
  }
};
static_assert(point_refiner<no_refiner>, "no_refiner must model point_refiner");

}  // namespace gvla
