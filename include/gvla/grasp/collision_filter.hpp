// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The grasp collision filter (the hot path of the grasp stage): rejects candidates
/// whose gripper would collide with the scene cloud, that hold no object between the
/// fingers, that pass through occluded space, or that an extra obstacle check (the FCL
/// part) rejects. Every rejection carries its reason; the result counts them.
///
/// **Rules**, per canonical candidate, in this order (the first that applies is the reason):
///  1. `invalid`: the candidate fails `validate_candidate` against the gripper's maximum
///     opening (only with `invalid_candidate_policy::reject`; by default such a candidate
///     makes the whole call fail with its code and `index`).
///  2. `finger`: at least `min_points` (default 1) scene points lie inside the fingers
///     (both fingers together), by the exact inside test of gripper.hpp.
///  3. `palm`: at least `min_points` scene points lie inside the palm.
///  4. `corridor`: the gripper has a corridor and at least `min_points` scene points lie in it.
///  5. `empty`: fewer than `min_object_points` (default 1; 0 disables) object points lie
///     between the fingers.
///  6. `occluded`: with `occlusion_policy::reject_above_fraction`, the occluded fraction
///     exceeds `max_fraction` (see occlusion.hpp).
///  7. `obstacle`: the extra check (`Obstacle`, e.g. FCL boxes against known obstacles)
///     says the candidate collides.
/// Otherwise it is accepted. Each part is judged on its own count (a point is in at most
/// one part), so `min_points = 3` means three points in one part.
///
/// **Exactness**: the answer equals a brute-force evaluation over every scene point
/// (`brute_force_reason`, same arithmetic): a uniform grid only skips points that cannot be
/// inside (a conservative cell test, with margin, in front of the exact test).
///
/// **Bad data**: non-finite scene or object points are never inside anything; they are
/// skipped and counted (`non_finite_scene_points`, `non_finite_object_points`). A scene with
/// no finite point is `grasp_errc::empty_scene`; an object with no finite point while
/// `min_object_points > 0` is `grasp_errc::empty_object`.
///
/// Memory is O(points + grid cells) (the grid is capped at a few cells per point); nothing
/// is O(candidates × points). `filter` is const and thread-safe for a thread-safe `Obstacle`.

#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/grasp/gripper.hpp"
#include "gvla/grasp/occlusion.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief Why a candidate was rejected (`none` = accepted).
enum class rejection_reason : std::uint8_t { none, invalid, finger, palm, corridor, empty, occluded, obstacle };

[[nodiscard]] constexpr std::string_view to_string(rejection_reason r) noexcept {
  switch (r) {
    case rejection_reason::none: return "none";
    case rejection_reason::invalid: return "invalid";
    case rejection_reason::finger: return "finger";
    case rejection_reason::palm: return "palm";
    case rejection_reason::corridor: return "corridor";
    case rejection_reason::empty: return "empty";
    case rejection_reason::occluded: return "occluded";
    case rejection_reason::obstacle: return "obstacle";
  }
  return "none";
}

/// @brief Number of candidates per outcome.
struct rejection_counts {
  std::size_t accepted{0}, invalid{0}, finger{0}, palm{0}, corridor{0}, empty{0}, occluded{0}, obstacle{0};

  void add(rejection_reason r) noexcept {
    switch (r) {
      case rejection_reason::none: ++accepted; break;
      case rejection_reason::invalid: ++invalid; break;
      case rejection_reason::finger: ++finger; break;
      case rejection_reason::palm: ++palm; break;
      case rejection_reason::corridor: ++corridor; break;
      case rejection_reason::empty: ++empty; break;
      case rejection_reason::occluded: ++occluded; break;
      case rejection_reason::obstacle: ++obstacle; break;
    }
  }
  [[nodiscard]] std::size_t rejected() const noexcept {
    return invalid + finger + palm + corridor + empty + occluded + obstacle;
  }
  [[nodiscard]] std::size_t total() const noexcept { return accepted + rejected(); }
  /// @brief "accepted 3, invalid 0, finger 5, palm 1, corridor 0, empty 2, occluded 0, obstacle 0".
  [[nodiscard]] std::string summary() const {
    auto f = [](const char* k, std::size_t v) { return std::string(k) + " " + std::to_string(v); };
    return f("accepted", accepted) + ", " + f("invalid", invalid) + ", " + f("finger", finger) + ", " +
           f("palm", palm) + ", " + f("corridor", corridor) + ", " + f("empty", empty) + ", " +
           f("occluded", occluded) + ", " + f("obstacle", obstacle);
  }
  friend bool operator==(const rejection_counts&, const rejection_counts&) = default;
};

/// @brief What to do with a candidate that fails `validate_candidate`.
enum class invalid_candidate_policy : std::uint8_t {
  fail,    ///< the call fails with the candidate's code and `index` (default)
  reject,  ///< the candidate is rejected with `rejection_reason::invalid`
};

/// @brief Settings of the collision filter.
struct filter_settings {
  std::size_t min_points{1};         ///< scene points inside one gripper part for it to collide (>= 1)
  std::size_t min_object_points{1};  ///< object points between the fingers for a non-empty grasp; 0 disables
  invalid_candidate_policy on_invalid{invalid_candidate_policy::fail};
  double cell_m{0.0};                ///< grid cell edge, metres; 0 = automatic (2 cm, or the finger width when larger)
  occlusion_settings occlusion{};    ///< the occluded-space test (off by default)

  /// @brief `grasp_errc::invalid_settings` unless `min_points >= 1`, `on_invalid` is known,
  /// `cell_m` finite and >= 0, and the occlusion settings are valid; the message names the
  /// field (`min_object_points` has no bad value).
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = grasp_errc::invalid_settings;
    if (min_points < 1) return setting_error(code, "filter_settings::min_points", "must be >= 1", min_points);
    if (on_invalid != invalid_candidate_policy::fail && on_invalid != invalid_candidate_policy::reject)
      return setting_error(code, "filter_settings::on_invalid", "must be fail or reject", on_invalid);
    if (!(std::isfinite(cell_m) && cell_m >= 0.0))
      return setting_error(code, "filter_settings::cell_m", "must be finite and >= 0", cell_m);
    return nested_settings(code, "filter_settings::occlusion", occlusion.validate());
  }
};

/// @brief The filter's answer, per candidate in input order.
struct filter_result {
  std::vector<rejection_reason> reasons;       ///< one per candidate; `none` = accepted
  std::vector<std::uint32_t> accepted;         ///< indices of the accepted candidates, ascending
  std::vector<occlusion_count> occlusion;      ///< per candidate when the occlusion test ran (else empty);
                                               ///< zero counts for candidates rejected before it
  rejection_counts counts{};
  std::size_t non_finite_scene_points{0};      ///< skipped scene points (NaN / inf)
  std::size_t non_finite_object_points{0};     ///< skipped object points (NaN / inf)
};

/// @brief An extra per-candidate collision check (the hook for FCL obstacle checks).
///
/// Requirements, for `const F& f` and a canonical `const grasp_candidate& c`:
///  1. `f(c)` is convertible to `bool`: `true` means "collides" (rejected as `obstacle`).
///  2. It is called only for candidates that passed every other rule, once each.
///  3. It must not throw for valid candidates.
template <class F>
concept grasp_obstacle_check = requires(const F& f, const grasp_candidate& c) {
  { f(c) } -> std::convertible_to<bool>;
};

/// @brief The null obstacle check: nothing is an obstacle.
struct no_obstacle_check {
  [[nodiscard]] constexpr bool operator()(const grasp_candidate&) const noexcept { return false; }
};
static_assert(grasp_obstacle_check<no_obstacle_check>, "no_obstacle_check must model grasp_obstacle_check");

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
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    std::size_t finite = 0, kept = 0;
    auto keep = [&](const Eigen::Vector3f& p) {
      const Eigen::Vector3d q = p.cast<double>();
      return (q.array() >= keep_world.min().array()).all() && (q.array() <= keep_world.max().array()).all();
    };
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      if (!p.allFinite()) continue;
      ++finite;
      if (!keep(p)) continue;
      ++kept;
      lo = lo.cwiseMin(p.cast<double>());
      hi = hi.cwiseMax(p.cast<double>());
    }
    g.skipped_ = n - finite;
    g.clipped_ = finite - kept;
    if (kept == 0) return g;
    finite = kept;
    const double max_cells = 8.0 * static_cast<double>(finite) + 4096.0;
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
    std::vector<std::uint32_t> cell_of(finite);
    g.start_.assign(ncell + 1, 0);
    std::size_t k = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      if (!p.allFinite() || !keep(p)) continue;
      const std::uint32_t c = static_cast<std::uint32_t>(g.cell_index(p.cast<double>()));
      cell_of[k++] = c;
      ++g.start_[c + 1];
    }
    for (std::size_t c = 0; c < ncell; ++c) g.start_[c + 1] += g.start_[c];
    g.points_.resize(finite);
    std::vector<std::uint32_t> fill(g.start_.begin(), g.start_.end() - 1);
    k = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      if (!p.allFinite() || !keep(p)) continue;
      g.points_[fill[cell_of[k++]]++] = p;
    }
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
    if (points_.empty()) return false;
    const double hs = 0.5 * cell_;
    // Slab half widths grown by the cell's support along each box axis, plus a margin that
    // dwarfs the rounding of the cell assignment and of this test.
    Eigen::Vector3d H;
    for (int i = 0; i < 3; ++i) H[i] = half_m[i] + hs * R_world_box.col(i).lpNorm<1>() + 1e-9 + 1e-9 * cell_;
    const Eigen::Vector3d ext = R_world_box.cwiseAbs() * H;  // world AABB half extents of the grown box
    // Cell indices are clamped in double before the conversion (a far-away box is no UB).
    auto to_index = [](double f, int hi) { return static_cast<int>(std::clamp(f, -1.0, static_cast<double>(hi))); };
    auto cell_lo = [&](int a, double v) { return std::max(0, to_index(std::floor((v - origin_[a]) * inv_), 1 << 30)); };
    auto cell_hi = [&](int a, double v, int n) { return to_index(std::floor((v - origin_[a]) * inv_), n - 1); };
    const int x0 = cell_lo(0, centre_world.x() - ext.x()), x1 = cell_hi(0, centre_world.x() + ext.x(), nx_);
    const int y0 = cell_lo(1, centre_world.y() - ext.y()), y1 = cell_hi(1, centre_world.y() + ext.y(), ny_);
    if (x0 > x1 || y0 > y1) return false;
    const double z_all_lo = -ext.z(), z_all_hi = ext.z();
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
        const int z0 = std::max(0, to_index(std::ceil((centre_world.z() + zlo - origin_.z()) * inv_ - 0.5), 1 << 30));
        const int z1 = to_index(std::floor((centre_world.z() + zhi - origin_.z()) * inv_ - 0.5), nz_ - 1);
        if (z0 > z1) continue;
        const std::size_t base = (static_cast<std::size_t>(ix) * static_cast<std::size_t>(ny_) +
                                  static_cast<std::size_t>(iy)) * static_cast<std::size_t>(nz_);
        const std::uint32_t b = start_[base + static_cast<std::size_t>(z0)];
        const std::uint32_t e = start_[base + static_cast<std::size_t>(z1) + 1];
        for (std::uint32_t j = b; j < e; ++j)
          if (fn(points_[j])) return true;
      }
    }
    return false;
  }

 private:
  [[nodiscard]] std::size_t cell_index(const Eigen::Vector3d& p) const noexcept {
    auto idx = [&](int a, int n) {
      const double f = std::floor((p[a] - origin_[a]) * inv_);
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

namespace detail {

/// @brief A candidate prepared for the exact test: `q_grasp = Rt * (p - tcp)`.
struct prepared_grasp {
  Eigen::Matrix3d Rt;
  Eigen::Vector3d tcp;
  gripper_limits lim;

  prepared_grasp(const grasp_candidate& c, const parallel_jaw_gripper& g)
      : Rt(c.T_world_grasp.linear().transpose()), tcp(c.T_world_grasp.translation()), lim(g.limits(c.width_m)) {}

  /// @brief The exact grasp-frame coordinates of a world point (the one formula both the
  /// filter and the brute force use).
  [[nodiscard]] Eigen::Vector3d to_grasp(const Eigen::Vector3f& p) const noexcept {
    return Rt * (p.cast<double>() - tcp);
  }
};

}  // namespace detail

/// @brief The exact brute-force reference of rules 2–5 for one valid canonical candidate:
/// every scene point (and object point) is tested. O(points); for tests and benchmarks.
/// @return `finger`, `palm`, `corridor`, `empty` or `none`.
template <point_cloud_like S, point_cloud_like O>
[[nodiscard]] rejection_reason brute_force_reason(const grasp_candidate& c, const S& scene_world,
                                                  const O& object_world, const parallel_jaw_gripper& gripper,
                                                  std::size_t min_points = 1, std::size_t min_object_points = 1) {
  const detail::prepared_grasp pg(c, gripper);
  std::size_t nf = 0, np = 0, nc = 0;
  const std::size_t n = traits::size(scene_world);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d q = pg.to_grasp(traits::point(scene_world, i));
    switch (pg.lim.classify(q.x(), q.y(), q.z())) {
      case gripper_part::finger:
        if (++nf >= min_points) return rejection_reason::finger;
        break;
      case gripper_part::palm: ++np; break;
      case gripper_part::corridor: ++nc; break;
      case gripper_part::none: break;
    }
  }
  if (np >= min_points) return rejection_reason::palm;
  if (nc >= min_points) return rejection_reason::corridor;
  if (min_object_points > 0) {
    std::size_t nb = 0;
    const std::size_t m = traits::size(object_world);
    for (std::size_t i = 0; i < m && nb < min_object_points; ++i) {
      const Eigen::Vector3d q = pg.to_grasp(traits::point(object_world, i));
      nb += pg.lim.between_fingers(q.x(), q.y(), q.z()) ? 1 : 0;
    }
    if (nb < min_object_points) return rejection_reason::empty;
  }
  return rejection_reason::none;
}

/// @brief The collision filter: gripper model, settings and the extra obstacle check as
/// public members, configured by assignment.
///
/// Example:
/// ```
/// gvla::grasp_filter<> f;            // Panda gripper, min_points = 1, no occlusion test
/// f.settings.min_points = 2;
/// auto r = f.filter(candidates, scene_cloud, object_cloud);
/// if (r) for (auto i : r->accepted) use(candidates[i]);
/// ```
template <grasp_obstacle_check Obstacle = no_obstacle_check>
struct grasp_filter {
  parallel_jaw_gripper gripper{};
  filter_settings settings{};
  Obstacle obstacle{};

  /// @brief Filters canonical candidates against a scene cloud (world frame) without the
  /// occluded-space test (its policy must be `off`, else `invalid_settings`).
  /// @param candidates canonical candidates (see `to_canonical`)
  /// @param scene_world the scene cloud, world frame, metres
  /// @param object_world the target object's cloud, world frame (for the empty-grasp rule)
  /// @return the per-candidate reasons and counts, or: `invalid_gripper`, `invalid_settings`,
  ///   `empty_scene`, `empty_object`, or (policy `fail`) the first invalid candidate's code
  ///   with its `index`.
  template <point_cloud_like S, point_cloud_like O>
  [[nodiscard]] result<filter_result> filter(std::span<const grasp_candidate> candidates, const S& scene_world,
                                             const O& object_world) const {
    if (settings.occlusion.policy != occlusion_policy::off)
      return make_error(grasp_errc::invalid_settings, "the occlusion test needs the depth image and the camera");
    return run(candidates, scene_world, object_world, static_cast<const depth_view<float>*>(nullptr), nullptr);
  }

  /// @brief As above, with the occluded-space test against `depth` seen from `cam`.
  /// @return also `size_mismatch` when `depth` does not have the size of `cam.intrinsics`.
  template <point_cloud_like S, point_cloud_like O, class DepthT>
  [[nodiscard]] result<filter_result> filter(std::span<const grasp_candidate> candidates, const S& scene_world,
                                             const O& object_world, const depth_view<DepthT>& depth,
                                             const camera& cam) const {
    if (depth.width() != cam.intrinsics.width || depth.height() != cam.intrinsics.height)
      return make_error(grasp_errc::size_mismatch, "the depth image does not have the size of the intrinsics");
    return run(candidates, scene_world, object_world, &depth, &cam);
  }

 private:
  template <point_cloud_like S, point_cloud_like O, class DepthT>
  [[nodiscard]] result<filter_result> run(std::span<const grasp_candidate> candidates, const S& scene_world,
                                          const O& object_world, const depth_view<DepthT>* depth,
                                          const camera* cam) const {
    if (auto ok = gripper.validate(); !ok) return forward_error(ok.error());
    if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
    if (candidates.size() > std::numeric_limits<std::uint32_t>::max())
      return make_error(grasp_errc::invalid_settings, "too many candidates");
    const double cell = settings.cell_m > 0.0 ? settings.cell_m : std::max(0.02, gripper.finger_width_m);
    // Only points inside the union of every valid candidate's boxes can be inside one, so the
    // grids hold just those (the union is grown by 1 mm; membership is decided exactly later).
    Eigen::AlignedBox3d reach, reach_object;
    for (const grasp_candidate& c : candidates) {
      if (!validate_candidate(c, gripper.max_opening_m)) continue;
      const Eigen::Matrix3d A = c.T_world_grasp.linear().cwiseAbs();
      auto grow = [&](Eigen::AlignedBox3d& box, const gripper_box& b) {
        const Eigen::Vector3d centre = c.T_world_grasp * b.centre_grasp;
        const Eigen::Vector3d ext = A * b.half_extents_m + Eigen::Vector3d::Constant(1e-3);
        box.extend(centre - ext);
        box.extend(centre + ext);
      };
      for (const gripper_box& b : gripper.boxes(c.width_m)) grow(reach, b);
      grow(reach_object, gripper.closing_region(c.width_m));
    }
    const point_grid scene = point_grid::build(scene_world, cell, reach);
    if (scene.skipped() == traits::size(scene_world))
      return make_error(grasp_errc::empty_scene, "the scene cloud has no finite point");
    const bool check_empty = settings.min_object_points > 0;
    point_grid object;
    std::size_t object_skipped = 0;
    if (check_empty) {
      object = point_grid::build(object_world, cell, reach_object);
      object_skipped = object.skipped();
      if (object_skipped == traits::size(object_world))
        return make_error(grasp_errc::empty_object, "the object cloud has no finite point");
    } else {
      const std::size_t m = traits::size(object_world);
      for (std::size_t i = 0; i < m; ++i) object_skipped += traits::point(object_world, i).allFinite() ? 0 : 1;
    }
    const bool occl = depth != nullptr && settings.occlusion.policy != occlusion_policy::off;

    filter_result out;
    out.reasons.resize(candidates.size(), rejection_reason::none);
    if (occl) out.occlusion.resize(candidates.size());
    out.non_finite_scene_points = scene.skipped();
    out.non_finite_object_points = object_skipped;
    const std::size_t m = settings.min_points;

    for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
      const grasp_candidate& c = candidates[ci];
      rejection_reason reason = rejection_reason::none;
      if (auto ok = validate_candidate(c, gripper.max_opening_m); !ok) {
        if (settings.on_invalid == invalid_candidate_policy::fail) {
          error e = ok.error();
          e.index = ci;
          return forward_error(std::move(e));
        }
        reason = rejection_reason::invalid;
      } else {
        reason = judge(c, scene, object, check_empty, m);
        if (reason == rejection_reason::none && occl) {
          out.occlusion[ci] = count_occluded(c, gripper, *depth, *cam, settings.occlusion);
          if (settings.occlusion.policy == occlusion_policy::reject_above_fraction &&
              out.occlusion[ci].fraction() > settings.occlusion.max_fraction)
            reason = rejection_reason::occluded;
        }
        if (reason == rejection_reason::none && static_cast<bool>(obstacle(c))) reason = rejection_reason::obstacle;
      }
      out.reasons[ci] = reason;
      out.counts.add(reason);
      if (reason == rejection_reason::none) out.accepted.push_back(static_cast<std::uint32_t>(ci));
    }
    return out;
  }

  /// @brief Rules 2–5 for a valid candidate, with the grids.
  [[nodiscard]] rejection_reason judge(const grasp_candidate& c, const point_grid& scene, const point_grid& object,
                                       bool check_empty, std::size_t m) const {
    const detail::prepared_grasp pg(c, gripper);
    const Eigen::Matrix3d R = c.T_world_grasp.linear();
    const gripper_boxes parts = gripper.boxes(c.width_m);
    // Fingers: each finger box is visited for the points on its side (x < 0 or x > 0),
    // so a point is counted once even when the two boxes share cells.
    std::size_t nf = 0;
    for (std::size_t b = 0; b < 2; ++b) {
      const gripper_box& box = parts[b];
      const double side = box.side;
      const bool stop = scene.visit_box(R, pg.tcp + R * box.centre_grasp, box.half_extents_m, [&](const Eigen::Vector3f& p) {
        const Eigen::Vector3d q = pg.to_grasp(p);
        if (q.x() * side > 0.0 && pg.lim.classify(q.x(), q.y(), q.z()) == gripper_part::finger) return ++nf >= m;
        return false;
      });
      if (stop) return rejection_reason::finger;
    }
    // Palm and corridor share their x / y extents: one query over their union, counted per part.
    if (parts.size() > 2) {
      const gripper_box& palm = parts[2];
      Eigen::Vector3d centre = palm.centre_grasp, half = palm.half_extents_m;
      if (parts.size() > 3) {
        const gripper_box& cor = parts[3];
        const double z_hi = palm.centre_grasp.z() + palm.half_extents_m.z();
        const double z_lo = cor.centre_grasp.z() - cor.half_extents_m.z();
        centre.z() = 0.5 * (z_hi + z_lo);
        half.z() = 0.5 * (z_hi - z_lo);
        half.y() = std::max(palm.half_extents_m.y(), cor.half_extents_m.y());
      }
      std::size_t np = 0, nc = 0;
      const bool stop = scene.visit_box(R, pg.tcp + R * centre, half, [&](const Eigen::Vector3f& p) {
        const Eigen::Vector3d q = pg.to_grasp(p);
        switch (pg.lim.classify(q.x(), q.y(), q.z())) {
          case gripper_part::palm: return ++np >= m;
          case gripper_part::corridor: ++nc; return false;
          default: return false;
        }
      });
      if (stop) return rejection_reason::palm;
      if (nc >= m) return rejection_reason::corridor;
    }
    if (check_empty) {
      const gripper_box r = gripper.closing_region(c.width_m);
      std::size_t n = 0;
      const std::size_t need = settings.min_object_points;
      const bool enough = object.visit_box(R, pg.tcp + R * r.centre_grasp, r.half_extents_m, [&](const Eigen::Vector3f& p) {
        const Eigen::Vector3d q = pg.to_grasp(p);
        if (pg.lim.between_fingers(q.x(), q.y(), q.z())) return ++n >= need;
        return false;
      });
      if (!enough) return rejection_reason::empty;
    }
    return rejection_reason::none;
  }
};

/// @brief `grasp_filter<>{gripper, settings}.filter(candidates, scene, object)`.
template <point_cloud_like S, point_cloud_like O>
[[nodiscard]] result<filter_result> filter_grasps(std::span<const grasp_candidate> candidates, const S& scene_world,
                                                  const O& object_world, const parallel_jaw_gripper& gripper = {},
                                                  const filter_settings& settings = {}) {
  grasp_filter<> f;
  f.gripper = gripper;
  f.settings = settings;
  return f.filter(candidates, scene_world, object_world);
}

}  // namespace gvla
