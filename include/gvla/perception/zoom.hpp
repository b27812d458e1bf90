// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Zoom-in re-localisation (the paper's appendix): after a point is found, crop a
/// quarter of the original image (half width x half height) centred on it, clamped to
/// the image, ask the locator again on the crop, and map its answer back to full-image
/// pixels. "Each point is recognized three times in total": `rounds = 3` recognitions,
/// the first on the full image and two on crops.
///
/// **Crop arithmetic** (exact, integers). For an image `W x H` and a point `(u, v)`
/// (continuous pixel coordinates, see core/camera.hpp):
///  - crop size `cw = max(1, floor(W * side_fraction))`, `ch = max(1, floor(H * side_fraction))`
///    (`side_fraction = 0.5` by default, so a 5-pixel-wide image gives 2-pixel crops);
///  - centre pixel `c = (clamp(round_half_up(u), 0, W - 1), clamp(round_half_up(v), 0, H - 1))`
///    (`round_half_up` of core/camera.hpp: floor(u + 0.5) without its rounding error);
///  - origin `x0 = clamp(c.x - cw / 2, 0, W - cw)`, `y0 = clamp(c.y - ch / 2, 0, H - ch)`
///    (integer division; an odd crop is exactly centred, an even one has the centre pixel
///    at column `cw / 2` of the crop);
///  - a normalised answer `p_n` on the crop (origin bottom-left of the crop) maps back to
///    `normalized_to_pixel(p_n, cw, ch) + (x0, y0)`.
///
/// Of the locator's points on a crop, the one nearest (in full-image pixels) to the
/// previous estimate is taken (ties: the first). A locator failure, an empty answer or a
/// point outside [0, 1] stops the zoom for that point and keeps the previous estimate
/// (the error is reported in `zoom_trace::stop_error`).

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/object_mask.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief An integer crop rectangle of an image: columns `[x0, x0 + width)`, rows `[y0, y0 + height)`.
struct crop_rect {
  int x0{0}, y0{0}, width{0}, height{0};
  friend constexpr bool operator==(const crop_rect&, const crop_rect&) = default;
};

/// @brief Zoom settings.
struct zoom_options {
  int rounds{3};               ///< recognitions per point in total, the first included (>= 1)
  double side_fraction{0.5};   ///< crop side as a fraction of the image side, (0, 1]; 0.5 = a quarter of the area

  /// @brief Nothing, or `perception_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    if (rounds < 1) return setting_error(perception_errc::invalid_settings, "zoom_options::rounds", "must be >= 1", rounds);
    if (!(side_fraction > 0.0 && side_fraction <= 1.0))
      return setting_error(perception_errc::invalid_settings, "zoom_options::side_fraction", "must be in (0, 1]",
                           side_fraction);
    return {};
  }
};

/// @brief One recognition of a point.
struct zoom_step {
  crop_rect crop{};           ///< the view the locator saw (the full image for the first recognition)
  Eigen::Vector2d px{0, 0};   ///< the estimate after this step, full-image pixel coordinates
};

/// @brief The history of one point.
struct zoom_trace {
  Eigen::Vector2d px{0, 0};         ///< the final estimate, full-image pixel coordinates
  std::vector<zoom_step> steps;     ///< every recognition, in order
  std::optional<error> stop_error;  ///< why the zoom stopped early, if it did
};

/// @brief The crop centred on `uv` (see file doc for the exact arithmetic).
/// @pre `width, height >= 1`, `uv` finite, `0 < side_fraction <= 1` (throws std::invalid_argument otherwise).
[[nodiscard]] GVLA_INLINE crop_rect zoom_crop(const Eigen::Vector2d& uv, int width, int height, double side_fraction = 0.5)
#if GVLA_HEADER_BODIES
{
  if (width < 1 || height < 1) throw std::invalid_argument("zoom_crop: empty image");
  if (!(side_fraction > 0.0 && side_fraction <= 1.0)) throw std::invalid_argument("zoom_crop: side_fraction not in (0, 1]");
  if (!uv.allFinite()) throw std::invalid_argument("zoom_crop: point not finite");
  const int cw = std::max(1, static_cast<int>(std::floor(width * side_fraction)));
  const int ch = std::max(1, static_cast<int>(std::floor(height * side_fraction)));
  const double fx = std::clamp(round_half_up(uv.x()), 0.0, static_cast<double>(width - 1));
  const double fy = std::clamp(round_half_up(uv.y()), 0.0, static_cast<double>(height - 1));
  const int cx = static_cast<int>(fx), cy = static_cast<int>(fy);
  const int x0 = std::clamp(cx - cw / 2, 0, width - cw);
  const int y0 = std::clamp(cy - ch / 2, 0, height - ch);
  return crop_rect{x0, y0, cw, ch};
}
#else
;
#endif

/// @brief A normalised point on a crop (origin bottom-left of the crop) to full-image pixels.
[[nodiscard]] inline Eigen::Vector2d crop_to_image(const Eigen::Vector2d& p_n, const crop_rect& crop) noexcept {
  return normalized_to_pixel(p_n, crop.width, crop.height) + Eigen::Vector2d(crop.x0, crop.y0);
}

/// @brief Full-image pixels to a normalised point on a crop (inverse of `crop_to_image`).
[[nodiscard]] inline Eigen::Vector2d image_to_crop(const Eigen::Vector2d& uv, const crop_rect& crop) noexcept {
  return pixel_to_normalized(uv - Eigen::Vector2d(crop.x0, crop.y0), crop.width, crop.height);
}

namespace detail {

[[nodiscard]] GVLA_INLINE result<void> check_normalised(const std::vector<Eigen::Vector2d>& pts)
#if GVLA_HEADER_BODIES
{
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto& p = pts[i];
    if (!p.allFinite() || p.x() < 0.0 || p.x() > 1.0 || p.y() < 0.0 || p.y() > 1.0)
      return make_error(perception_errc::bad_feedback, "locator point outside [0, 1] or not finite", std::nullopt, i);
  }
  return {};
}
#else
;
#endif

}  // namespace detail

/// @brief Re-localises one already found point with `rounds - 1` crops (the first
/// recognition is the one that produced `start_px`).
/// @param start_px the first estimate, full-image pixel coordinates (finite).
/// @return the trace (its first step is the start on the full image), or
/// `core_errc::empty_input` (empty image), `core_errc::out_of_range` (start not finite),
/// `perception_errc::invalid_settings` (`opt.validate()`).
/// Model failures do not fail the call: see `zoom_trace::stop_error`.
template <class L>
[[nodiscard]] result<zoom_trace> zoom_relocalise(const L& locator, image_view<rgb8> rgb, std::string_view query,
                                                 const Eigen::Vector2d& start_px, const zoom_options& opt = {}) {
  static_assert(point_locator<L>,
                "L must provide locate(image_view<rgb8>, std::string_view) -> result<std::vector<Eigen::Vector2d>>");
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (rgb.empty()) return make_error(core_errc::empty_input, "empty image");
  if (!start_px.allFinite()) return make_error(core_errc::out_of_range, "start point not finite");
  zoom_trace t;
  t.px = start_px;
  t.steps.push_back(zoom_step{crop_rect{0, 0, rgb.width(), rgb.height()}, start_px});
  for (int r = 1; r < opt.rounds; ++r) {
    const crop_rect c = zoom_crop(t.px, rgb.width(), rgb.height(), opt.side_fraction);
    result<std::vector<Eigen::Vector2d>> pts = locator.locate(rgb.sub(c.x0, c.y0, c.width, c.height), query);
    if (!pts) {
      t.stop_error = std::move(pts.error());
      break;
    }
    if (pts->empty()) {
      t.stop_error = error{make_error_code(perception_errc::no_points), "the locator found no point on the crop", {}, {}};
      break;
    }
    if (auto ok = detail::check_normalised(*pts); !ok) {
      t.stop_error = ok.error();
      break;
    }
    Eigen::Vector2d best = crop_to_image((*pts)[0], c);
    double best_d = (best - t.px).squaredNorm();
    for (std::size_t i = 1; i < pts->size(); ++i) {
      const Eigen::Vector2d q = crop_to_image((*pts)[i], c);
      const double d = (q - t.px).squaredNorm();
      if (d < best_d) {
        best = q;
        best_d = d;
      }
    }
    t.px = best;
    t.steps.push_back(zoom_step{c, best});
  }
  return t;
}

/// @brief Locates points on the full image (the first recognition) and re-localises
/// each with `rounds - 1` crops.
/// @return one trace per point found, or the locator's error on the full image,
/// `perception_errc::no_points` (nothing found), `perception_errc::bad_feedback` (a point
/// outside [0, 1]; index = point), `perception_errc::invalid_settings` (`opt.validate()`).
/// Example: `auto traces = gvla::locate_and_zoom(vlm, rgb, "the handle of the mug");`
template <class L>
[[nodiscard]] result<std::vector<zoom_trace>> locate_and_zoom(const L& locator, image_view<rgb8> rgb,
                                                              std::string_view query, const zoom_options& opt = {}) {
  static_assert(point_locator<L>,
                "L must provide locate(image_view<rgb8>, std::string_view) -> result<std::vector<Eigen::Vector2d>>");
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (rgb.empty()) return make_error(core_errc::empty_input, "empty image");
  result<std::vector<Eigen::Vector2d>> first = locator.locate(rgb, query);
  if (!first) return forward_error(std::move(first.error()));
  if (first->empty()) return make_error(perception_errc::no_points, "the locator found no point");
  if (auto ok = detail::check_normalised(*first); !ok) return forward_error(ok.error());
  std::vector<zoom_trace> out;
  out.reserve(first->size());
  for (const auto& p_n : *first) {
    auto t = zoom_relocalise(locator, rgb, query, normalized_to_pixel(p_n, rgb.width(), rgb.height()), opt);
    if (!t) return forward_error(std::move(t.error()));
    out.push_back(std::move(*t));
  }
  return out;
}

}  // namespace gvla
