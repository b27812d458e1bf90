// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `point_grid`, a uniform grid over a cloud's finite points: a spatial index for
/// "every point that may lie in this oriented box" queries (the grasp collision filter's
/// scene and object clouds, or any box query over a static cloud).
///
/// The grid copies the points, bucketed by cell with z fastest, so a column of cells is one
/// contiguous run of points. A query visits a **superset** of the points in the box: a
/// conservative cell test (with a margin that dwarfs rounding) only skips cells that
/// cannot touch the box; the caller decides membership exactly. Non-finite points are left
/// out at build and counted.

#include "gvla/core/cloud.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

namespace gvla {

/// @brief A uniform grid over a cloud's finite points (points copied and bucketed by cell,
/// z fastest, so a column of cells is one contiguous run of points).
///
/// Owns its copy of the points. Immutable after `build`; queries are thread-safe.
class point_grid {
 public:
  point_grid() = default;

  /// @brief Buckets the finite points of `cloud` into cells of edge `cell_m` metres. The
  /// cell is enlarged when the grid would exceed `8 * points + 4096` cells (far outliers).
  /// @pre `cell_m > 0` and finite.
  template <point_cloud_like C>
  [[nodiscard]] static point_grid build(const C& cloud, double cell_m) {
    return build(cloud, cell_m, Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity()),
                                                    Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity())));
  }

  /// @brief As above, keeping only the finite points inside the closed box `keep_world`
  /// (e.g. the union of the boxes that will be queried): points outside can never be
  /// visited by a query inside it. `skipped()` counts the non-finite points only;
  /// `clipped()` the finite points outside `keep_world`.
  template <point_cloud_like C>
  [[nodiscard]] static point_grid build(const C& cloud, double cell_m, const Eigen::AlignedBox3d& keep_world) {
    point_grid g;
    const std::size_t n = traits::size(cloud);
    // The keep test in float, exactly the double one: double(p) >= m  <=>  p >= the smallest
    // float >= m, and double(p) <= M  <=>  p <= the largest float <= M.
    float kmin[3], kmax[3];
    for (int a = 0; a < 3; ++a) {
      kmin[a] = float_at_least(keep_world.min()[a]);
      kmax[a] = float_at_most(keep_world.max()[a]);
    }
    constexpr float big = std::numeric_limits<float>::max();
    float lo_f[3] = {std::numeric_limits<float>::infinity(), std::numeric_limits<float>::infinity(),
                     std::numeric_limits<float>::infinity()};
    float hi_f[3] = {-lo_f[0], -lo_f[0], -lo_f[0]};
    // One branch-free pass over the input: every point is written at the kept count, which
    // advances only for a finite point inside the box; the later passes read only the kept.
    std::vector<Eigen::Vector3f> kept_points(n);  // Eigen leaves the floats unwritten
    std::size_t kept = 0, non_finite = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      const float x = p.x(), y = p.y(), z = p.z();
      const float ax = std::abs(x), ay = std::abs(y), az = std::abs(z);
      const bool finite = (ax <= big) & (ay <= big) & (az <= big);
      const bool in = finite & (x >= kmin[0]) & (x <= kmax[0]) & (y >= kmin[1]) & (y <= kmax[1]) & (z >= kmin[2]) &
                      (z <= kmax[2]);
      kept_points[kept] = p;
      kept += in ? 1u : 0u;
      non_finite += finite ? 0u : 1u;
      lo_f[0] = std::min(lo_f[0], in ? x : lo_f[0]);
      lo_f[1] = std::min(lo_f[1], in ? y : lo_f[1]);
      lo_f[2] = std::min(lo_f[2], in ? z : lo_f[2]);
      hi_f[0] = std::max(hi_f[0], in ? x : hi_f[0]);
      hi_f[1] = std::max(hi_f[1], in ? y : hi_f[1]);
      hi_f[2] = std::max(hi_f[2], in ? z : hi_f[2]);
    }
    kept_points.resize(kept);
    const std::size_t finite = n - non_finite;
    g.skipped_ = non_finite;
    g.clipped_ = finite - kept;
    if (kept == 0) return g;
    const Eigen::Vector3d lo(lo_f[0], lo_f[1], lo_f[2]), hi(hi_f[0], hi_f[1], hi_f[2]);
    const double max_cells = 8.0 * static_cast<double>(kept) + 4096.0;
    double s = cell_m;
    const Eigen::Vector3d ext = hi - lo;
    auto cells_for = [&](double c) {
      return (std::floor(ext.x() / c) + 1.0) * (std::floor(ext.y() / c) + 1.0) * (std::floor(ext.z() / c) + 1.0);
    };
    while (cells_for(s) > max_cells) s *= 1.25;
    g.cell_ = s;
    g.inv_ = 1.0 / s;
    g.origin_ = lo;
    g.nx_ = static_cast<int>(std::floor(ext.x() * g.inv_)) + 1;
    g.ny_ = static_cast<int>(std::floor(ext.y() * g.inv_)) + 1;
    g.nz_ = static_cast<int>(std::floor(ext.z() * g.inv_)) + 1;
    const std::size_t ncell = static_cast<std::size_t>(g.nx_) * static_cast<std::size_t>(g.ny_) *
                              static_cast<std::size_t>(g.nz_);
    std::vector<std::uint32_t> cell_of(kept);
    g.start_.assign(ncell + 1, 0);
    for (std::size_t k = 0; k < kept; ++k) {
      const std::uint32_t c = static_cast<std::uint32_t>(g.cell_index(kept_points[k].cast<double>()));
      cell_of[k] = c;
      ++g.start_[c + 1];
    }
    for (std::size_t c = 0; c < ncell; ++c) g.start_[c + 1] += g.start_[c];
    g.points_.resize(kept);
    std::vector<std::uint32_t> fill(g.start_.begin(), g.start_.end() - 1);
    for (std::size_t k = 0; k < kept; ++k) g.points_[fill[cell_of[k]]++] = kept_points[k];
    return g;
  }

  [[nodiscard]] std::size_t size() const noexcept { return points_.size(); }
  [[nodiscard]] bool empty() const noexcept { return points_.empty(); }
  /// @brief Number of non-finite points left out at build.
  [[nodiscard]] std::size_t skipped() const noexcept { return skipped_; }
  /// @brief Number of finite points left out because they were outside the keep box.
  [[nodiscard]] std::size_t clipped() const noexcept { return clipped_; }
  /// @brief The cell edge actually used, metres.
  [[nodiscard]] double cell_m() const noexcept { return cell_; }
  /// @brief The stored points, bucketed by cell.
  [[nodiscard]] std::span<const Eigen::Vector3f> points() const noexcept { return points_; }

  /// @brief Calls `fn(p)` for every stored point that may lie in the closed oriented box
  /// `{p : |R_world_box.col(i) . (p - centre_world)| <= half_m(i)}`, and for no point of
  /// a cell that cannot touch it (a superset of the box's points; the caller tests
  /// exactly). `fn` returns `true` to stop early.
  /// @return `true` when `fn` stopped the visit.
  /// @pre `R_world_box` orthonormal, `half_m >= 0`, all finite.
  template <class F>
  bool visit_box(const Eigen::Matrix3d& R_world_box, const Eigen::Vector3d& centre_world,
                 const Eigen::Vector3d& half_m, F&& fn) const {
    return visit_box_runs(R_world_box, centre_world, half_m, [&](std::span<const Eigen::Vector3f> run) {
      for (const Eigen::Vector3f& p : run)
        if (fn(p)) return true;
      return false;
    });
  }

  /// @brief As `visit_box`, handing the points over as contiguous runs (one per column of
  /// cells visited): `fn(std::span<const Eigen::Vector3f>)` returns `true` to stop. The same
  /// points, in the same order, for a caller that tests several at once.
  template <class F>
  bool visit_box_runs(const Eigen::Matrix3d& R_world_box, const Eigen::Vector3d& centre_world,
                      const Eigen::Vector3d& half_m, F&& fn) const {
    if (points_.empty()) return false;
    const double hs = 0.5 * cell_;
    // Slab half widths grown by the cell's support along each box axis, plus a margin that
    // dwarfs the rounding of the cell assignment and of this test.
    const double margin = 1e-9 + 1e-9 * cell_;
    Eigen::Vector3d H;
    for (int i = 0; i < 3; ++i) H[i] = half_m[i] + hs * R_world_box.col(i).lpNorm<1>() + margin;
    // The cells that overlap the box's world AABB (grown by the margin): the x / y ranges of
    // the columns and the z range of every column. Then, per column, the box's own slabs.
    const Eigen::Vector3d ext = R_world_box.cwiseAbs() * half_m + Eigen::Vector3d::Constant(margin);
    auto cell_lo = [&](int a, double v) { return std::max(0, floor_index((v - origin_[a]) * inv_, 1 << 30)); };
    auto cell_hi = [&](int a, double v, int n) { return floor_index((v - origin_[a]) * inv_, n - 1); };
    const int x0 = cell_lo(0, centre_world.x() - ext.x()), x1 = cell_hi(0, centre_world.x() + ext.x(), nx_);
    const int y0 = cell_lo(1, centre_world.y() - ext.y()), y1 = cell_hi(1, centre_world.y() + ext.y(), ny_);
    const int za = cell_lo(2, centre_world.z() - ext.z()), zb = cell_hi(2, centre_world.z() + ext.z(), nz_);
    if (x0 > x1 || y0 > y1 || za > zb) return false;
    const double z_all_lo = -ext.z() - hs, z_all_hi = ext.z() + hs;
    // Per box axis i, the cell centres m of a column satisfy |a_i . (m - c)| <= H_i for
    // m_z - c_z in [px_i dx + py_i dy - hz_i, px_i dx + py_i dy + hz_i] (a_iz != 0), or
    // |a_ix dx + a_iy dy| <= H_i (a_iz ~ 0, a test on the column only).
    double px[3], py[3], hz[3];
    bool vertical[3];
    for (int i = 0; i < 3; ++i) {
      const double az = R_world_box(2, i);
      vertical[i] = std::abs(az) < 1e-12;
      if (vertical[i]) continue;
      const double r = 1.0 / az;
      px[i] = -R_world_box(0, i) * r;
      py[i] = -R_world_box(1, i) * r;
      hz[i] = std::abs(H[i] * r);
    }
    for (int ix = x0; ix <= x1; ++ix) {
      const double dx = origin_.x() + (ix + 0.5) * cell_ - centre_world.x();
      for (int iy = y0; iy <= y1; ++iy) {
        const double dy = origin_.y() + (iy + 0.5) * cell_ - centre_world.y();
        double zlo = z_all_lo, zhi = z_all_hi;
        bool skip = false;
        for (int i = 0; i < 3; ++i) {
          if (vertical[i]) {
            if (std::abs(R_world_box(0, i) * dx + R_world_box(1, i) * dy) > H[i]) skip = true;
            continue;
          }
          const double mid = px[i] * dx + py[i] * dy;
          zlo = std::max(zlo, mid - hz[i]);
          zhi = std::min(zhi, mid + hz[i]);
        }
        if (skip || zlo > zhi) continue;
        const int z0 = std::max(za, ceil_index((centre_world.z() + zlo - origin_.z()) * inv_ - 0.5, 1 << 30));
        const int z1 = std::min(zb, floor_index((centre_world.z() + zhi - origin_.z()) * inv_ - 0.5, nz_ - 1));
        if (z0 > z1) continue;
        const std::size_t base = (static_cast<std::size_t>(ix) * static_cast<std::size_t>(ny_) +
                                  static_cast<std::size_t>(iy)) * static_cast<std::size_t>(nz_);
        const std::uint32_t b = start_[base + static_cast<std::size_t>(z0)];
        const std::uint32_t e = start_[base + static_cast<std::size_t>(z1) + 1];
        if (b < e && fn(std::span<const Eigen::Vector3f>(points_.data() + b, e - b))) return true;
      }
    }
    return false;
  }

 private:
  // The smallest float >= v and the largest float <= v (v not NaN). Values past the float
  // range are handled before the conversion, which they would make undefined.
  [[nodiscard]] static float float_at_least(double v) noexcept {
    constexpr double top = std::numeric_limits<float>::max();
    if (v > top) return std::numeric_limits<float>::infinity();
    if (v < -top) return -std::numeric_limits<float>::max();
    const float f = static_cast<float>(v);
    return static_cast<double>(f) < v ? std::nextafter(f, std::numeric_limits<float>::infinity()) : f;
  }
  [[nodiscard]] static float float_at_most(double v) noexcept { return -float_at_least(-v); }
  // floor / ceil of `f` clamped to [-1, hi] first (a far-away box is no UB), without a
  // libm call: the same integers as std::floor / std::ceil for finite `f`.
  [[nodiscard]] static int floor_index(double f, int hi) noexcept {
    const double c = std::clamp(f, -1.0, static_cast<double>(hi));
    const int t = static_cast<int>(c);
    return t - (static_cast<double>(t) > c ? 1 : 0);
  }
  [[nodiscard]] static int ceil_index(double f, int hi) noexcept {
    const double c = std::clamp(f, -1.0, static_cast<double>(hi));
    const int t = static_cast<int>(c);
    return t + (static_cast<double>(t) < c ? 1 : 0);
  }

  [[nodiscard]] std::size_t cell_index(const Eigen::Vector3d& p) const noexcept {
    // p >= origin_ (the minimum of the kept points), so the scaled offset is >= 0 and the
    // truncating conversion is its floor.
    auto idx = [&](int a, int n) {
      const double f = (p[a] - origin_[a]) * inv_;
      return static_cast<std::size_t>(std::clamp(f, 0.0, static_cast<double>(n - 1)));
    };
    return (idx(0, nx_) * static_cast<std::size_t>(ny_) + idx(1, ny_)) * static_cast<std::size_t>(nz_) + idx(2, nz_);
  }

  Eigen::Vector3d origin_{Eigen::Vector3d::Zero()};
  double cell_{1.0}, inv_{1.0};
  int nx_{0}, ny_{0}, nz_{0};
  std::vector<std::uint32_t> start_;
  std::vector<Eigen::Vector3f> points_;
  std::size_t skipped_{0};
  std::size_t clipped_{0};
};

}  // namespace gvla
