// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `antipodal_proposer`: the embedded reference `grasp_proposer`, so the pipeline
/// runs without a network. A deterministic antipodal sampler on the cropped object cloud.
///
/// **Method** (all in the world frame, metres):
///  1. Normals of the object cloud from kNN + PCA (`estimate_normals`), oriented towards the
///     camera centre `query.cam.T_world_camera.translation()`.
///  2. **Approach direction** `a`: top-down (`a = -up_world`) when `settings.up_world` is set
///     (the default, world z up as in gvla's tabletop scenes and GraspNet's table frame), else
///     the camera's optical axis (`T_world_camera.linear().col(2)`). Each grasp is also tried
///     with its approach tilted about its closing axis by `+-approach_tilt_rad` (scored lower).
///  3. **Seed contacts**: points whose normal `n_p` makes an angle of at most the friction
///     cone's half angle `atan(mu)` with the plane perpendicular to `a` (side surfaces),
///     with a low surface variation; `seed_count` of them are drawn with `std::mt19937{seed}`.
///  4. **Closing axis** `x = -(n_p projected onto the plane perpendicular to a)`, normalised:
///     by construction the line of action lies inside the friction cone at `p`.
///  5. **Opposite contact** `q`: the object point farthest from `p` along `x` inside the finger's
///     band (within `finger_height_m / 2` of the closing line, perpendicular to `x` and `a`, and
///     above the fingertips). When `q` is an observed side point its normal must satisfy the
///     friction cone too (`n_q . x >= cos(atan(mu))`), else the seed is rejected; such pairs are
///     "observed antipodal" and scored higher. When `q` lies on the object's far rim (its side
///     surface is hidden from a single view), the far side is taken to be parallel to the
///     approach (prismatic objects: boxes, cylinders, most tabletop items).
///  6. **Grasp**: TCP midway between the contacts, `fingertip_below_contact_m` below `p` along
///     `a` but at least `floor_clearance_m` above the object's lowest point; opening =
///     contact distance + `2 * finger_clearance_m`, capped at the gripper's maximum opening.
///  7. **Self-check**: candidates whose fingers, palm or corridor (the `parallel_jaw_gripper`
///     model) contain a scene point are dropped, so the best candidate normally passes the
///     library's collision filter. (The filter stays the authority; see `grasp_proposer` 5.)
///  8. **Score** in [0, 1], higher is better: `0.5 * exp(-d / 0.05) + 0.3 * observed +
///     0.2 * (1 - |tilt| / max_tilt)` with `d` the TCP's distance to the object centre
///     perpendicular to `a`. Sorted by score, ties by generation order; at most
///     `max_candidates`, near-duplicates (TCP within 5 mm and closing axes within 10 degrees,
///     same tilt) removed.
///
/// Candidates are in the **canonical** frame (z approach, x closing, y = z × x, origin at the
/// TCP; `contact_world` = the seed contact `p`).
///
/// Thread-safety: `propose` is const and keeps no state; concurrent calls on one proposer are
/// safe. Deterministic: the same query and settings give the same candidates.

#include "gvla/core/cloud.hpp"
#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/grasp/concepts.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/grasp/gripper.hpp"
#if GVLA_HEADER_BODIES  // propose() only
#include "gvla/geometry/kdtree.hpp"
#include "gvla/grasp/normals.hpp"
#endif

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <optional>
#if GVLA_HEADER_BODIES
#include <random>  // propose() only
#endif
#include <span>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of the antipodal sampler (see the file doc for their roles).
struct antipodal_settings {
  std::uint32_t seed{42};                 ///< seed of the contact sampling (any value)
  std::size_t seed_count{300};            ///< seed contacts drawn (at most the number of side points), in [1, 1e6]
  std::size_t max_candidates{50};         ///< candidates returned at most (>= 1)
  double friction_coefficient{0.4};       ///< mu, in (0, 10]; the friction cone's half angle is atan(mu)
  std::size_t normal_k{16};               ///< neighbours for the normals, in [3, 1024]
  double max_surface_variation{0.06};     ///< seeds with a higher PCA surface variation are skipped (finite, > 0)
  double min_contact_width_m{0.005};      ///< contacts closer than this are not a grasp, metres (finite, >= 0)
  double finger_clearance_m{0.01};        ///< opening beyond the contact distance, per side, metres (finite, >= 0)
  double fingertip_below_contact_m{0.01}; ///< how far the fingertips go past the seed contact along the approach (finite, >= 0)
  double floor_clearance_m{0.005};        ///< fingertips stay this far above the object's lowest point (finite, >= 0)
  double approach_tilt_rad{0.35};         ///< extra approaches tilted about the closing axis, in [0, 1.5); 0 = none
  std::optional<Eigen::Vector3d> up_world{Eigen::Vector3d::UnitZ()};  ///< top-down approach = -up (finite, non-zero); nullopt = camera view

  /// @brief Nothing, or `grasp_errc::invalid_settings` naming the first field outside the
  /// domain written at each field.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = grasp_errc::invalid_settings;
    if (seed_count == 0 || seed_count > 1000000)
      return setting_error(code, "antipodal_settings::seed_count", "must be in [1, 1e6]", seed_count);
    if (max_candidates == 0) return setting_error(code, "antipodal_settings::max_candidates", "must be >= 1", max_candidates);
    if (!(std::isfinite(friction_coefficient) && friction_coefficient > 0.0 && friction_coefficient <= 10.0))
      return setting_error(code, "antipodal_settings::friction_coefficient", "must be in (0, 10]", friction_coefficient);
    if (normal_k < 3 || normal_k > 1024)
      return setting_error(code, "antipodal_settings::normal_k", "must be in [3, 1024]", normal_k);
    if (!(std::isfinite(max_surface_variation) && max_surface_variation > 0.0))
      return setting_error(code, "antipodal_settings::max_surface_variation", "must be finite and > 0",
                           max_surface_variation);
    const std::pair<const char*, double> lengths[] = {
        {"antipodal_settings::min_contact_width_m", min_contact_width_m},
        {"antipodal_settings::finger_clearance_m", finger_clearance_m},
        {"antipodal_settings::fingertip_below_contact_m", fingertip_below_contact_m},
        {"antipodal_settings::floor_clearance_m", floor_clearance_m}};
    for (const auto& [name, v] : lengths)
      if (!(std::isfinite(v) && v >= 0.0)) return setting_error(code, name, "must be finite and >= 0", v);
    if (!(std::isfinite(approach_tilt_rad) && approach_tilt_rad >= 0.0 && approach_tilt_rad < 1.5))
      return setting_error(code, "antipodal_settings::approach_tilt_rad", "must be in [0, 1.5)", approach_tilt_rad);
    if (up_world && !(up_world->allFinite() && up_world->norm() > 1e-9))
      return setting_error(code, "antipodal_settings::up_world", "must be a finite non-zero vector (or unset)",
                           up_world->norm());
    return {};
  }
};

/// @brief The reference antipodal grasp proposer (models `grasp_proposer`, canonical convention).
///
/// Example:
/// ```
/// gvla::antipodal_proposer proposer;                 // Panda gripper, seed 42
/// proposer.settings.friction_coefficient = 0.5;
/// auto candidates = proposer.propose(query);         // canonical, best first
/// ```
struct antipodal_proposer {
  static constexpr grasp_convention convention = grasp_convention::canonical;

  antipodal_settings settings{};
  parallel_jaw_gripper gripper{};

  /// @brief `grasp_errc::invalid_gripper` (`gripper.validate()`) or `invalid_settings`
  /// (`settings.validate()`) unless both are in their domains.
  [[nodiscard]] result<void> validate() const {
    if (auto ok = gripper.validate(); !ok) return ok;
    return settings.validate();
  }

  /// @brief Antipodal candidates for the query's object (see the file doc).
  /// @return candidates best first (possibly empty: no antipodal pair was found), or
  ///   `grasp_errc::invalid_settings` / `invalid_gripper`, `grasp_errc::empty_object` (fewer than
  ///   3 finite object points), `core_errc::invalid_argument` (a non-finite camera pose).
  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query& q) const;

};

#if GVLA_HEADER_BODIES
namespace detail {

/// True when a scene point lies in the gripper's fingers, palm or corridor (exact model test).
[[nodiscard]] inline bool antipodal_collides(const parallel_jaw_gripper& gripper, const grasp_candidate& c,
                                             std::span<const Eigen::Vector3f> scene,
                                             const kdtree<std::span<const Eigen::Vector3f>>& tree,
                                             std::vector<neighbor>& near) {
  const double hw = 0.5 * c.width_m + gripper.finger_width_m;
  const double hy = 0.5 * std::max({gripper.finger_height_m, gripper.palm_height_m,
                                    gripper.has_corridor() ? gripper.corridor_height_m : 0.0});
  const double r = std::sqrt(hw * hw + hy * hy + gripper.depth_extent_m() * gripper.depth_extent_m()) + 1e-4;
  const Eigen::Isometry3d T_grasp_world = c.T_world_grasp.inverse();
  const auto lim = gripper.limits(c.width_m);
  tree.radius(c.tcp_world().cast<float>(), static_cast<float>(r), near, false);
  for (const neighbor& nb : near) {
    const Eigen::Vector3d g = T_grasp_world * scene[nb.index].cast<double>();
    if (lim.classify(g.x(), g.y(), g.z()) != gripper_part::none) return true;
  }
  return false;
}

}  // namespace detail

[[nodiscard]] GVLA_INLINE result<std::vector<grasp_candidate>> antipodal_proposer::propose(const grasp_query& q) const {
  if (auto ok = validate(); !ok) return forward_error(ok.error());
  const Eigen::Isometry3d& T_wc = q.cam.T_world_camera;
  if (!T_wc.matrix().allFinite()) return make_error(core_errc::invalid_argument, "camera pose is not finite");
  std::vector<Eigen::Vector3f> obj;
  obj.reserve(q.object_cloud_world.size());
  for (const auto& p : q.object_cloud_world)
    if (p.allFinite()) obj.push_back(p);
  if (obj.size() < 3) return make_error(grasp_errc::empty_object, "the object cloud has fewer than 3 finite points");

  auto normals = estimate_normals(obj, T_wc.translation(), normal_settings{settings.normal_k, 0.0});
  if (!normals) return forward_error(normals.error());

  const Eigen::Vector3d a = settings.up_world ? Eigen::Vector3d(-settings.up_world->normalized())
                                              : Eigen::Vector3d(T_wc.linear().col(2).normalized());
  const double cone = std::atan(settings.friction_coefficient);
  const double sin_cone = std::sin(cone), cos_cone = std::cos(cone);

  // Heights along -a (up positive) and the object's lowest point.
  double h_min = std::numeric_limits<double>::infinity();
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& p : obj) {
    h_min = std::min(h_min, -a.dot(p.cast<double>()));
    centre += p.cast<double>();
  }
  centre /= static_cast<double>(obj.size());
  if (q.object_centre_world.allFinite() && q.object_centre_world != Eigen::Vector3d::Zero())
    centre = q.object_centre_world;

  // Seed contacts: side points with a low surface variation, drawn deterministically.
  std::vector<std::uint32_t> seeds;
  for (std::size_t i = 0; i < obj.size(); ++i) {
    if (!normals->valid(i) || normals->variation[i] > settings.max_surface_variation) continue;
    if (std::abs(normals->normal[i].cast<double>().dot(a)) <= sin_cone) seeds.push_back(static_cast<std::uint32_t>(i));
  }
  std::mt19937 rng(settings.seed);
  for (std::size_t i = seeds.size(); i > 1; --i) std::swap(seeds[i - 1], seeds[rng() % i]);  // portable shuffle
  if (seeds.size() > settings.seed_count) seeds.resize(settings.seed_count);

  // Scene structure for the self-check.
  std::span<const Eigen::Vector3f> scene = q.scene_cloud_world.empty() ? std::span<const Eigen::Vector3f>(obj)
                                                                       : q.scene_cloud_world;
  const kdtree<std::span<const Eigen::Vector3f>> scene_tree(scene);
  std::vector<neighbor> near;

  struct scored {
    grasp_candidate c;
    double tilt{0};
    std::size_t order{0};
  };
  std::vector<scored> out;
  const double max_contact = gripper.max_opening_m;
  const double band = 0.5 * gripper.finger_height_m;
  const double tilts[3] = {0.0, settings.approach_tilt_rad, -settings.approach_tilt_rad};
  const int n_tilts = settings.approach_tilt_rad > 0.0 ? 3 : 1;

  for (const std::uint32_t si : seeds) {
    const Eigen::Vector3d p = obj[si].cast<double>();
    const Eigen::Vector3d n_p = normals->normal[si].cast<double>();
    Eigen::Vector3d m = n_p - n_p.dot(a) * a;
    if (!(m.norm() > 1e-6)) continue;
    const Eigen::Vector3d x = -m.normalized();
    const Eigen::Vector3d y_band = a.cross(x);  // perpendicular to the closing line, in the plane
    const double h_p = -a.dot(p);
    const double h_tcp = std::max(h_p - settings.fingertip_below_contact_m, h_min + settings.floor_clearance_m);
    if (h_tcp > h_p) continue;  // the contact would be below the fingertips
    // Opposite contact: the farthest band point along x above the fingertips.
    double s_max = 0.0;
    std::uint32_t q_idx = si;
    bool too_wide = false;
    for (std::size_t j = 0; j < obj.size(); ++j) {
      const Eigen::Vector3d d = obj[j].cast<double>() - p;
      if (std::abs(d.dot(y_band)) > band) continue;
      if (-a.dot(obj[j].cast<double>()) < h_tcp) continue;
      const double s = d.dot(x);
      if (s > max_contact) {
        too_wide = true;
        break;
      }
      if (s > s_max) {
        s_max = s;
        q_idx = static_cast<std::uint32_t>(j);
      }
    }
    if (too_wide || s_max < settings.min_contact_width_m) continue;
    bool observed = false;
    if (normals->valid(q_idx)) {
      const Eigen::Vector3d n_q = normals->normal[q_idx].cast<double>();
      if (std::abs(n_q.dot(a)) <= sin_cone) {  // an observed side point: must oppose p
        if (n_q.dot(x) < cos_cone) continue;
        observed = true;
      }
    }
    double width = s_max + 2.0 * settings.finger_clearance_m;
    if (width > gripper.max_opening_m) {
      if (s_max + 0.004 > gripper.max_opening_m) continue;  // less than 2 mm per side
      width = gripper.max_opening_m;
    }
    const Eigen::Vector3d tcp = p + 0.5 * s_max * x + (h_p - h_tcp) * a;
    const Eigen::Vector3d off = (tcp - centre) - (tcp - centre).dot(a) * a;
    for (int t = 0; t < n_tilts; ++t) {
      const Eigen::Vector3d z = Eigen::AngleAxisd(tilts[t], x) * a;
      grasp_candidate c;
      c.T_world_grasp.linear().col(0) = x;
      c.T_world_grasp.linear().col(1) = z.cross(x).normalized();
      c.T_world_grasp.linear().col(2) = z;
      c.T_world_grasp.translation() = tcp;
      c.width_m = width;
      c.contact_world = p;
      if (detail::antipodal_collides(gripper, c, scene, scene_tree, near)) continue;
      const double tilt_term = settings.approach_tilt_rad > 0.0 ? 1.0 - std::abs(tilts[t]) / settings.approach_tilt_rad : 1.0;
      c.score = 0.5 * std::exp(-off.norm() / 0.05) + (observed ? 0.3 : 0.0) + 0.2 * tilt_term;
      out.push_back(scored{c, tilts[t], out.size()});
    }
  }
  std::stable_sort(out.begin(), out.end(), [](const scored& l, const scored& r) { return l.c.score > r.c.score; });
  std::vector<grasp_candidate> result_list;
  std::vector<double> kept_tilts;
  for (const scored& s : out) {
    if (result_list.size() >= settings.max_candidates) break;
    bool dup = false;
    for (std::size_t k = 0; k < result_list.size() && !dup; ++k)
      dup = kept_tilts[k] == s.tilt && (result_list[k].tcp_world() - s.c.tcp_world()).norm() < 0.005 &&
            result_list[k].closing_world().dot(s.c.closing_world()) > std::cos(0.1745);
    if (dup) continue;
    result_list.push_back(s.c);
    kept_tilts.push_back(s.tilt);
  }
  return result_list;
}
#endif

static_assert(grasp_proposer<antipodal_proposer>, "antipodal_proposer must model gvla::grasp_proposer");

}  // namespace gvla
