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
/// inside (a conservative cell test, with margin, in front of the exact test). On CPUs with
/// AVX2 the exact tests and the occluded-space count take four points or samples at a time
/// with the same operations in the same order (`grasp_filter::use_simd`, on by default).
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
#include "gvla/core/cpu_features.hpp"
#include "gvla/core/image.hpp"
#include "gvla/geometry/point_grid.hpp"
#include "gvla/grasp/concepts.hpp"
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

namespace detail {

/// @brief A candidate prepared for the exact test: `q_grasp = Rt * (p - tcp)`.
struct prepared_grasp {
  double rt[9];  ///< R_world_grasp^T, row-major
  Eigen::Vector3d tcp;
  gripper_limits lim;

  prepared_grasp(const grasp_candidate& c, const parallel_jaw_gripper& g)
      : tcp(c.T_world_grasp.translation()), lim(g.limits(c.width_m)) {
    const Eigen::Matrix3d& R = c.T_world_grasp.linear();
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k) rt[3 * i + k] = R(k, i);
  }

  /// @brief Grasp-frame coordinate `i` of the world offset `d = p - tcp`: the one formula
  /// the filter and the brute force use (the filter computes only the coordinates it needs,
  /// each bit-identical to the brute force's).
  [[nodiscard]] double coord(int i, const Eigen::Vector3d& d) const noexcept {
    return (rt[3 * i] * d.x() + rt[3 * i + 1] * d.y()) + rt[3 * i + 2] * d.z();
  }
  [[nodiscard]] Eigen::Vector3d offset(const Eigen::Vector3f& p) const noexcept { return p.cast<double>() - tcp; }

  /// @brief The exact grasp-frame coordinates of a world point.
  [[nodiscard]] Eigen::Vector3d to_grasp(const Eigen::Vector3f& p) const noexcept {
    const Eigen::Vector3d d = offset(p);
    return {coord(0, d), coord(1, d), coord(2, d)};
  }

  /// @brief `lim.classify(q) == finger` with `q.x * side > 0`, coordinates computed lazily.
  [[nodiscard]] bool in_finger(const Eigen::Vector3f& p, double side) const noexcept {
    const Eigen::Vector3d d = offset(p);
    const double z = coord(2, d);
    if (!(z < 0.0 && z > lim.z_finger)) return false;
    const double x = coord(0, d);
    const double ax = std::abs(x);
    if (!(x * side > 0.0 && ax > lim.half_w && ax < lim.outer)) return false;
    return std::abs(coord(1, d)) < lim.half_hf;
  }

  /// @brief `lim.classify(q)` restricted to palm and corridor (finger and none give none).
  [[nodiscard]] gripper_part palm_or_corridor(const Eigen::Vector3f& p) const noexcept {
    const Eigen::Vector3d d = offset(p);
    const double z = coord(2, d);
    if (!(z <= lim.z_finger) || !(z > (lim.corridor ? lim.z_corridor : lim.z_palm))) return gripper_part::none;
    const double ax = std::abs(coord(0, d));
    if (!(ax < lim.outer)) return gripper_part::none;
    const double ay = std::abs(coord(1, d));
    if (z > lim.z_palm) return ay < lim.half_hp ? gripper_part::palm : gripper_part::none;
    return ay < lim.half_hc ? gripper_part::corridor : gripper_part::none;
  }

  /// @brief `lim.between_fingers(q)`, coordinates computed lazily.
  [[nodiscard]] bool between(const Eigen::Vector3f& p) const noexcept {
    const Eigen::Vector3d d = offset(p);
    const double z = coord(2, d);
    if (!(z < 0.0 && z > lim.z_finger)) return false;
    if (!(std::abs(coord(0, d)) < lim.half_w)) return false;
    return std::abs(coord(1, d)) < lim.half_hf;
  }
};

/// @brief Points of `run` inside the finger on side `side` (`prepared_grasp::in_finger`),
/// counted until `need` (the count may pass it). Portable kernel.
[[nodiscard]] inline std::size_t count_finger_scalar(const prepared_grasp& pg, double side,
                                                     std::span<const Eigen::Vector3f> run, std::size_t need) noexcept {
  std::size_t n = 0;
  for (const Eigen::Vector3f& p : run)
    if (pg.in_finger(p, side) && ++n >= need) break;
  return n;
}

/// @brief Points of `run` between the fingers (`prepared_grasp::between`), counted until
/// `need`. Portable kernel.
[[nodiscard]] inline std::size_t count_between_scalar(const prepared_grasp& pg, std::span<const Eigen::Vector3f> run,
                                                      std::size_t need) noexcept {
  std::size_t n = 0;
  for (const Eigen::Vector3f& p : run)
    if (pg.between(p) && ++n >= need) break;
  return n;
}

/// @brief Adds the points of `run` in the palm to `np` and in the corridor to `nc`
/// (`prepared_grasp::palm_or_corridor`), stopping once `np >= m`.
/// @return `np >= m`. Portable kernel.
inline bool count_palm_corridor_scalar(const prepared_grasp& pg, std::span<const Eigen::Vector3f> run, std::size_t& np,
                                       std::size_t& nc, std::size_t m) noexcept {
  for (const Eigen::Vector3f& p : run) switch (pg.palm_or_corridor(p)) {
      case gripper_part::palm:
        if (++np >= m) return true;
        break;
      case gripper_part::corridor: ++nc; break;
      default: break;
    }
  return false;
}

#if GVLA_DETAIL_X86_DISPATCH
/// @brief The grasp-frame coordinates of four points (AVX2), by `prepared_grasp::coord`'s
/// formula lane by lane (the same roundings: no fused multiply-add).
struct grasp_coords4 {
  __m256d x, y, z;
};
[[GVLA_DETAIL_AVX2_KERNEL, gnu::always_inline]] inline grasp_coords4 to_grasp4(const prepared_grasp& pg,
                                                                             const Eigen::Vector3f* p) noexcept {
  const __m256d dx = _mm256_sub_pd(_mm256_setr_pd(p[0].x(), p[1].x(), p[2].x(), p[3].x()), _mm256_set1_pd(pg.tcp.x()));
  const __m256d dy = _mm256_sub_pd(_mm256_setr_pd(p[0].y(), p[1].y(), p[2].y(), p[3].y()), _mm256_set1_pd(pg.tcp.y()));
  const __m256d dz = _mm256_sub_pd(_mm256_setr_pd(p[0].z(), p[1].z(), p[2].z(), p[3].z()), _mm256_set1_pd(pg.tcp.z()));
  grasp_coords4 q;
  __m256d* out[3] = {&q.x, &q.y, &q.z};
  for (int i = 0; i < 3; ++i)
    *out[i] = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(_mm256_set1_pd(pg.rt[3 * i]), dx),
                                          _mm256_mul_pd(_mm256_set1_pd(pg.rt[3 * i + 1]), dy)),
                            _mm256_mul_pd(_mm256_set1_pd(pg.rt[3 * i + 2]), dz));
  return q;
}

[[GVLA_DETAIL_AVX2_KERNEL, gnu::always_inline]] inline __m256d abs4(__m256d v) noexcept {
  return _mm256_andnot_pd(_mm256_set1_pd(-0.0), v);
}

[[GVLA_DETAIL_AVX2_KERNEL, gnu::always_inline]] inline std::size_t lanes_set(__m256d m) noexcept {
  const int b = _mm256_movemask_pd(m);
  return static_cast<std::size_t>((b & 1) + ((b >> 1) & 1) + ((b >> 2) & 1) + ((b >> 3) & 1));
}

/// @brief `count_finger_scalar`, four points at a time (the same test on each lane).
[[nodiscard, GVLA_DETAIL_AVX2_KERNEL]] inline std::size_t count_finger_avx2(const prepared_grasp& pg, double side,
                                                                          std::span<const Eigen::Vector3f> run,
                                                                          std::size_t need) noexcept {
  const __m256d zero = _mm256_setzero_pd(), zf = _mm256_set1_pd(pg.lim.z_finger), sd = _mm256_set1_pd(side);
  const __m256d hw = _mm256_set1_pd(pg.lim.half_w), outer = _mm256_set1_pd(pg.lim.outer), hf = _mm256_set1_pd(pg.lim.half_hf);
  std::size_t n = 0, i = 0;
  for (; i + 4 <= run.size() && n < need; i += 4) {
    const grasp_coords4 q = to_grasp4(pg, run.data() + i);
    const __m256d ax = abs4(q.x);
    const __m256d in = _mm256_and_pd(
        _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(q.z, zero, _CMP_LT_OQ), _mm256_cmp_pd(q.z, zf, _CMP_GT_OQ)),
                      _mm256_and_pd(_mm256_cmp_pd(_mm256_mul_pd(q.x, sd), zero, _CMP_GT_OQ), _mm256_cmp_pd(ax, hw, _CMP_GT_OQ))),
        _mm256_and_pd(_mm256_cmp_pd(ax, outer, _CMP_LT_OQ), _mm256_cmp_pd(abs4(q.y), hf, _CMP_LT_OQ)));
    n += lanes_set(in);
  }
  if (n < need) n += count_finger_scalar(pg, side, run.subspan(i), need - n);
  return n;
}

/// @brief `count_between_scalar`, four points at a time.
[[nodiscard, GVLA_DETAIL_AVX2_KERNEL]] inline std::size_t count_between_avx2(const prepared_grasp& pg,
                                                                           std::span<const Eigen::Vector3f> run,
                                                                           std::size_t need) noexcept {
  const __m256d zero = _mm256_setzero_pd(), zf = _mm256_set1_pd(pg.lim.z_finger);
  const __m256d hw = _mm256_set1_pd(pg.lim.half_w), hf = _mm256_set1_pd(pg.lim.half_hf);
  std::size_t n = 0, i = 0;
  for (; i + 4 <= run.size() && n < need; i += 4) {
    const grasp_coords4 q = to_grasp4(pg, run.data() + i);
    const __m256d in =
        _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(q.z, zero, _CMP_LT_OQ), _mm256_cmp_pd(q.z, zf, _CMP_GT_OQ)),
                      _mm256_and_pd(_mm256_cmp_pd(abs4(q.x), hw, _CMP_LT_OQ), _mm256_cmp_pd(abs4(q.y), hf, _CMP_LT_OQ)));
    n += lanes_set(in);
  }
  if (n < need) n += count_between_scalar(pg, run.subspan(i), need - n);
  return n;
}

/// @brief `count_palm_corridor_scalar`, four points at a time (it stops after the group of
/// four where `np` reaches `m`; the answer, `np >= m` or the final counts, is the same).
[[GVLA_DETAIL_AVX2_KERNEL]] inline bool count_palm_corridor_avx2(const prepared_grasp& pg, std::span<const Eigen::Vector3f> run,
                                                                 std::size_t& np, std::size_t& nc, std::size_t m) noexcept {
  const detail::gripper_limits& L = pg.lim;
  const __m256d zf = _mm256_set1_pd(L.z_finger), zlow = _mm256_set1_pd(L.corridor ? L.z_corridor : L.z_palm);
  const __m256d zp = _mm256_set1_pd(L.z_palm), outer = _mm256_set1_pd(L.outer);
  const __m256d hp = _mm256_set1_pd(L.half_hp), hc = _mm256_set1_pd(L.half_hc);
  std::size_t i = 0;
  for (; i + 4 <= run.size(); i += 4) {
    const grasp_coords4 q = to_grasp4(pg, run.data() + i);
    const __m256d base = _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(q.z, zf, _CMP_LE_OQ), _mm256_cmp_pd(q.z, zlow, _CMP_GT_OQ)),
                                       _mm256_cmp_pd(abs4(q.x), outer, _CMP_LT_OQ));
    const __m256d upper = _mm256_cmp_pd(q.z, zp, _CMP_GT_OQ), ay = abs4(q.y);
    np += lanes_set(_mm256_and_pd(_mm256_and_pd(base, upper), _mm256_cmp_pd(ay, hp, _CMP_LT_OQ)));
    nc += lanes_set(_mm256_and_pd(_mm256_andnot_pd(upper, base), _mm256_cmp_pd(ay, hc, _CMP_LT_OQ)));
    if (np >= m) return true;
  }
  return count_palm_corridor_scalar(pg, run.subspan(i), np, nc, m);
}
#endif

/// @brief The kernels above, the vector ones when `simd` and the CPU has AVX2.
[[nodiscard]] inline std::size_t count_finger(const prepared_grasp& pg, double side, std::span<const Eigen::Vector3f> run,
                                              std::size_t need, bool simd) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  if (simd) return count_finger_avx2(pg, side, run, need);
#endif
  (void)simd;
  return count_finger_scalar(pg, side, run, need);
}
[[nodiscard]] inline std::size_t count_between(const prepared_grasp& pg, std::span<const Eigen::Vector3f> run,
                                               std::size_t need, bool simd) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  if (simd) return count_between_avx2(pg, run, need);
#endif
  (void)simd;
  return count_between_scalar(pg, run, need);
}
inline bool count_palm_corridor(const prepared_grasp& pg, std::span<const Eigen::Vector3f> run, std::size_t& np,
                                std::size_t& nc, std::size_t m, bool simd) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  if (simd) return count_palm_corridor_avx2(pg, run, np, nc, m);
#endif
  (void)simd;
  return count_palm_corridor_scalar(pg, run, np, nc, m);
}

/// @brief Whether the vector kernels can run here (AVX2).
[[nodiscard]] inline bool filter_simd_available() noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  return cpu_has_avx2();
#else
  return false;
#endif
}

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

/// @brief Where the filter looks: the union of every valid candidate's gripper boxes
/// (`scene`) and of their closing regions (`object`), world frame, each box grown by 1 mm.
/// Only scene points inside `scene` can be inside a candidate's gripper, so a scene cut to
/// any superset of it gives the filter the same answer.
struct candidate_reach {
  Eigen::AlignedBox3d scene;   ///< empty when no candidate is valid
  Eigen::AlignedBox3d object;
};

/// @brief The reach of `candidates` (canonical) with `gripper` (see `candidate_reach`).
[[nodiscard]] inline candidate_reach reach_of(std::span<const grasp_candidate> candidates,
                                              const parallel_jaw_gripper& gripper) {
  candidate_reach r;
  for (const grasp_candidate& c : candidates) {
    if (!validate_candidate(c, gripper.max_opening_m)) continue;
    const Eigen::Matrix3d A = c.T_world_grasp.linear().cwiseAbs();
    auto grow = [&](Eigen::AlignedBox3d& box, const gripper_box& b) {
      const Eigen::Vector3d centre = c.T_world_grasp * b.centre_grasp;
      const Eigen::Vector3d ext = A * b.half_extents_m + Eigen::Vector3d::Constant(1e-3);
      box.extend(centre - ext);
      box.extend(centre + ext);
    };
    for (const gripper_box& b : gripper.boxes(c.width_m)) grow(r.scene, b);
    grow(r.object, gripper.closing_region(c.width_m));
  }
  return r;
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
  /// The exact tests and the occluded-space count four at a time (AVX2) when the CPU has it;
  /// false: the portable kernels. The same answer either way (tested).
  bool use_simd{true};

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
    const candidate_reach reach = reach_of(candidates, gripper);
    const point_grid scene = point_grid::build(scene_world, cell, reach.scene);
    if (scene.skipped() == traits::size(scene_world))
      return make_error(grasp_errc::empty_scene, "the scene cloud has no finite point");
    const bool check_empty = settings.min_object_points > 0;
    point_grid object;
    std::size_t object_skipped = 0;
    if (check_empty) {
      object = point_grid::build(object_world, cell, reach.object);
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
    const bool simd = use_simd && detail::filter_simd_available();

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
        reason = judge(c, scene, object, check_empty, m, simd);
        if (reason == rejection_reason::none && occl) {
          out.occlusion[ci] = detail::count_occluded_with(
              c, gripper, *depth, *cam, settings.occlusion,
              use_simd ? detail::occlusion_kernel::best : detail::occlusion_kernel::portable);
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
                                       bool check_empty, std::size_t m, bool simd) const {
    const detail::prepared_grasp pg(c, gripper);
    const Eigen::Matrix3d R = c.T_world_grasp.linear();
    const gripper_boxes parts = gripper.boxes(c.width_m);
    // Fingers: each finger box is visited for the points on its side (x < 0 or x > 0),
    // so a point is counted once even when the two boxes share cells.
    std::size_t nf = 0;
    for (std::size_t b = 0; b < 2; ++b) {
      const gripper_box& box = parts[b];
      const double side = box.side;
      const bool stop = scene.visit_box_runs(R, pg.tcp + R * box.centre_grasp, box.half_extents_m,
                                             [&](std::span<const Eigen::Vector3f> run) {
                                               nf += detail::count_finger(pg, side, run, m - nf, simd);
                                               return nf >= m;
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
      const bool stop = scene.visit_box_runs(R, pg.tcp + R * centre, half, [&](std::span<const Eigen::Vector3f> run) {
        return detail::count_palm_corridor(pg, run, np, nc, m, simd);
      });
      if (stop) return rejection_reason::palm;
      if (nc >= m) return rejection_reason::corridor;
    }
    if (check_empty) {
      const gripper_box r = gripper.closing_region(c.width_m);
      std::size_t n = 0;
      const std::size_t need = settings.min_object_points;
      const bool enough = object.visit_box_runs(R, pg.tcp + R * r.centre_grasp, r.half_extents_m,
                                                [&](std::span<const Eigen::Vector3f> run) {
                                                  n += detail::count_between(pg, run, need - n, simd);
                                                  return n >= need;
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
