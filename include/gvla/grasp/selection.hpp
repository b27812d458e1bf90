// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Grasp selection: of the candidates the collision filter accepted, the one whose
/// grasp centre (the TCP) is nearest the object's centre (the centroid of its valid 3D
/// points), the GeneralVLA HGM rule.
///
/// Cost of an accepted candidate `i`: `cost_i = |tcp_i - centre| - score_weight_m * score_i`
/// (metres; `score_weight_m = 0`, the default, is the pure nearest-centre rule). The chosen
/// candidate has the smallest cost; ties are broken by the higher score, then the lower
/// index. With an approach cone, candidates whose approach direction makes more than
/// `half_angle_rad` with the cone axis are not considered (e.g. top-down within 30°:
/// axis (0, 0, -1), half angle pi/6; the angle test is `approach . axis >= cos(half_angle)`).
/// Thread-safe (pure functions).

#include "gvla/core/config.hpp"
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/grasp.hpp"

#include <Eigen/Core>

#include <cmath>
#include <cstddef>
#include <numbers>
#include <optional>
#include <span>
#include <string>

namespace gvla {

/// @brief The object centre: the centroid of the finite points (non-finite ones are skipped).
/// @return `grasp_errc::empty_object` when no point is finite.
[[nodiscard]] GVLA_INLINE result<Eigen::Vector3d> object_centre(std::span<const Eigen::Vector3d> points_world)
#if GVLA_HEADER_BODIES
{
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (const Eigen::Vector3d& p : points_world)
    if (p.allFinite()) {
      sum += p;
      ++n;
    }
  if (n == 0) return make_error(grasp_errc::empty_object, "the object has no finite 3D point");
  return Eigen::Vector3d(sum / static_cast<double>(n));
}
#else
;
#endif

/// @brief Approach directions allowed by the selection: within `half_angle_rad` of `axis_world`.
struct approach_cone {
  Eigen::Vector3d axis_world{0.0, 0.0, -1.0};        ///< unit (normalised on use), world frame
  double half_angle_rad{std::numbers::pi / 6.0};      ///< in [0, pi]
};

/// @brief Selection settings.
struct selection_settings {
  double score_weight_m{0.0};           ///< metres of distance one unit of score is worth (finite, >= 0)
  std::optional<approach_cone> cone{};  ///< restrict the approach direction (none by default)

  /// @brief `grasp_errc::invalid_settings` unless the weight is finite and >= 0 and the cone
  /// (when set) has a finite non-zero axis and a half angle in [0, pi]; the message names the field.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = grasp_errc::invalid_settings;
    if (!(std::isfinite(score_weight_m) && score_weight_m >= 0.0))
      return setting_error(code, "selection_settings::score_weight_m", "must be finite and >= 0", score_weight_m);
    if (cone) {
      if (!cone->axis_world.allFinite() || !(cone->axis_world.norm() > 0.0))
        return setting_error(code, "selection_settings::cone.axis_world", "must be finite and non-zero (norm)",
                             cone->axis_world.norm());
      if (!(cone->half_angle_rad >= 0.0 && cone->half_angle_rad <= std::numbers::pi))
        return setting_error(code, "selection_settings::cone.half_angle_rad", "must be in [0, pi]",
                             cone->half_angle_rad);
    }
    return {};
  }
};

/// @brief The chosen candidate.
struct grasp_selection {
  std::size_t index{0};        ///< into the candidate list
  double distance_m{0.0};      ///< TCP to object centre, metres
  double cost{0.0};            ///< the selection cost (see the file doc)
  std::size_t considered{0};   ///< accepted candidates inside the cone
  std::size_t outside_cone{0}; ///< accepted candidates rejected by the cone
};

/// @brief Picks the accepted candidate nearest the object centre.
///
/// @param candidates canonical candidates (the ones given to the filter)
/// @param filtered   the filter's result for exactly these candidates
/// @param centre_world the object centre (see `object_centre`), world frame, metres
/// @param s          selection settings
/// @return the selection, or `no_candidates` (empty list), `size_mismatch` (the filter result
///   is for another list), `invalid_settings` (bad settings or a non-finite centre),
///   `no_feasible_grasp` (nothing accepted or nothing in the cone; the message holds the
///   counts per reason and the cone count).
/// Example: `auto pick = gvla::select_nearest_centre(cands, *filtered, *gvla::object_centre(pts));`
[[nodiscard]] GVLA_INLINE result<grasp_selection> select_nearest_centre(std::span<const grasp_candidate> candidates,
                                                                   const filter_result& filtered,
                                                                   const Eigen::Vector3d& centre_world,
                                                                   const selection_settings& s = {})
#if GVLA_HEADER_BODIES
{
  if (candidates.empty()) return make_error(grasp_errc::no_candidates, "no grasp candidates to select from");
  if (filtered.reasons.size() != candidates.size())
    return make_error(grasp_errc::size_mismatch, "the filter result has " + std::to_string(filtered.reasons.size()) +
                                                     " reasons for " + std::to_string(candidates.size()) +
                                                     " candidates");
  if (auto ok = s.validate(); !ok) return forward_error(ok.error());
  if (!centre_world.allFinite()) return make_error(grasp_errc::invalid_settings, "the object centre is not finite");
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();
  double cos_max = -1.0;
  if (s.cone) {
    axis = s.cone->axis_world.normalized();
    cos_max = std::cos(s.cone->half_angle_rad);
  }
  grasp_selection best;
  bool found = false;
  double best_score = 0.0;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    if (filtered.reasons[i] != rejection_reason::none) continue;
    const grasp_candidate& c = candidates[i];
    if (s.cone && !(c.approach_world().dot(axis) >= cos_max)) {
      ++best.outside_cone;
      continue;
    }
    ++best.considered;
    const double d = (c.tcp_world() - centre_world).norm();
    const double cost = d - s.score_weight_m * c.score;
    if (!found || cost < best.cost || (cost == best.cost && c.score > best_score)) {
      found = true;
      best.index = i;
      best.distance_m = d;
      best.cost = cost;
      best_score = c.score;
    }
  }
  if (!found)
    return make_error(grasp_errc::no_feasible_grasp,
                      "no collision-free grasp among " + std::to_string(candidates.size()) + " candidates (" +
                          filtered.counts.summary() + ", outside cone " + std::to_string(best.outside_cone) + ")");
  return best;
}
#else
;
#endif

}  // namespace gvla
