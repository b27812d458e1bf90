// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Stage `grasp`: the target's cloud and centre, the proposer's candidates in the
/// canonical frame, the collision filter and nearest-centre selection; and its parts,
/// which `gvla filter-grasps` calls for candidates read from a file.
///
/// One rule for each step, used by the pipeline and the command line alike:
///  - **object** (`grasp_object_of`): the target's 3D range is the box of its lifted points
///    and its mask cloud, grown by `crop_margin_m`; its cloud is the mask cloud (with
///    `object_cloud_from_mask`), else the scene cropped to that range; its centre is the
///    centroid of that cloud (`centre_source::object_cloud`, the default: with the lift
///    stage's banded mask cloud, the centroid of the object's visible surface) or of the
///    lifted points (`object_points`, the paper's rule, biased by where the few points
///    fall). With no lifted points the cloud's centroid is used.
///  - **convert** (`canonicalise_candidates`): each candidate to the canonical frame
///    (`to_canonical`); a rotation orthonormal only to within `reorthonormalise_max`
///    (float32 rows, poses derived from pixels) is first projected onto the nearest rotation
///    (SVD) and counted; one that still fails is *unconvertible*: rejected as `invalid`
///    (counted, with its error) or, with `filter.on_invalid = fail`, the stage's error.
///  - **filter** (`grasp_filter`): the scene is the scene cloud's stride-`scene_stride`
///    subsample (the scene's own points, not copied, when it was built at that stride;
///    `scene_stride` must be a multiple of the scene's stride; the proposer and the crop see
///    all of it). When it is the scene's own points, the filter gets only those in the image
///    window of the candidates' reach (`scene_cloud::points_seeing`), the same answer. The
///    occluded-space test runs whenever a depth image is given and its policy is not `off`.
///  - **select** (`select_nearest_centre`).
///
/// Steps (`stage_failure::step`): `"settings"`, `"object"`, `"propose"`, `"convert"`, `"filter"`, `"select"`.
/// The report keeps everything computed before the failing step (candidates and their
/// rejection reasons when no grasp is feasible). Thread-safety: as the proposer's `propose`.

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/geometry/crop.hpp"
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/concepts.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/grasp/gripper.hpp"
#include "gvla/grasp/selection.hpp"

#include <Eigen/Core>
#if GVLA_HEADER_BODIES
#include <Eigen/SVD>  // nearest_rotation_within()
#endif

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Where the object centre of the selection comes from.
enum class centre_source : std::uint8_t {
  object_points,  ///< the centroid of the target's lifted 3D points (the paper's rule)
  object_cloud,   ///< the centroid of the target's cloud (its banded mask cloud, or the crop); the default
};

/// @brief Settings of the grasp stage.
struct grasp_stage_settings {
  int scene_stride{2};                ///< the filter's scene: every n-th pixel of the scene cloud, in [1, 64]
  float crop_margin_m{0.03f};         ///< grown around the target's 3D range, metres, finite and >= 0
  bool object_cloud_from_mask{true};  ///< object cloud: the target's mask cloud (else the crop)
  parallel_jaw_gripper gripper{};     ///< the gripper model of the filter
  /// The collision filter. The stage's defaults are the safe ones: an invalid candidate is
  /// rejected (reason `invalid`, counted) instead of failing the stage (`on_invalid = fail`
  /// to opt in), and the occluded-space test rejects a grasp with more than
  /// `occlusion.max_fraction` (5 %) of its gripper volume behind the observed surface (the
  /// depth image is always at hand in the stage; `occlusion.policy = off` to turn it off).
  filter_settings filter{.min_points = 1,
                         .min_object_points = 1,
                         .on_invalid = invalid_candidate_policy::reject,
                         .cell_m = 0.0,
                         .occlusion = {.policy = occlusion_policy::reject_above_fraction}};
  selection_settings selection{};     ///< nearest-centre selection
  centre_source centre{centre_source::object_cloud};
  /// Rotations orthonormal to within this (max |R^T R - I|) but not to `rotation_tolerance`
  /// are projected onto the nearest rotation; in [0, 0.1]; 0 disables.
  double reorthonormalise_max{1e-3};

  /// @brief `grasp_errc::invalid_settings` naming the field (or the gripper's, filter's and
  /// selection's own errors) unless every field is in its domain.
  [[nodiscard]] result<void> validate() const {
    if (scene_stride < 1 || scene_stride > 64)
      return make_error(grasp_errc::invalid_settings,
                        "grasp_stage_settings::scene_stride must be in [1, 64], got " + std::to_string(scene_stride));
    if (!(std::isfinite(crop_margin_m) && crop_margin_m >= 0.0f))
      return make_error(grasp_errc::invalid_settings, "grasp_stage_settings::crop_margin_m must be finite and >= 0");
    if (!(reorthonormalise_max >= 0.0 && reorthonormalise_max <= 0.1))
      return make_error(grasp_errc::invalid_settings, "grasp_stage_settings::reorthonormalise_max must be in [0, 0.1]");
    if (auto ok = gripper.validate(); !ok) return ok;
    if (auto ok = filter.validate(); !ok) return ok;
    return selection.validate();
  }
};

/// @brief The target as the grasp stage takes it (non-owning views; they must outlive the call).
struct grasp_target {
  std::string_view label{};
  std::size_t object_index{0};                       ///< the object's index in the lift report
  std::span<const Eigen::Vector3d> points_world{};   ///< its lifted points (may be empty)
  std::span<const Eigen::Vector3f> cloud_world{};    ///< its mask's scene points (may be empty: the crop is used)
  std::span<const std::uint32_t> pixel_indices{};    ///< the pixels of `cloud_world` (y * width + x), when known
  image_view<std::uint8_t> mask{};                   ///< its mask over the depth image, when it has one
};

/// @brief The target's cloud, range and centre (the `object` step).
struct grasp_object {
  std::vector<Eigen::Vector3f> cloud_world;
  Eigen::AlignedBox3f range_world{};
  Eigen::Vector3d centre_world{Eigen::Vector3d::Zero()};
};

/// @brief The `object` step (see the file doc).
/// @return the object, or `grasp_errc::empty_object` (no finite point in its range or
///   cloud), `core_errc::invalid_argument` (a bad margin).
[[nodiscard]] GVLA_INLINE result<grasp_object> grasp_object_of(std::span<const Eigen::Vector3f> scene_world,
                                                          const grasp_target& target,
                                                          const grasp_stage_settings& settings)
#if GVLA_HEADER_BODIES
{
  grasp_object out;
  std::vector<Eigen::Vector3f> range_points;
  range_points.reserve(target.points_world.size() + target.cloud_world.size());
  for (const auto& p : target.points_world) range_points.push_back(p.cast<float>());
  range_points.insert(range_points.end(), target.cloud_world.begin(), target.cloud_world.end());
  auto range = object_range(range_points, settings.crop_margin_m);
  if (!range)
    return make_error(grasp_errc::empty_object, "the target '" + std::string(target.label) + "' has no finite 3D point");
  out.range_world = *range;
  if (settings.object_cloud_from_mask && !target.cloud_world.empty())
    out.cloud_world.assign(target.cloud_world.begin(), target.cloud_world.end());
  else {
    const std::vector<std::uint32_t> inside = crop_indices(scene_world, *range);
    out.cloud_world.reserve(inside.size());
    for (const std::uint32_t i : inside) out.cloud_world.push_back(scene_world[i]);
  }
  if (out.cloud_world.empty())
    return make_error(grasp_errc::empty_object, "the target's 3D range holds no scene point");
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  if (settings.centre == centre_source::object_points && !target.points_world.empty()) {
    auto pc = object_centre(target.points_world);
    if (!pc) return forward_error(std::move(pc.error()));
    out.centre_world = *pc;
    return out;
  }
  for (const auto& p : out.cloud_world)
    if (p.allFinite()) {
      c += p.cast<double>();
      ++n;
    }
  if (n == 0) return make_error(grasp_errc::empty_object, "the target's cloud has no finite point");
  out.centre_world = c / static_cast<double>(n);
  return out;
}
#else
;
#endif

/// @brief Candidates in the canonical frame (the `convert` step).
struct canonical_candidates {
  std::vector<grasp_candidate> candidates;          ///< canonical, input order, convertible ones only
  std::vector<std::size_t> source_index;            ///< input index of each candidate
  std::vector<std::pair<std::size_t, error>> unconvertible;  ///< input index and error of the others
  std::size_t reorthonormalised{0};                 ///< rotations projected onto the nearest rotation
};

/// @brief `R` projected onto the nearest rotation (SVD, `U V^T`) when it is orthonormal to
/// within `max` (max |R^T R - I|) but not to `rotation_tolerance`, and right-handed: a
/// rotation written with a few digits (GraspNet's CSV rows). `std::nullopt` otherwise (a
/// rotation already within `rotation_tolerance`, or one too far off to be only rounding).
[[nodiscard]] inline std::optional<Eigen::Matrix3d> nearest_rotation_within(const Eigen::Matrix3d& R, double max) {
  const double ortho = R.allFinite() ? (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() : 1.0;
  if (!(ortho > rotation_tolerance && ortho <= max && R.determinant() > 0.0)) return std::nullopt;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return Eigen::Matrix3d(svd.matrixU() * svd.matrixV().transpose());
}

/// @brief The `convert` step (see the file doc): never fails; the caller decides what an
/// unconvertible candidate means.
[[nodiscard]] GVLA_INLINE canonical_candidates canonicalise_candidates(std::span<const grasp_candidate> raw,
                                                                  grasp_convention convention,
                                                                  double reorthonormalise_max = 1e-3)
#if GVLA_HEADER_BODIES
{
  canonical_candidates out;
  out.candidates.reserve(raw.size());
  out.source_index.reserve(raw.size());
  for (std::size_t i = 0; i < raw.size(); ++i) {
    grasp_candidate c = raw[i];
    if (const auto R = nearest_rotation_within(c.T_world_grasp.linear(), reorthonormalise_max)) {
      c.T_world_grasp.linear() = *R;
      ++out.reorthonormalised;
    }
    auto k = to_canonical(c, convention);
    if (!k) {
      error e = std::move(k.error());
      e.index = i;
      out.unconvertible.emplace_back(i, std::move(e));
      continue;
    }
    out.candidates.push_back(std::move(*k));
    out.source_index.push_back(i);
  }
  return out;
}
#else
;
#endif

/// @brief `grasp_errc::convention_mismatch` when every candidate declared in the GraspNet
/// convention has depth 0. GraspNet rows carry the approach depth (0.01 - 0.04 m in the
/// dataset); candidates that all have depth 0 are almost surely canonical poses (e.g. from
/// io::graspnet_rows_to_candidates) declared as GraspNet, which a second conversion would
/// move by the depth and rotate by 90 degrees.
[[nodiscard]] GVLA_INLINE std::optional<error> graspnet_depth_mismatch(std::span<const grasp_candidate> raw,
                                                                  grasp_convention convention)
#if GVLA_HEADER_BODIES
{
  if (convention != grasp_convention::graspnet || raw.empty()) return std::nullopt;
  for (const auto& c : raw)
    if (c.depth_m != 0.0) return std::nullopt;
  return make_error(grasp_errc::convention_mismatch,
                    "every candidate declared in the GraspNet convention has depth 0: canonical poses (e.g. from "
                    "io::graspnet_rows_to_candidates) declared as GraspNet? declare grasp_convention::canonical")
      .value();
}
#else
;
#endif

/// @brief What the `grasp` stage produced.
struct grasp_report {
  std::size_t scene_points{0};                        ///< points the filter saw (the strided scene)
  std::size_t object_points{0};                       ///< points of the target's cloud
  Eigen::AlignedBox3f object_range{};                 ///< the target's 3D range (world)
  Eigen::Vector3d object_centre_world{Eigen::Vector3d::Zero()};
  std::vector<grasp_candidate> candidates;            ///< canonical, the proposer's order (convertible ones)
  std::vector<std::size_t> source_index;              ///< the proposer's index of each candidate
  std::vector<std::pair<std::size_t, error>> unconvertible;  ///< candidates that could not be converted
  std::size_t reorthonormalised{0};
  filter_result filter{};                             ///< reasons per candidate, counts (unconvertible ones counted as invalid)
  std::optional<grasp_selection> selection{};
  [[nodiscard]] std::optional<grasp_candidate> chosen() const {
    if (!selection) return std::nullopt;
    return candidates[selection->index];
  }
};

/// @brief The `convert`, `filter` and `select` steps over raw candidates in `convention`.
/// @param depth, cam the depth image for the occluded-space test (nullptr: no test; a
///   policy other than `off` then fails at `"filter"` with `invalid_settings`)
/// @param report filled with the object, candidates, reasons and the selection
/// @param scene when `scene_world` is all of this scene cloud's points: the filter reads only
///   the points where the candidates' reach can be seen in the image
///   (`scene_cloud::points_seeing`), the same answer for less reading
/// @param window_buffer where those points are copied (its storage reused; nullptr: a
///   vector of the call's own)
/// @return the failure, if any
template <grasp_obstacle_check Obstacle, class DepthT>
[[nodiscard]] std::optional<stage_failure> filter_and_select(std::span<const grasp_candidate> raw,
                                                             grasp_convention convention,
                                                             std::span<const Eigen::Vector3f> scene_world,
                                                             const grasp_object& object,
                                                             const depth_view<DepthT>* depth, const camera& cam,
                                                             const Obstacle& obstacle,
                                                             const grasp_stage_settings& settings,
                                                             std::size_t target_index, grasp_report& report,
                                                             const scene_cloud* scene = nullptr,
                                                             std::vector<Eigen::Vector3f>* window_buffer = nullptr) {
  if (auto e = graspnet_depth_mismatch(raw, convention)) return stage_failure{"convert", std::move(*e)};
  auto conv = canonicalise_candidates(raw, convention, settings.reorthonormalise_max);
  report.candidates = std::move(conv.candidates);
  report.source_index = std::move(conv.source_index);
  report.unconvertible = std::move(conv.unconvertible);
  report.reorthonormalised = conv.reorthonormalised;
  if (!report.unconvertible.empty() && settings.filter.on_invalid == invalid_candidate_policy::fail)
    return stage_failure{"convert", report.unconvertible.front().second};
  if (report.candidates.empty()) {
    report.filter.counts.invalid = report.unconvertible.size();
    return stage_failure{"select", make_error(grasp_errc::no_candidates,
                                              raw.empty() ? "no grasp candidate for the target"
                                                          : "no candidate could be converted to the canonical frame")
                                       .value()};
  }
  grasp_filter<Obstacle> f{settings.gripper, settings.filter, obstacle};
  std::vector<Eigen::Vector3f> own;
  std::vector<Eigen::Vector3f>& seen = window_buffer != nullptr ? *window_buffer : own;
  if (scene != nullptr && scene->points().xyz.data() == scene_world.data() && scene->size() == scene_world.size()) {
    scene->points_seeing_into(reach_of(report.candidates, settings.gripper).scene, seen);
    if (!seen.empty()) scene_world = seen;  // else every candidate is invalid or sees nothing: the whole scene
  }
  auto filtered = depth ? f.filter(std::span<const grasp_candidate>(report.candidates), scene_world, object.cloud_world,
                                   *depth, cam)
                        : f.filter(std::span<const grasp_candidate>(report.candidates), scene_world, object.cloud_world);
  if (!filtered) {
    error e = std::move(filtered.error());
    if (e.index && *e.index < report.source_index.size()) e.index = report.source_index[*e.index];
    return stage_failure{"filter", std::move(e)};
  }
  report.filter = std::move(*filtered);
  report.filter.counts.invalid += report.unconvertible.size();
  auto pick = select_nearest_centre(report.candidates, report.filter, object.centre_world, settings.selection);
  if (!pick) {
    error e = std::move(pick.error());
    e.index = target_index;
    return stage_failure{"select", std::move(e)};
  }
  report.selection = *pick;
  return std::nullopt;
}

/// @brief Stage `grasp` (see the file doc).
/// @param proposer a `grasp_proposer`; its candidates are converted from `Proposer::convention`
/// @param obstacle a `grasp_obstacle_check` (e.g. `no_obstacle_check{}`)
/// @param scene the frame's scene cloud
/// @param target the target (views into the lift report)
/// @param depth, cam the frame's depth (for the proposer and the occluded-space test) and camera
/// @param window_buffer storage for the filter's window of the scene, reused (the pipeline
///   keeps one between runs); nullptr: the stage's own
/// Example: `auto g = gvla::grasp_stage(gvla::antipodal_proposer{}, gvla::no_obstacle_check{}, scene, target, frame.depth, frame.cam);`
template <class Proposer, class Obstacle, class DepthT>
[[nodiscard]] stage_result<grasp_report> grasp_stage(const Proposer& proposer, const Obstacle& obstacle,
                                                     const scene_cloud& scene, const grasp_target& target,
                                                     const depth_view<DepthT>& depth, const camera& cam,
                                                     const grasp_stage_settings& settings = {},
                                                     std::vector<Eigen::Vector3f>* window_buffer = nullptr) {
  static_assert(grasp_proposer<Proposer>,
                "gvla::grasp_stage: the proposer must model gvla::grasp_proposer: a static convention and "
                "propose(const grasp_query&) -> result<std::vector<grasp_candidate>>");
  static_assert(grasp_obstacle_check<Obstacle>, "gvla::grasp_stage: the obstacle check must model gvla::grasp_obstacle_check");
  stage_result<grasp_report> out;
  grasp_report& r = out.report;
  if (auto ok = settings.validate(); !ok) return std::move(out.fail("settings", std::move(ok.error())));
  // The filter's scene: the scene cloud's own points when it was built at the filter's
  // stride (the pipeline's case: no copy), else its stride-`scene_stride` subsample.
  if (settings.scene_stride % scene.stride() != 0)
    return std::move(out.fail("settings", make_error(grasp_errc::invalid_settings,
                                                     "grasp_stage_settings::scene_stride (" +
                                                         std::to_string(settings.scene_stride) +
                                                         ") is not a multiple of the scene cloud's stride (" +
                                                         std::to_string(scene.stride()) + ")")));
  std::vector<Eigen::Vector3f> subsample;
  if (settings.scene_stride != scene.stride()) subsample = scene.strided(settings.scene_stride);
  const std::span<const Eigen::Vector3f> filter_scene =
      settings.scene_stride == scene.stride() ? std::span<const Eigen::Vector3f>(scene.points().xyz) : subsample;
  r.scene_points = filter_scene.size();
  if (filter_scene.empty())
    return std::move(out.fail("object", make_error(grasp_errc::empty_scene, "the frame has no valid depth in the scene range")));
  auto object = grasp_object_of(filter_scene, target, settings);
  if (!object) return std::move(out.fail("object", std::move(object.error())));
  r.object_range = object->range_world;
  r.object_points = object->cloud_world.size();
  r.object_centre_world = object->centre_world;

  grasp_query q;
  q.object_cloud_world = object->cloud_world;
  q.scene_cloud_world = filter_scene;
  q.object_points_world = target.points_world;
  q.object_centre_world = object->centre_world;
  q.cam = cam;
  q.depth = depth;
  q.target_label = target.label;
  q.target_mask = target.mask;
  if (settings.object_cloud_from_mask && !target.cloud_world.empty()) q.target_pixels = target.pixel_indices;
  auto proposed = proposer.propose(q);
  if (!proposed) return std::move(out.fail("propose", std::move(proposed.error())));
  if (auto failed = filter_and_select(std::span<const grasp_candidate>(*proposed), Proposer::convention, filter_scene,
                                      *object, &depth, cam, obstacle, settings, target.object_index, r, &scene,
                                      window_buffer))
    out.failure = std::move(failed);
  return out;
}

}  // namespace gvla
