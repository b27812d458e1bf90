// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `point_cloud` (a simple owning cloud) and the traits through which every
/// kernel reads clouds, so kernels also accept `std::vector<Eigen::Vector3f>`,
/// `Eigen::Matrix3Xf`, `std::span<const Eigen::Vector3f>` and caller types without copies.
///
/// To adapt your own type `C`, specialise `gvla::traits::cloud_traits<C>` with
/// `static std::size_t size(const C&)` and `static Eigen::Vector3f point(const C&, std::size_t)`;
/// optionally `static const float* data(const C&)` when the points are stored as
/// packed xyz float triples (kernels then take a faster contiguous path).

#include "gvla/core/image.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <span>
#include <type_traits>
#include <utility>
#include <vector>

namespace gvla {

/// @brief `std::allocator<T>` whose value-less `construct` default-initialises: a
/// `resize(n)` of a vector of trivial `T` leaves the new elements unwritten instead of
/// zeroing them (as PCL's point vectors use an allocator of their own). Construction
/// with a value (`resize(n, v)`, `push_back`, `assign`) is unchanged.
template <class T>
struct default_init_allocator : std::allocator<T> {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = default_init_allocator<U>;
  };
  default_init_allocator() noexcept = default;
  template <class U>
  default_init_allocator(const default_init_allocator<U>&) noexcept {}  // NOLINT(google-explicit-constructor)
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

/// @brief The vector type of `point_cloud::pixel_index`: a `std::vector<std::uint32_t>`
/// whose `resize` does not zero (see `default_init_allocator`), so the owning calls size
/// it for every candidate pixel and write each index once. It converts to
/// `std::span<const std::uint32_t>`; to get a `std::vector<std::uint32_t>`, copy the range
/// (`std::vector<std::uint32_t>(v.begin(), v.end())`).
using index_vector = std::vector<std::uint32_t, default_init_allocator<std::uint32_t>>;

/// @brief Sentinel for "no source pixel".
inline constexpr std::uint32_t no_pixel = 0xFFFFFFFFu;

/// @brief An owning cloud: xyz (float, metres, in the frame its producer documents),
/// optional RGB, optional source-pixel index (`y * width + x` of the depth image).
///
/// Invariant: `rgb` and `pixel_index` are each either empty or the size of `xyz`.
struct point_cloud {
  std::vector<Eigen::Vector3f> xyz;
  std::vector<rgb8> rgb;
  index_vector pixel_index;

  [[nodiscard]] std::size_t size() const noexcept { return xyz.size(); }
  [[nodiscard]] bool empty() const noexcept { return xyz.empty(); }
  [[nodiscard]] bool has_rgb() const noexcept { return !rgb.empty(); }
  [[nodiscard]] bool has_pixel_index() const noexcept { return !pixel_index.empty(); }
  /// @brief True when the optional channels are empty or match `xyz` in size.
  [[nodiscard]] bool consistent() const noexcept {
    return (rgb.empty() || rgb.size() == xyz.size()) && (pixel_index.empty() || pixel_index.size() == xyz.size());
  }
  void clear() noexcept {
    xyz.clear();
    rgb.clear();
    pixel_index.clear();
  }
  /// @brief The points as a 3 x N matrix map (no copy; valid until `xyz` reallocates).
  [[nodiscard]] Eigen::Map<const Eigen::Matrix3Xf> matrix() const noexcept {
    return {xyz.empty() ? nullptr : xyz.front().data(), 3, static_cast<Eigen::Index>(xyz.size())};
  }
  /// @brief A new cloud with the points at `indices`, all channels kept. @pre indices < size().
  [[nodiscard]] point_cloud select(std::span<const std::uint32_t> indices) const {
    point_cloud out;
    out.xyz.reserve(indices.size());
    if (has_rgb()) out.rgb.reserve(indices.size());
    if (has_pixel_index()) out.pixel_index.reserve(indices.size());
    for (const std::uint32_t i : indices) {
      out.xyz.push_back(xyz[i]);
      if (has_rgb()) out.rgb.push_back(rgb[i]);
      if (has_pixel_index()) out.pixel_index.push_back(pixel_index[i]);
    }
    return out;
  }
};
static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float), "Eigen::Vector3f must be packed xyz");

namespace traits {

/// @brief Customisation point: specialise for your cloud type (see file doc).
template <class C>
struct cloud_traits;

template <>
struct cloud_traits<point_cloud> {
  static std::size_t size(const point_cloud& c) noexcept { return c.xyz.size(); }
  static Eigen::Vector3f point(const point_cloud& c, std::size_t i) noexcept { return c.xyz[i]; }
  static const float* data(const point_cloud& c) noexcept { return c.xyz.empty() ? nullptr : c.xyz.front().data(); }
};

template <class Alloc>
struct cloud_traits<std::vector<Eigen::Vector3f, Alloc>> {
  using C = std::vector<Eigen::Vector3f, Alloc>;
  static std::size_t size(const C& c) noexcept { return c.size(); }
  static Eigen::Vector3f point(const C& c, std::size_t i) noexcept { return c[i]; }
  static const float* data(const C& c) noexcept { return c.empty() ? nullptr : c.front().data(); }
};

template <class Alloc>
struct cloud_traits<std::vector<Eigen::Vector3d, Alloc>> {
  using C = std::vector<Eigen::Vector3d, Alloc>;
  static std::size_t size(const C& c) noexcept { return c.size(); }
  static Eigen::Vector3f point(const C& c, std::size_t i) noexcept { return c[i].template cast<float>(); }
};

template <std::size_t Extent>
struct cloud_traits<std::span<const Eigen::Vector3f, Extent>> {
  using C = std::span<const Eigen::Vector3f, Extent>;
  static std::size_t size(const C& c) noexcept { return c.size(); }
  static Eigen::Vector3f point(const C& c, std::size_t i) noexcept { return c[i]; }
  static const float* data(const C& c) noexcept { return c.empty() ? nullptr : c.front().data(); }
};

template <std::size_t Extent>
struct cloud_traits<std::span<Eigen::Vector3f, Extent>> {
  using C = std::span<Eigen::Vector3f, Extent>;
  static std::size_t size(const C& c) noexcept { return c.size(); }
  static Eigen::Vector3f point(const C& c, std::size_t i) noexcept { return c[i]; }
  static const float* data(const C& c) noexcept { return c.empty() ? nullptr : c.front().data(); }
};

template <>
struct cloud_traits<Eigen::Matrix3Xf> {
  static std::size_t size(const Eigen::Matrix3Xf& c) noexcept { return static_cast<std::size_t>(c.cols()); }
  static Eigen::Vector3f point(const Eigen::Matrix3Xf& c, std::size_t i) noexcept {
    return c.col(static_cast<Eigen::Index>(i));
  }
  static const float* data(const Eigen::Matrix3Xf& c) noexcept { return c.size() == 0 ? nullptr : c.data(); }
};

template <>
struct cloud_traits<Eigen::Map<const Eigen::Matrix3Xf>> {
  using C = Eigen::Map<const Eigen::Matrix3Xf>;
  static std::size_t size(const C& c) noexcept { return static_cast<std::size_t>(c.cols()); }
  static Eigen::Vector3f point(const C& c, std::size_t i) noexcept { return c.col(static_cast<Eigen::Index>(i)); }
  static const float* data(const C& c) noexcept { return c.size() == 0 ? nullptr : c.data(); }
};

template <>
struct cloud_traits<Eigen::Matrix3Xd> {
  static std::size_t size(const Eigen::Matrix3Xd& c) noexcept { return static_cast<std::size_t>(c.cols()); }
  static Eigen::Vector3f point(const Eigen::Matrix3Xd& c, std::size_t i) noexcept {
    return c.col(static_cast<Eigen::Index>(i)).cast<float>();
  }
};

/// @brief Number of points in `c`.
template <class C>
[[nodiscard]] std::size_t size(const C& c) noexcept {
  return cloud_traits<C>::size(c);
}
/// @brief Point `i` of `c` as float xyz. @pre `i < size(c)`.
template <class C>
[[nodiscard]] Eigen::Vector3f point(const C& c, std::size_t i) noexcept {
  return cloud_traits<C>::point(c, i);
}

/// @brief True when `C` stores packed xyz float triples that `data()` exposes.
template <class C>
concept has_packed_xyz = requires(const C& c) {
  { cloud_traits<C>::data(c) } -> std::convertible_to<const float*>;
};

/// @brief Packed xyz triples of `c` (3 * size(c) floats), or nullptr when empty.
template <class C>
  requires has_packed_xyz<C>
[[nodiscard]] const float* data(const C& c) noexcept {
  return cloud_traits<C>::data(c);
}

}  // namespace traits

/// @brief A type the cloud kernels accept (see `traits::cloud_traits`).
template <class C>
concept point_cloud_like = requires(const C& c, std::size_t i) {
  { traits::cloud_traits<C>::size(c) } -> std::convertible_to<std::size_t>;
  { traits::cloud_traits<C>::point(c, i) } -> std::convertible_to<Eigen::Vector3f>;
};

}  // namespace gvla
