// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief What segmenters and point refiners exchange: `object_mask` (label, role, score,
/// owning binary mask), `click` (a positive / negative point), `feedback`, and the
/// `gvla.perception` error codes.
///
/// Pixel coordinates follow core/camera.hpp: continuous, origin top-left, the centre
/// of pixel (i, j) at (i, j).

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief Codes of the perception area (category "gvla.perception").
enum class perception_errc : std::uint8_t {
  no_segments = 1,       ///< the segmenter found nothing for the query
  empty_mask,            ///< a segment whose mask has no set pixel
  unknown_placeholder,   ///< a prompt template uses a `{name}` the builder does not know
  missing_placeholder,   ///< a prompt template lacks `{quest}`
  bad_template,          ///< a prompt template with an unmatched `{` or `}`
  empty_query,           ///< an empty task / query text
  too_few_points,        ///< an object keeps fewer points than the configured minimum
  bad_feedback,          ///< a refiner / locator returned a non-finite or off-image point
  no_points,             ///< a locator returned no point
  no_target,             ///< no perceived object has the `target` role
  invalid_settings,      ///< a perception setting outside its domain (the message names the field)
};

[[nodiscard]] constexpr const char* category_name(perception_errc) noexcept { return "gvla.perception"; }

[[nodiscard]] constexpr std::string_view describe(perception_errc e) noexcept {
  switch (e) {
    case perception_errc::no_segments: return "no segments";
    case perception_errc::empty_mask: return "empty mask";
    case perception_errc::unknown_placeholder: return "unknown placeholder";
    case perception_errc::missing_placeholder: return "missing placeholder";
    case perception_errc::bad_template: return "bad template";
    case perception_errc::empty_query: return "empty query";
    case perception_errc::too_few_points: return "too few points";
    case perception_errc::bad_feedback: return "bad feedback";
    case perception_errc::no_points: return "no points";
    case perception_errc::no_target: return "no target object";
    case perception_errc::invalid_settings: return "invalid settings";
  }
  return "unknown perception error";
}

[[nodiscard]] inline std::error_code make_error_code(perception_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<perception_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::perception_errc> : std::true_type {};

namespace gvla {

/// @brief One segmented object.
///
/// `mask` is owning, the size of the image it was segmented from; a pixel belongs
/// to the object when its byte is non-zero (0/1 and 0/255 masks both work).
struct object_mask {
  std::string label;
  object_role role{object_role::target};
  double score{1.0};  ///< the model's confidence, [0, 1] by convention (must be finite, `check_segment`; the range is not checked)
  image<std::uint8_t> mask;

  /// @brief The mask as a `binary_mask` view (valid while `*this` lives and is unchanged).
  [[nodiscard]] binary_mask mask_view() const noexcept { return binary_mask{mask.view()}; }
};

/// @brief A click for an interactive segmenter: a point in pixel coordinates, positive
/// (belongs to the object) or negative (does not).
struct click {
  Eigen::Vector2d px{0.0, 0.0};
  bool positive{true};
  friend bool operator==(const click&, const click&) = default;
};

/// @brief A refiner's verdict on a segment: clicks that mark correct regions (positive)
/// and errors (negative), or `done`. "No negative click" also means done.
struct feedback {
  std::vector<click> clicks;
  bool done{false};

  [[nodiscard]] std::size_t negatives() const noexcept {
    std::size_t n = 0;
    for (const auto& c : clicks) n += c.positive ? 0u : 1u;
    return n;
  }
};

/// @brief Number of set pixels of a mask.
[[nodiscard]] inline std::size_t count_set(const image<std::uint8_t>& mask) noexcept {
  std::size_t n = 0;
  for (const std::uint8_t v : mask.storage()) n += v != 0 ? 1u : 0u;
  return n;
}

/// @brief Whether any pixel of a mask is set: stops at the first set byte found, scanning
/// 64 bytes per step (the same answer as `count_set(mask) != 0`). A first pass reads one
/// 64-byte block in eight (an object's pixels span many rows, so it usually meets one
/// early, after an eighth of the reads), the second pass every block.
[[nodiscard]] GVLA_INLINE bool any_set(const image<std::uint8_t>& mask) noexcept
#if GVLA_HEADER_BODIES
{
  const std::vector<std::uint8_t>& px = mask.storage();
  const std::uint8_t* p = px.data();
  const std::size_t n = px.size();
  auto block_set = [p](std::size_t i) noexcept {
    std::uint64_t w[8];
    std::memcpy(w, p + i, 64);
    return (w[0] | w[1] | w[2] | w[3] | w[4] | w[5] | w[6] | w[7]) != 0;
  };
  for (std::size_t i = 0; i + 64 <= n; i += 8 * 64)
    if (block_set(i)) return true;
  std::size_t i = 0;
  for (; i + 64 <= n; i += 64)
    if (block_set(i)) return true;
  for (; i < n; ++i)
    if (p[i] != 0) return true;
  return false;
}
#else
;
#endif

/// @brief `core_errc::invalid_argument` when the segment's score is not finite (a NaN
/// would order nothing when segments are ranked).
[[nodiscard]] inline result<void> check_score(const object_mask& s) {
  if (!std::isfinite(s.score)) return make_error(core_errc::invalid_argument, "score of '" + s.label + "' is not finite");
  return {};
}

/// @brief `core_errc::shape_mismatch` unless the segment's mask has the image's size,
/// `perception_errc::empty_mask` when no pixel is set, and `check_score`.
template <class T>
[[nodiscard]] result<void> check_segment(const object_mask& s, const image_view<T>& img) {
  if (s.mask.width() != img.width() || s.mask.height() != img.height())
    return make_error(core_errc::shape_mismatch,
                      "mask of '" + s.label + "' is " + std::to_string(s.mask.width()) + "x" +
                          std::to_string(s.mask.height()) + " but the image is " + std::to_string(img.width()) +
                          "x" + std::to_string(img.height()));
  if (!any_set(s.mask)) return make_error(perception_errc::empty_mask, "mask of '" + s.label + "' is empty");
  return check_score(s);
}

/// @brief `perception_errc::bad_feedback` unless every click is finite and on a
/// `width x height` image (see `pinhole::in_image` for the extent).
[[nodiscard]] GVLA_INLINE result<void> check_clicks(const std::vector<click>& clicks, int width, int height)
#if GVLA_HEADER_BODIES
{
  for (std::size_t i = 0; i < clicks.size(); ++i) {
    const Eigen::Vector2d& p = clicks[i].px;
    if (!p.allFinite() || p.x() < -0.5 || p.y() < -0.5 || p.x() >= width - 0.5 || p.y() >= height - 0.5)
      return make_error(perception_errc::bad_feedback, "click outside the image or not finite", std::nullopt, i);
  }
  return {};
}
#else
;
#endif

}  // namespace gvla
