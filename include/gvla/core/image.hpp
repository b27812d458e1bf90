// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Non-owning strided image views (depth, RGB, masks, labels) and a small
/// owning `image<T>`.
///
/// Pixel addressing: `(x, y)` with x the column in [0, width) and y the row in
/// [0, height), origin at the top-left. Rows are `row_stride_bytes` apart, which
/// must be at least `width * sizeof(T)` and a multiple of `alignof(T)`.
///
/// Views **do not own** their pixels: the caller keeps the buffer alive and
/// unchanged while a view (or anything that holds one) is used. Views are cheap
/// to copy. Reading through a view is thread-safe.

#include "gvla/core/result.hpp"

#include <cassert>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <type_traits>
#include <vector>

namespace gvla {

/// @brief One RGB pixel, 8 bits per channel.
struct rgb8 {
  std::uint8_t r{0}, g{0}, b{0};
  friend constexpr bool operator==(const rgb8&, const rgb8&) = default;
};
static_assert(sizeof(rgb8) == 3, "rgb8 must be tightly packed");

/// @brief Largest accepted image side in pixels; larger sizes are `core_errc::too_large`.
inline constexpr int max_image_side = 1 << 15;

/// @brief A read-only, strided, non-owning view of a `height x width` image of `T`.
template <class T>
class image_view {
 public:
  using value_type = T;

  constexpr image_view() = default;

  /// @brief Tightly packed rows (`row_stride_bytes = width * sizeof(T)`).
  /// @pre `data` points at `width * height` elements (unchecked), `width, height >= 0`.
  constexpr image_view(const T* data, int width, int height) noexcept
      : image_view(data, width, height, static_cast<std::ptrdiff_t>(width) * std::ptrdiff_t{sizeof(T)}) {}

  /// @brief Strided rows.
  /// @pre `row_stride_bytes >= width * sizeof(T)` and a multiple of `alignof(T)`.
  constexpr image_view(const T* data, int width, int height, std::ptrdiff_t row_stride_bytes) noexcept
      : data_(data), width_(width), height_(height), stride_(row_stride_bytes) {
    assert(width >= 0 && height >= 0);
    assert(row_stride_bytes >= static_cast<std::ptrdiff_t>(width) * std::ptrdiff_t{sizeof(T)});
    assert(row_stride_bytes % std::ptrdiff_t{alignof(T)} == 0);
  }

  /// @brief Checked construction over a span: an error when the span is too
  /// short for the shape, or the shape is negative or absurd.
  [[nodiscard]] static result<image_view> create(std::span<const T> data, int width, int height,
                                                 std::ptrdiff_t row_stride_bytes = -1) {
    if (width < 0 || height < 0)
      return make_error(core_errc::invalid_argument, "negative image size");
    if (width > max_image_side || height > max_image_side)
      return make_error(core_errc::too_large, "image side larger than gvla::max_image_side");
    const std::ptrdiff_t packed = static_cast<std::ptrdiff_t>(width) * std::ptrdiff_t{sizeof(T)};
    if (row_stride_bytes < 0) row_stride_bytes = packed;
    if (row_stride_bytes < packed || row_stride_bytes % std::ptrdiff_t{sizeof(T)} != 0)
      return make_error(core_errc::invalid_argument, "row stride smaller than a row or not a multiple of the pixel size");
    const std::size_t need_bytes =
        height == 0 ? 0
                    : static_cast<std::size_t>(row_stride_bytes) * static_cast<std::size_t>(height - 1) +
                          static_cast<std::size_t>(packed);
    if (data.size_bytes() < need_bytes)
      return make_error(core_errc::shape_mismatch, "buffer smaller than the image shape");
    return image_view(data.data(), width, height, row_stride_bytes);
  }

  [[nodiscard]] constexpr int width() const noexcept { return width_; }
  [[nodiscard]] constexpr int height() const noexcept { return height_; }
  [[nodiscard]] constexpr std::ptrdiff_t row_stride_bytes() const noexcept { return stride_; }
  [[nodiscard]] constexpr bool empty() const noexcept { return width_ == 0 || height_ == 0; }
  [[nodiscard]] constexpr std::size_t size() const noexcept {
    return static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_);
  }
  [[nodiscard]] constexpr bool is_packed() const noexcept {
    return stride_ == static_cast<std::ptrdiff_t>(width_) * std::ptrdiff_t{sizeof(T)};
  }
  [[nodiscard]] constexpr const T* data() const noexcept { return data_; }

  /// @brief Pointer to the first pixel of row `y`. @pre `0 <= y < height()`.
  [[nodiscard]] const T* row(int y) const noexcept {
    assert(y >= 0 && y < height_);
    return reinterpret_cast<const T*>(reinterpret_cast<const std::byte*>(data_) +
                                      static_cast<std::ptrdiff_t>(y) * stride_);
  }
  /// @brief Pixel at column x, row y. @pre inside the image (debug-asserted).
  [[nodiscard]] const T& operator()(int x, int y) const noexcept {
    assert(x >= 0 && x < width_);
    return row(y)[x];
  }
  [[nodiscard]] constexpr bool contains(int x, int y) const noexcept {
    return x >= 0 && y >= 0 && x < width_ && y < height_;
  }
  /// @brief A sub-view (no copy). @pre the rectangle lies inside the image.
  [[nodiscard]] image_view sub(int x0, int y0, int w, int h) const noexcept {
    assert(x0 >= 0 && y0 >= 0 && w >= 0 && h >= 0 && x0 + w <= width_ && y0 + h <= height_);
    return image_view(h == 0 ? data_ : row(y0) + x0, w, h, stride_);
  }

 private:
  const T* data_{nullptr};
  int width_{0};
  int height_{0};
  std::ptrdiff_t stride_{0};
};

/// @brief True for the depth pixel types gvla reads: `float` metres or `uint16_t` units.
template <class T>
inline constexpr bool is_depth_pixel_v = std::is_same_v<T, float> || std::is_same_v<T, std::uint16_t>;

/// @brief A depth image view with its unit: `metres = value / depth_scale`.
///
/// `depth_view<float>` holds metres (scale 1 unless given); `depth_view<std::uint16_t>`
/// requires the scale explicitly (1000 for millimetres). A stored value of 0,
/// NaN, +-inf or a negative value is invalid and never becomes a point.
template <class T>
class depth_view {
  static_assert(is_depth_pixel_v<T>, "depth pixels are float (metres) or std::uint16_t (with a depth scale)");

 public:
  using value_type = T;
  constexpr depth_view() = default;

  /// @brief Float depth in metres.
  constexpr explicit depth_view(image_view<T> pixels) noexcept
    requires std::is_same_v<T, float>
      : pixels_(pixels) {}

  /// @brief Depth with an explicit scale (`metres = value / depth_scale`).
  /// @pre `depth_scale` finite and > 0 (checked by `create`; asserted here).
  constexpr depth_view(image_view<T> pixels, float depth_scale) noexcept
      : pixels_(pixels), scale_(depth_scale) {
    assert(std::isfinite(depth_scale) && depth_scale > 0.0f);
  }

  /// @brief Checked construction: a bad scale is `core_errc::invalid_argument`.
  [[nodiscard]] static result<depth_view> create(image_view<T> pixels, float depth_scale) {
    if (!(std::isfinite(depth_scale) && depth_scale > 0.0f))
      return make_error(core_errc::invalid_argument, "depth_scale must be finite and > 0");
    return depth_view(pixels, depth_scale);
  }

  [[nodiscard]] constexpr const image_view<T>& pixels() const noexcept { return pixels_; }
  [[nodiscard]] constexpr float depth_scale() const noexcept { return scale_; }
  [[nodiscard]] constexpr int width() const noexcept { return pixels_.width(); }
  [[nodiscard]] constexpr int height() const noexcept { return pixels_.height(); }

  /// @brief Depth in metres at (x, y), or NaN when the stored value is invalid.
  [[nodiscard]] float metres(int x, int y) const noexcept {
    const T v = pixels_(x, y);
    if constexpr (std::is_same_v<T, float>) {
      const float m = scale_ == 1.0f ? v : v / scale_;  // metres stored: v / 1 is v, without the division
      return (m > 0.0f && m < std::numeric_limits<float>::infinity()) ? m
                                                                       : std::numeric_limits<float>::quiet_NaN();
    } else {
      return v == 0 ? std::numeric_limits<float>::quiet_NaN() : static_cast<float>(v) / scale_;
    }
  }

 private:
  image_view<T> pixels_{};
  float scale_{1.0f};
};

/// @brief A binary mask: a pixel is set when its byte is non-zero.
struct binary_mask {
  image_view<std::uint8_t> pixels;
  [[nodiscard]] bool operator()(int x, int y) const noexcept { return pixels(x, y) != 0; }
  [[nodiscard]] int width() const noexcept { return pixels.width(); }
  [[nodiscard]] int height() const noexcept { return pixels.height(); }
};

/// @brief An instance-label image restricted to one label: a pixel is set when it equals `label`.
template <class L>
struct label_mask {
  static_assert(std::is_same_v<L, std::uint8_t> || std::is_same_v<L, std::uint16_t>,
                "instance labels are uint8 or uint16");
  image_view<L> pixels;
  L label{};
  [[nodiscard]] bool operator()(int x, int y) const noexcept { return pixels(x, y) == label; }
  [[nodiscard]] int width() const noexcept { return pixels.width(); }
  [[nodiscard]] int height() const noexcept { return pixels.height(); }
};

/// @brief A mask model: a width, a height and a per-pixel predicate.
template <class M>
concept mask_like = requires(const M& m, int x, int y) {
  { m(x, y) } -> std::convertible_to<bool>;
  { m.width() } -> std::convertible_to<int>;
  { m.height() } -> std::convertible_to<int>;
};

/// @brief `core_errc::shape_mismatch` unless both images have the same size.
template <class A, class B>
[[nodiscard]] inline result<void> check_same_shape(const A& a, const B& b, const char* what = "images") {
  if (a.width() != b.width() || a.height() != b.height())
    return make_error(core_errc::shape_mismatch,
                      std::string(what) + " differ in size: " + std::to_string(a.width()) + "x" +
                          std::to_string(a.height()) + " vs " + std::to_string(b.width()) + "x" +
                          std::to_string(b.height()));
  return {};
}

/// @brief A small owning image (packed rows). Copyable; `view()` does not outlive it.
template <class T>
class image {
 public:
  image() = default;
  image(int width, int height, T fill = T{}) : width_(width), height_(height) {
    assert(width >= 0 && height >= 0);
    pixels_.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), fill);
  }
  [[nodiscard]] int width() const noexcept { return width_; }
  [[nodiscard]] int height() const noexcept { return height_; }
  [[nodiscard]] bool empty() const noexcept { return pixels_.empty(); }
  [[nodiscard]] T& operator()(int x, int y) noexcept {
    assert(x >= 0 && y >= 0 && x < width_ && y < height_);
    return pixels_[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(x)];
  }
  [[nodiscard]] const T& operator()(int x, int y) const noexcept {
    assert(x >= 0 && y >= 0 && x < width_ && y < height_);
    return pixels_[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(x)];
  }
  [[nodiscard]] T* data() noexcept { return pixels_.data(); }
  [[nodiscard]] const T* data() const noexcept { return pixels_.data(); }
  [[nodiscard]] std::vector<T>& storage() noexcept { return pixels_; }
  [[nodiscard]] const std::vector<T>& storage() const noexcept { return pixels_; }
  [[nodiscard]] image_view<T> view() const noexcept { return image_view<T>(pixels_.data(), width_, height_); }

 private:
  int width_{0};
  int height_{0};
  std::vector<T> pixels_;
};

}  // namespace gvla
