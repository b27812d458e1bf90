// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `kdtree<C>`: exact nearest-neighbour, k-nearest and radius queries over any
/// `point_cloud_like` cloud, a thin facade over nanoflann 1.4 (`KDTreeSingleIndexAdaptor`,
/// L2, 3-D, `uint32_t` indices).
///
/// **Units.** nanoflann works on *squared* distances (its `radiusSearch` takes r², its
/// results hold d²). This facade hides that: every radius it takes and every
/// `neighbor::distance` it returns is in **metres**, not squared.
///
/// **Exactness.** The comparisons are made on single-precision squared distances
/// `d² = (q.x - p.x)² + (q.y - p.y)² + (q.z - p.z)²` (summed in that order, in float):
///  - `radius(q, r)` returns exactly the points with `d² <= r * r` (closed ball: a point at
///    distance exactly `r` is returned);
///  - `knn(q, k)` returns the `k` smallest `(d², index)` pairs: sorted by distance, **ties by
///    the lower index**, the same answer as a brute-force sort of all points by `(d², index)`;
///  - `neighbor::distance` is `sqrt(d²)` (float).
///
/// **Non-finite points** (any coordinate NaN or +-inf) are skipped when the tree is built:
/// they are never returned; `size()` counts the indexed (finite) points and `skipped()` the
/// rest. Returned indices are always indices into the original cloud.
///
/// **Degenerate queries** never fail and never invoke UB: an empty cloud, `k == 0`, a
/// negative or NaN radius, or a non-finite query point give no results (`nearest` gives
/// `nullopt`, `any_within` gives false). A radius of +inf returns every indexed point.
/// Points so far away that `d²` overflows float (about 1.8e19 m) are not found.
///
/// **Ownership and lifetime.** The tree **does not own** the cloud. When the cloud stores
/// packed xyz floats (`traits::has_packed_xyz<C>`) and all its points are finite, the tree
/// reads the cloud's memory directly, so the cloud must outlive the tree and must not
/// change (or move its storage) while the tree is used. Otherwise the tree keeps a packed
/// copy of the finite points (3 floats + 1 index per point). Either way, treat the cloud
/// as borrowed. The tree is non-copyable and movable (a moved-from tree is empty).
///
/// **Thread-safety.** All const queries may run concurrently on one tree.
///
/// Example:
/// @code
///   gvla::point_cloud cloud = ...;               // metres, any frame
///   gvla::kdtree tree(cloud);                    // builds the index
///   std::vector<gvla::neighbor> hits;            // reused across queries
///   tree.radius(p, 0.01f, hits);                 // all points within 1 cm, nearest first
///   auto nn = tree.knn(p, 16);                   // 16 nearest, ties by index
/// @endcode

#include "gvla/core/cloud.hpp"

#include <Eigen/Core>
#include <nanoflann.hpp>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <type_traits>
#include <vector>

namespace gvla {

/// @brief One query hit: the index of the point in the original cloud and its distance
/// to the query in metres (NOT squared).
struct neighbor {
  std::uint32_t index{0};
  float distance{0.0f};
  friend constexpr bool operator==(const neighbor&, const neighbor&) = default;
};
static_assert(sizeof(neighbor) == 8 && std::is_trivially_copyable_v<neighbor>, "neighbor is two packed 32-bit fields");

namespace detail {

/// @brief nanoflann dataset adaptor over packed xyz floats (the cloud's or an owned copy).
struct kd_packed_adaptor {
  const float* xyz{nullptr};
  std::size_t count{0};
  std::array<float, 3> lo{0.0f, 0.0f, 0.0f};  ///< bounding box of the points, metres
  std::array<float, 3> hi{0.0f, 0.0f, 0.0f};

  [[nodiscard]] std::size_t kdtree_get_point_count() const noexcept { return count; }
  [[nodiscard]] float kdtree_get_pt(std::uint32_t i, std::size_t d) const noexcept {
    return xyz[3 * static_cast<std::size_t>(i) + d];
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox& bb) const noexcept {
    for (std::size_t d = 0; d < 3; ++d) {
      bb[d].low = lo[d];
      bb[d].high = hi[d];
    }
    return true;
  }
};

using kd_metric = nanoflann::L2_Simple_Adaptor<float, kd_packed_adaptor, float, std::uint32_t>;
using kd_index = nanoflann::KDTreeSingleIndexAdaptor<kd_metric, kd_packed_adaptor, 3, std::uint32_t>;

/// @brief A pruning bound slightly above `d2`: nanoflann tests candidates with a strict
/// `<` and updates its lower bounds incrementally in float, so the bound it sees is raised
/// by a few ulps while the result sets below make the exact `<=` decision themselves.
[[nodiscard]] inline float kd_inflate(float d2) noexcept {
  return d2 + d2 * 0x1p-17f + std::numeric_limits<float>::denorm_min();
}

/// @brief (d², index) order: the total order of the facade's answers.
[[nodiscard]] constexpr bool kd_less(float da, std::uint32_t ia, float db, std::uint32_t ib) noexcept {
  return da < db || (da == db && ia < ib);
}

/// @brief k-nearest result set writing (index, d²) into a caller buffer, ties by index.
class kd_knn_set {
 public:
  using DistanceType = float;
  using IndexType = std::uint32_t;

  kd_knn_set(neighbor* out, std::size_t capacity) noexcept : out_(out), cap_(capacity) {}

  [[nodiscard]] std::size_t size() const noexcept { return count_; }
  [[nodiscard]] bool full() const noexcept { return count_ == cap_; }
  [[nodiscard]] float worstDist() const noexcept { return bound_; }

  bool addPoint(float d2, std::uint32_t index) noexcept {
    if (count_ == cap_) {
      const neighbor& w = out_[cap_ - 1];
      if (!kd_less(d2, index, w.distance, w.index)) return true;
    }
    std::size_t i = count_ < cap_ ? count_ : cap_ - 1;
    while (i > 0 && kd_less(d2, index, out_[i - 1].distance, out_[i - 1].index)) {
      out_[i] = out_[i - 1];
      --i;
    }
    out_[i] = neighbor{index, d2};
    if (count_ < cap_) ++count_;
    if (count_ == cap_) bound_ = kd_inflate(out_[cap_ - 1].distance);
    return true;
  }

 private:
  neighbor* out_;
  std::size_t cap_;
  std::size_t count_{0};
  float bound_{std::numeric_limits<float>::infinity()};
};

/// @brief Radius result set: every point with d² <= r², as (index, d²), unsorted.
class kd_radius_set {
 public:
  using DistanceType = float;
  using IndexType = std::uint32_t;

  kd_radius_set(std::vector<neighbor>& out, float r2) noexcept : out_(out), r2_(r2), bound_(kd_inflate(r2)) {}

  [[nodiscard]] std::size_t size() const noexcept { return out_.size(); }
  [[nodiscard]] bool full() const noexcept { return true; }
  [[nodiscard]] float worstDist() const noexcept { return bound_; }
  bool addPoint(float d2, std::uint32_t index) {
    if (d2 <= r2_) out_.push_back(neighbor{index, d2});
    return true;
  }

 private:
  std::vector<neighbor>& out_;
  float r2_;
  float bound_;
};

/// @brief Stops the search at the first point with d² <= r².
class kd_any_set {
 public:
  using DistanceType = float;
  using IndexType = std::uint32_t;

  explicit kd_any_set(float r2) noexcept : r2_(r2), bound_(kd_inflate(r2)) {}

  [[nodiscard]] std::size_t size() const noexcept { return found_ ? 1 : 0; }
  [[nodiscard]] bool full() const noexcept { return true; }
  [[nodiscard]] float worstDist() const noexcept { return bound_; }
  bool addPoint(float d2, std::uint32_t) noexcept {
    if (d2 <= r2_) {
      found_ = true;
      return false;  // stop the search
    }
    return true;
  }
  [[nodiscard]] bool found() const noexcept { return found_; }

 private:
  float r2_;
  float bound_;
  bool found_{false};
};

/// @brief The cloud-type independent part of `kdtree`: the adaptor, an optional owned
/// copy of the finite points, the compact-to-original index map and the nanoflann index.
/// Heap-allocated by `kdtree` so nanoflann's reference to the adaptor stays valid on move.
class kd_core {
 public:
  kd_core() = default;
  kd_core(const kd_core&) = delete;
  kd_core& operator=(const kd_core&) = delete;

  /// @brief Builds from packed xyz triples (`n` points). Copies only when some point is
  /// not finite.
  void build_packed(const float* xyz, std::size_t n, std::size_t leaf_size) {
    // One pass: count the finite points and take their bounding box.
    std::size_t finite = 0;
    std::array<float, 3> lo{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
                            std::numeric_limits<float>::max()};
    std::array<float, 3> hi{-lo[0], -lo[1], -lo[2]};
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = xyz + 3 * i;
      if (!finite3(p)) continue;
      ++finite;
      for (std::size_t d = 0; d < 3; ++d) {
        lo[d] = std::min(lo[d], p[d]);
        hi[d] = std::max(hi[d], p[d]);
      }
    }
    adaptor_.lo = lo;
    adaptor_.hi = hi;
    if (finite == n) {
      adaptor_.xyz = xyz;
      adaptor_.count = n;
    } else {
      owned_.reserve(3 * finite);
      remap_.reserve(finite);
      for (std::size_t i = 0; i < n; ++i) {
        const float* p = xyz + 3 * i;
        if (!finite3(p)) continue;
        owned_.insert(owned_.end(), p, p + 3);
        remap_.push_back(static_cast<std::uint32_t>(i));
      }
      adaptor_.xyz = owned_.data();
      adaptor_.count = finite;
    }
    skipped_ = n - finite;
    finish(leaf_size, /*have_bbox=*/true);
  }

  /// @brief Builds from any cloud through the traits (always copies the finite points).
  template <class C>
  void build_traits(const C& cloud, std::size_t n, std::size_t leaf_size) {
    owned_.reserve(3 * n);
    bool all_finite = true;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      if (!p.allFinite()) {
        if (all_finite) {  // first skipped point: start the index map
          all_finite = false;
          remap_.reserve(n);
          for (std::size_t j = 0; j < i; ++j) remap_.push_back(static_cast<std::uint32_t>(j));
        }
        continue;
      }
      owned_.insert(owned_.end(), {p.x(), p.y(), p.z()});
      if (!all_finite) remap_.push_back(static_cast<std::uint32_t>(i));
    }
    adaptor_.xyz = owned_.data();
    adaptor_.count = owned_.size() / 3;
    skipped_ = n - adaptor_.count;
    finish(leaf_size);
  }

  [[nodiscard]] std::size_t size() const noexcept { return adaptor_.count; }
  [[nodiscard]] std::size_t skipped() const noexcept { return skipped_; }

  std::size_t knn(const float* q, std::size_t k, std::span<neighbor> out) const {
    const std::size_t kk = std::min(k, size());
    if (kk == 0 || !finite3(q)) return 0;
    if (out.size() < kk) throw std::invalid_argument("gvla::kdtree::knn: output span smaller than min(k, size())");
    kd_knn_set set(out.data(), kk);
    index_->findNeighbors(set, q, nanoflann::SearchParams());
    const std::size_t found = set.size();
    finalise(out.data(), found);
    return found;
  }

  std::size_t radius(const float* q, float r, std::vector<neighbor>& out, bool sorted) const {
    out.clear();
    if (size() == 0 || !(r >= 0.0f) || !finite3(q)) return 0;
    kd_radius_set set(out, r * r);
    index_->findNeighbors(set, q, nanoflann::SearchParams(32, 0.0f, false));
    if (sorted) sort_hits(out);
    finalise(out.data(), out.size());
    return out.size();
  }

  [[nodiscard]] bool any_within(const float* q, float r) const {
    if (size() == 0 || !(r >= 0.0f) || !finite3(q)) return false;
    kd_any_set set(r * r);
    index_->findNeighbors(set, q, nanoflann::SearchParams());
    return set.found();
  }

 private:
  [[nodiscard]] static bool finite3(const float* p) noexcept {
    return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
  }

  /// @brief Sorts by (d², index). On little-endian targets a hit is the 64-bit key
  /// (d² bits << 32 | index): d² >= +0 is never NaN here, so its bits order like its value.
  static void sort_hits(std::vector<neighbor>& v) {
    if constexpr (std::endian::native == std::endian::little) {
      std::sort(v.begin(), v.end(), [](const neighbor& a, const neighbor& b) {
        return std::bit_cast<std::uint64_t>(a) < std::bit_cast<std::uint64_t>(b);
      });
    } else {
      std::sort(v.begin(), v.end(),
                [](const neighbor& a, const neighbor& b) { return kd_less(a.distance, a.index, b.distance, b.index); });
    }
  }

  void finish(std::size_t leaf_size, bool have_bbox = false) {
    const std::size_t n = adaptor_.count;
    if (n > 0 && !have_bbox) {
      adaptor_.lo = {adaptor_.xyz[0], adaptor_.xyz[1], adaptor_.xyz[2]};
      adaptor_.hi = adaptor_.lo;
      for (std::size_t i = 1; i < n; ++i)
        for (std::size_t d = 0; d < 3; ++d) {
          const float v = adaptor_.xyz[3 * i + d];
          adaptor_.lo[d] = std::min(adaptor_.lo[d], v);
          adaptor_.hi[d] = std::max(adaptor_.hi[d], v);
        }
    }
    index_ = std::make_unique<kd_index>(3, adaptor_, nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
  }

  /// @brief Compact indices to original ones, d² to metres.
  void finalise(neighbor* r, std::size_t n) const noexcept {
    if (!remap_.empty())
      for (std::size_t i = 0; i < n; ++i) r[i].index = remap_[r[i].index];
    for (std::size_t i = 0; i < n; ++i) r[i].distance = std::sqrt(r[i].distance);
  }

  kd_packed_adaptor adaptor_{};
  std::vector<float> owned_;
  std::vector<std::uint32_t> remap_;  ///< compact -> original index; empty when the identity
  std::size_t skipped_{0};
  std::unique_ptr<kd_index> index_;
};

}  // namespace detail

/// @brief A kd-tree over the finite points of a `point_cloud_like` cloud (see the file doc
/// for units, exactness, lifetime and thread-safety).
///
/// @tparam C any `point_cloud_like` type; packed-xyz clouds without non-finite points are
/// indexed in place, others through a packed copy of their finite points.
template <point_cloud_like C>
class kdtree {
 public:
  /// @brief Builds the index over `cloud` (O(n log n)).
  /// @param cloud borrowed (see file doc): must outlive the tree and not change.
  /// @param leaf_size maximum points per leaf (nanoflann's `leaf_max_size`).
  /// @pre `leaf_size >= 1` and `size(cloud) < 2^32 - 1`; otherwise `std::invalid_argument`.
  explicit kdtree(const C& cloud, std::size_t leaf_size = 10) : core_(std::make_unique<detail::kd_core>()) {
    if (leaf_size == 0) throw std::invalid_argument("gvla::kdtree: leaf_size must be at least 1");
    const std::size_t n = traits::size(cloud);
    if (n >= std::size_t{0xFFFFFFFFu}) throw std::invalid_argument("gvla::kdtree: more than 2^32 - 2 points");
    if constexpr (traits::has_packed_xyz<C>) {
      const float* xyz = traits::data(cloud);
      if (n > 0 && xyz != nullptr) {
        core_->build_packed(xyz, n, leaf_size);
        return;
      }
    }
    core_->build_traits(cloud, n, leaf_size);
  }

  kdtree(const kdtree&) = delete;
  kdtree& operator=(const kdtree&) = delete;
  kdtree(kdtree&&) noexcept = default;
  kdtree& operator=(kdtree&&) noexcept = default;
  ~kdtree() = default;

  /// @brief Number of indexed (finite) points.
  [[nodiscard]] std::size_t size() const noexcept { return core_ ? core_->size() : 0; }
  /// @brief True when no point is indexed.
  [[nodiscard]] bool empty() const noexcept { return size() == 0; }
  /// @brief Number of cloud points skipped at build time because a coordinate was not finite.
  [[nodiscard]] std::size_t skipped() const noexcept { return core_ ? core_->skipped() : 0; }

  /// @brief The `min(k, size())` nearest points to `q`, nearest first, ties by lower index.
  /// @param q query point, metres, in the cloud's frame.
  /// @param[out] out receives the hits; the rest of it is left unchanged.
  /// @return the number written (0 for k = 0, an empty tree or a non-finite `q`).
  /// @pre `out.size() >= min(k, size())`; otherwise `std::invalid_argument`.
  std::size_t knn(const Eigen::Vector3f& q, std::size_t k, std::span<neighbor> out) const {
    return core_ ? core_->knn(q.data(), k, out) : 0;
  }

  /// @brief As above, into a new vector of `min(k, size())` hits.
  [[nodiscard]] std::vector<neighbor> knn(const Eigen::Vector3f& q, std::size_t k) const {
    std::vector<neighbor> out(std::min(k, size()));
    out.resize(knn(q, k, std::span<neighbor>(out)));
    return out;
  }

  /// @brief All points with distance `<= r` metres from `q` (closed ball, see file doc).
  /// @param[out] out cleared, then filled; reuse it across queries to avoid allocation.
  /// @param sorted true: nearest first, ties by lower index; false: in tree order
  /// (unspecified but deterministic), which skips the sort.
  /// @return `out.size()`; 0 for a negative or NaN `r`, a non-finite `q` or an empty tree.
  std::size_t radius(const Eigen::Vector3f& q, float r, std::vector<neighbor>& out, bool sorted = true) const {
    if (!core_) {
      out.clear();
      return 0;
    }
    return core_->radius(q.data(), r, out, sorted);
  }

  /// @brief The nearest point (lowest index among equidistant ones), or nullopt when the
  /// tree is empty or `q` is not finite.
  [[nodiscard]] std::optional<neighbor> nearest(const Eigen::Vector3f& q) const {
    neighbor n{};
    if (knn(q, 1, std::span<neighbor>(&n, 1)) == 0) return std::nullopt;
    return n;
  }

  /// @brief True when some point lies within `r` metres of `q` (closed ball); stops at the
  /// first one found. False for a negative or NaN `r`, a non-finite `q` or an empty tree.
  [[nodiscard]] bool any_within(const Eigen::Vector3f& q, float r) const {
    return core_ ? core_->any_within(q.data(), r) : false;
  }

 private:
  std::unique_ptr<detail::kd_core> core_;
};

}  // namespace gvla
