// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Surface normals of a point cloud from its k nearest neighbours (PCA), oriented
/// towards a viewpoint (the camera centre).
///
/// For each point `p_i` the `k` nearest finite points (including `p_i` itself; ties by the
/// lower index, see `gvla::kdtree`) are gathered, optionally limited to `max_radius_m`; their
/// covariance `C = 1/n sum (q - mean)(q - mean)^T` is decomposed, and the normal is the
/// eigenvector of the smallest eigenvalue, flipped so that `n . (viewpoint - p_i) >= 0`.
/// The **surface variation** `lambda_0 / (lambda_0 + lambda_1 + lambda_2)` (0 on a plane, 1/3
/// for isotropic scatter) is reported alongside: high values mark edges, corners and noise.
///
/// A point whose neighbourhood has fewer than 3 points, or whose neighbours are collinear or
/// coincident (the normal is undefined), or that is itself non-finite, gets a NaN normal and
/// NaN variation; `invalid_count` counts them. Nothing is ever silently made up.
///
/// Units: metres; the normals are unit vectors in the cloud's frame (the viewpoint must be in
/// the same frame). Thread-safety: the functions are pure (no shared state).

#include "gvla/core/cloud.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/kdtree.hpp"
#include "gvla/grasp/grasp.hpp"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

namespace gvla {

/// @brief Settings of the normal estimation.
struct normal_settings {
  std::size_t k{16};          ///< neighbours per point, the point itself included, in [3, 1024]
  double max_radius_m{0.0};   ///< neighbours farther than this are ignored, metres, finite and >= 0; 0 = no limit

  /// @brief Nothing, or `grasp_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    if (k < 3 || k > 1024) return setting_error(grasp_errc::invalid_settings, "normal_settings::k", "must be in [3, 1024]", k);
    if (!(std::isfinite(max_radius_m) && max_radius_m >= 0.0))
      return setting_error(grasp_errc::invalid_settings, "normal_settings::max_radius_m", "must be finite and >= 0",
                           max_radius_m);
    return {};
  }
};

/// @brief Normals and surface variation, one per input point (in input order).
struct surface_normals {
  std::vector<Eigen::Vector3f> normal;  ///< unit normal towards the viewpoint, or NaN (see file doc)
  std::vector<float> variation;         ///< lambda_0 / (lambda_0 + lambda_1 + lambda_2), or NaN
  std::size_t invalid_count{0};         ///< points with a NaN normal
  [[nodiscard]] std::size_t size() const noexcept { return normal.size(); }
  [[nodiscard]] bool valid(std::size_t i) const noexcept { return !std::isnan(normal[i].x()); }
};

namespace detail {

/// @brief PCA normal of a neighbourhood: the smallest-eigenvalue eigenvector of its covariance,
/// oriented so that `n . (viewpoint - p) >= 0`. Returns false (and leaves the outputs NaN) for
/// fewer than 3 points or a degenerate (collinear / coincident) neighbourhood.
template <class Points>
[[nodiscard]] bool pca_normal(const Points& neighbourhood, const Eigen::Vector3d& p, const Eigen::Vector3d& viewpoint,
                              Eigen::Vector3f& normal, float& variation) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  normal = Eigen::Vector3f::Constant(nan);
  variation = nan;
  const std::size_t n = neighbourhood.size();
  if (n < 3) return false;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& q : neighbourhood) mean += q.template cast<double>();
  mean /= static_cast<double>(n);
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& q : neighbourhood) {
    const Eigen::Vector3d d = q.template cast<double>() - mean;
    C.noalias() += d * d.transpose();
  }
  C /= static_cast<double>(n);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  if (es.info() != Eigen::Success) return false;
  const Eigen::Vector3d ev = es.eigenvalues();  // ascending
  const double sum = ev.sum();
  // Undefined normal: all points coincide, or they lie on a line (two vanishing eigenvalues).
  if (!(sum > 0.0) || !(ev(1) > 1e-9 * sum)) return false;
  Eigen::Vector3d nd = es.eigenvectors().col(0).normalized();
  if (nd.dot(viewpoint - p) < 0.0) nd = -nd;
  normal = nd.cast<float>();
  variation = static_cast<float>(std::max(ev(0), 0.0) / sum);
  return true;
}

}  // namespace detail

/// @brief Estimates a normal per point from its k nearest neighbours (see the file doc).
///
/// @param cloud any `point_cloud_like` cloud, metres
/// @param viewpoint the point the normals face (usually the camera centre,
///   `T_world_camera.translation()` for a world-frame cloud), same frame as the cloud
/// @param settings `k` in [3, 1024], `max_radius_m` finite and >= 0
/// @return the normals, or `grasp_errc::invalid_settings` (`settings.validate()`),
///   `core_errc::invalid_argument` (a non-finite viewpoint), `core_errc::empty_input` (no finite point), `core_errc::too_few_points`
///   (fewer than 3 finite points).
///
/// Example: `auto n = gvla::estimate_normals(cloud_world, cam.T_world_camera.translation());`
template <point_cloud_like C>
[[nodiscard]] result<surface_normals> estimate_normals(const C& cloud, const Eigen::Vector3d& viewpoint,
                                                       const normal_settings& settings = {}) {
  if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
  if (!viewpoint.allFinite()) return make_error(core_errc::invalid_argument, "viewpoint is not finite");
  const std::size_t n = traits::size(cloud);
  const kdtree<C> tree(cloud);
  if (tree.empty()) return make_error(core_errc::empty_input, "the cloud has no finite point");
  if (tree.size() < 3) return make_error(core_errc::too_few_points, "normals need at least 3 finite points");

  surface_normals out;
  out.normal.resize(n);
  out.variation.resize(n);
  std::vector<neighbor> hits(settings.k);
  std::vector<Eigen::Vector3f> nb;
  nb.reserve(settings.k);
  const float r_max = static_cast<float>(settings.max_radius_m);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f p = traits::point(cloud, i);
    nb.clear();
    if (p.allFinite()) {
      const std::size_t m = tree.knn(p, settings.k, std::span<neighbor>(hits));
      for (std::size_t j = 0; j < m; ++j) {
        if (r_max > 0.0f && hits[j].distance > r_max) break;  // sorted nearest first
        nb.push_back(traits::point(cloud, hits[j].index));
      }
    }
    if (!detail::pca_normal(nb, p.cast<double>(), viewpoint, out.normal[i], out.variation[i])) ++out.invalid_count;
  }
  return out;
}

}  // namespace gvla
