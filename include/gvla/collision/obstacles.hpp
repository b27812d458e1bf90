// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `obstacle_set`: user-given obstacles (boxes, cylinders, triangle meshes) in the
/// world frame, and exact-shape overlap queries against oriented boxes (the gripper's
/// finger / palm / corridor boxes) backed by FCL 0.7.
///
/// This header is part of the `gvla::collision` CMake target (it links FCL + libccd);
/// nothing in `gvla::core` includes it.
///
/// **Shapes.** Every shape is given by its pose in the world (`T_world_box`,
/// `T_world_cylinder`, `T_world_mesh`) and its size in its own frame:
///  - box: centred at its frame's origin, `half_extents` along its x, y, z (metres);
///  - cylinder: centred at its frame's origin, axis = its frame's z, `radius_m`, `half_height_m`;
///  - mesh: vertices in the mesh frame (metres) and triangles as vertex-index triples. A mesh
///    is a **surface**: a query shape lying entirely inside a closed mesh, touching none of its
///    triangles, does not collide (FCL's mesh-shape test is a surface test). Model solid
///    obstacles that can swallow the gripper as boxes or cylinders.
///
/// **Queries.** A query reports the index of the first obstacle (in insertion order) whose
/// shape overlaps the query shape. Touching within FCL's GJK tolerance (about 1e-6 m) may be
/// reported either way; callers that need a safety margin inflate the query shape.
///
/// **FCL results are not sticky here.** FCL's `collide` appends to the `CollisionResult` it
/// is given and stops early once the request is satisfied, so a result reused across queries
/// would keep reporting the first contact. Every query here clears its result before each
/// narrow-phase call (and owns it, so nothing leaks from one query to the next).
///
/// **Solver.** Narrow phase uses FCL's own GJK (`GST_INDEP`); FCL issue #589 reports wrong
/// box-capsule answers with the libccd solver.
///
/// **Thread-safety.** Adding obstacles is not thread-safe; const queries are (each query owns
/// its FCL request, result and query object; the shared obstacle objects are only read).

#include "gvla/core/result.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/math/bv/OBBRSS.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/collision_object.h>

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Codes of the collision area (FCL obstacles and swept checks).
enum class collision_errc : std::uint8_t {
  invalid_shape = 1,  ///< a size that is not finite or not > 0 (box extent, radius, height)
  invalid_pose,       ///< a pose that is not finite or whose rotation is not orthonormal and right-handed
  invalid_mesh,       ///< no triangles, a non-finite vertex, an index out of range, a degenerate triangle
  invalid_query,      ///< a query point that is not finite, or a path with too few waypoints
  backend_failure,    ///< FCL threw or refused the model (reported, never propagated as an exception)
};

[[nodiscard]] constexpr const char* category_name(collision_errc) noexcept { return "gvla.collision"; }

[[nodiscard]] constexpr std::string_view describe(collision_errc e) noexcept {
  switch (e) {
    case collision_errc::invalid_shape: return "invalid shape";
    case collision_errc::invalid_pose: return "invalid pose";
    case collision_errc::invalid_mesh: return "invalid mesh";
    case collision_errc::invalid_query: return "invalid query";
    case collision_errc::backend_failure: return "collision backend failure";
  }
  return "unknown collision error";
}

[[nodiscard]] inline std::error_code make_error_code(collision_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<collision_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::collision_errc> : std::true_type {};

namespace gvla {

/// @brief An oriented box in the world frame, double precision: the query shape of the
/// gripper model (and a box obstacle). (`gvla::oriented_box` in geometry/crop.hpp is the
/// float crop box in a cloud's frame.)
struct world_box {
  Eigen::Isometry3d T_world_box{Eigen::Isometry3d::Identity()};  ///< box centre and axes in the world
  Eigen::Vector3d half_extents{Eigen::Vector3d::Zero()};         ///< metres, along the box's x, y, z
};

/// @brief What kind of shape an obstacle is.
enum class obstacle_kind : unsigned char { box, cylinder, mesh };

[[nodiscard]] constexpr std::string_view to_string(obstacle_kind k) noexcept {
  switch (k) {
    case obstacle_kind::box: return "box";
    case obstacle_kind::cylinder: return "cylinder";
    case obstacle_kind::mesh: return "mesh";
  }
  return "box";
}

namespace detail {

/// @brief Largest accepted coordinate magnitude (metres): beyond it FCL's tolerances are meaningless.
inline constexpr double max_collision_coordinate_m = 1e6;

[[nodiscard]] inline bool finite_and_bounded(const Eigen::Vector3d& v) noexcept {
  return v.allFinite() && v.cwiseAbs().maxCoeff() <= max_collision_coordinate_m;
}

/// @brief `collision_errc::invalid_pose` unless `T` is finite with an orthonormal, right-handed rotation.
[[nodiscard]] inline result<void> check_pose(const Eigen::Isometry3d& T, const char* what) {
  if (!T.matrix().allFinite() || !finite_and_bounded(T.translation()))
    return make_error(collision_errc::invalid_pose, std::string(what) + " is not finite (or absurdly far)");
  const Eigen::Matrix3d R = T.linear();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0.0)
    return make_error(collision_errc::invalid_pose, std::string(what) + "'s rotation is not orthonormal and right-handed");
  return {};
}

[[nodiscard]] inline bool positive_size(double v) noexcept {
  return std::isfinite(v) && v > 0.0 && v <= max_collision_coordinate_m;
}

[[nodiscard]] inline fcl::Transform3d to_fcl(const Eigen::Isometry3d& T) {
  fcl::Transform3d t = fcl::Transform3d::Identity();
  t.linear() = T.linear();
  t.translation() = T.translation();
  return t;
}

/// @brief World AABB of a box (exact for the box).
[[nodiscard]] inline Eigen::AlignedBox3d box_aabb(const Eigen::Isometry3d& T, const Eigen::Vector3d& h) {
  const Eigen::Vector3d r = T.linear().cwiseAbs() * h;
  return {T.translation() - r, T.translation() + r};
}

/// @brief Runs one FCL narrow-phase test with a freshly cleared result.
///
/// `res` is reused by the caller across calls to avoid reallocating its contact vector; it
/// is cleared **before** every call, because FCL appends to it and returns early once the
/// request is satisfied (a stale contact would answer every later query).
[[nodiscard]] inline bool fcl_overlap(const fcl::CollisionObjectd& a, const fcl::CollisionObjectd& b,
                                      const fcl::CollisionRequestd& req, fcl::CollisionResultd& res) {
  res.clear();
  fcl::collide(&a, &b, req, res);
  return res.isCollision();
}

[[nodiscard]] inline fcl::CollisionRequestd overlap_request() {
  fcl::CollisionRequestd req;
  req.num_max_contacts = 1;
  req.enable_contact = false;
  req.gjk_solver_type = fcl::GJKSolverType::GST_INDEP;
  return req;
}

}  // namespace detail

/// @brief A set of obstacles in the world frame, queried by exact shape overlap (FCL).
///
/// Copyable: copies share the immutable FCL geometry. Obstacle indices are insertion order.
///
/// Example:
/// ```
/// gvla::obstacle_set obstacles;
/// auto shelf = obstacles.add_box(T_world_shelf, {0.30, 0.15, 0.01}, "shelf");
/// auto hit = obstacles.first_hit(gvla::world_box{T_world_finger, {0.005, 0.01, 0.03}});
/// if (hit && *hit) { /* the finger overlaps obstacle **hit */ }
/// ```
class obstacle_set {
 public:
  /// @brief Description of one obstacle.
  struct info {
    obstacle_kind kind{obstacle_kind::box};
    std::string name;
    Eigen::AlignedBox3d aabb_world;  ///< conservative world-frame bounds (exact for boxes)
  };

  /// @brief Adds a box obstacle.
  /// @param T_world_box box centre and axes in the world
  /// @param half_extents half sizes along the box's x, y, z, metres, each finite and > 0
  /// @return the obstacle's index, or `collision_errc::invalid_pose` / `invalid_shape`.
  [[nodiscard]] result<std::size_t> add_box(const Eigen::Isometry3d& T_world_box, const Eigen::Vector3d& half_extents,
                                            std::string name = {}) {
    if (auto ok = detail::check_pose(T_world_box, "T_world_box"); !ok) return forward_error(ok.error());
    if (!(detail::positive_size(half_extents.x()) && detail::positive_size(half_extents.y()) &&
          detail::positive_size(half_extents.z())))
      return make_error(collision_errc::invalid_shape, "box half extents must be finite and > 0");
    auto geom = std::make_shared<fcl::Boxd>(2.0 * half_extents);
    return push(obstacle_kind::box, std::move(name), geom, T_world_box);
  }

  /// @brief Adds a cylinder obstacle (axis = the cylinder frame's z, centred at its origin).
  /// @param radius_m, half_height_m metres, finite and > 0
  /// @return the obstacle's index, or `collision_errc::invalid_pose` / `invalid_shape`.
  [[nodiscard]] result<std::size_t> add_cylinder(const Eigen::Isometry3d& T_world_cylinder, double radius_m,
                                                 double half_height_m, std::string name = {}) {
    if (auto ok = detail::check_pose(T_world_cylinder, "T_world_cylinder"); !ok) return forward_error(ok.error());
    if (!detail::positive_size(radius_m) || !detail::positive_size(half_height_m))
      return make_error(collision_errc::invalid_shape, "cylinder radius and half height must be finite and > 0");
    auto geom = std::make_shared<fcl::Cylinderd>(radius_m, 2.0 * half_height_m);
    return push(obstacle_kind::cylinder, std::move(name), geom, T_world_cylinder);
  }

  /// @brief Adds a triangle-mesh obstacle (a surface; see the file doc).
  /// @param vertices_mesh vertex positions in the mesh frame, metres
  /// @param triangles vertex-index triples; each index < `vertices_mesh.size()`
  /// @return the obstacle's index, or `collision_errc::invalid_mesh` (with `index` = the
  /// offending vertex or triangle), `invalid_pose`, or `backend_failure`.
  [[nodiscard]] result<std::size_t> add_mesh(const Eigen::Isometry3d& T_world_mesh,
                                             std::span<const Eigen::Vector3d> vertices_mesh,
                                             std::span<const std::array<std::uint32_t, 3>> triangles,
                                             std::string name = {}) {
    if (auto ok = detail::check_pose(T_world_mesh, "T_world_mesh"); !ok) return forward_error(ok.error());
    if (triangles.empty()) return make_error(collision_errc::invalid_mesh, "mesh has no triangles");
    std::vector<fcl::Vector3d> ps;
    ps.reserve(vertices_mesh.size());
    for (std::size_t i = 0; i < vertices_mesh.size(); ++i) {
      if (!detail::finite_and_bounded(vertices_mesh[i]))
        return make_error(collision_errc::invalid_mesh, "mesh vertex is not finite (or absurdly far)", std::nullopt, i);
      ps.push_back(vertices_mesh[i]);
    }
    std::vector<fcl::Triangle> ts;
    ts.reserve(triangles.size());
    for (std::size_t t = 0; t < triangles.size(); ++t) {
      const auto& tri = triangles[t];
      for (const std::uint32_t v : tri)
        if (v >= ps.size())
          return make_error(collision_errc::invalid_mesh, "triangle refers to vertex " + std::to_string(v) + " of " +
                                                              std::to_string(ps.size()),
                            std::nullopt, t);
      const Eigen::Vector3d e1 = ps[tri[1]] - ps[tri[0]], e2 = ps[tri[2]] - ps[tri[0]];
      const double scale = std::max(e1.squaredNorm(), e2.squaredNorm());
      if (!(e1.cross(e2).norm() > 1e-12 * scale) || scale == 0.0)
        return make_error(collision_errc::invalid_mesh, "degenerate (zero-area) triangle", std::nullopt, t);
      ts.emplace_back(tri[0], tri[1], tri[2]);
    }
    auto geom = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
    try {
      if (geom->beginModel(static_cast<int>(ts.size()), static_cast<int>(ps.size())) != fcl::BVH_OK ||
          geom->addSubModel(ps, ts) != fcl::BVH_OK || geom->endModel() != fcl::BVH_OK)
        return make_error(collision_errc::backend_failure, "FCL refused the mesh");
      geom->computeLocalAABB();
    } catch (const std::exception& e) {
      return make_error(collision_errc::backend_failure, std::string("FCL: ") + e.what());
    }
    return push(obstacle_kind::mesh, std::move(name), geom, T_world_mesh);
  }

  [[nodiscard]] std::size_t size() const noexcept { return objects_.size(); }
  [[nodiscard]] bool empty() const noexcept { return objects_.empty(); }
  /// @brief Description of obstacle `i`. @pre `i < size()`.
  [[nodiscard]] const info& at(std::size_t i) const { return infos_.at(i); }

  /// @brief The first obstacle (lowest index) that overlaps `box`, or `nullopt` when none does.
  /// @return `collision_errc::invalid_pose` / `invalid_shape` for a bad query box,
  /// `backend_failure` when FCL throws.
  [[nodiscard]] result<std::optional<std::size_t>> first_hit(const world_box& box) const {
    if (auto ok = detail::check_pose(box.T_world_box, "query box pose"); !ok) return forward_error(ok.error());
    const Eigen::Vector3d& h = box.half_extents;
    if (!(detail::positive_size(h.x()) && detail::positive_size(h.y()) && detail::positive_size(h.z())))
      return make_error(collision_errc::invalid_shape, "query box half extents must be finite and > 0");
    return first_hit_geometry(std::make_shared<fcl::Boxd>(2.0 * h), box.T_world_box,
                              detail::box_aabb(box.T_world_box, h));
  }

  /// @brief The first obstacle that overlaps any of `boxes` (e.g. the gripper's fingers, palm and
  /// corridor), or `nullopt`. Boxes are tested in order; the first box with a hit decides.
  /// @return as `first_hit(const world_box&)`, with `index` = the offending box on error.
  [[nodiscard]] result<std::optional<std::size_t>> first_hit(std::span<const world_box> boxes) const {
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      auto r = first_hit(boxes[i]);
      if (!r) {
        error e = std::move(r.error());
        e.index = i;
        return forward_error(std::move(e));
      }
      if (*r) return r;
    }
    return std::optional<std::size_t>{};
  }

  /// @brief The first obstacle that overlaps the capsule of radius `radius_m` around the segment
  /// `p0_world -> p1_world` (a sphere when the segment has zero length), or `nullopt`.
  /// @return `collision_errc::invalid_query` for non-finite points, `invalid_shape` for a radius
  /// that is not finite and > 0, `backend_failure` when FCL throws.
  [[nodiscard]] result<std::optional<std::size_t>> first_capsule_hit(const Eigen::Vector3d& p0_world,
                                                                     const Eigen::Vector3d& p1_world,
                                                                     double radius_m) const {
    if (!detail::finite_and_bounded(p0_world) || !detail::finite_and_bounded(p1_world))
      return make_error(collision_errc::invalid_query, "segment end point is not finite (or absurdly far)");
    if (!detail::positive_size(radius_m))
      return make_error(collision_errc::invalid_shape, "capsule radius must be finite and > 0");
    const Eigen::Vector3d d = p1_world - p0_world;
    const double length = d.norm();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = 0.5 * (p0_world + p1_world);
    Eigen::AlignedBox3d aabb(p0_world.cwiseMin(p1_world).array() - radius_m,
                             p0_world.cwiseMax(p1_world).array() + radius_m);
    // Below a nanometre the axis is meaningless: a sphere is the exact shape.
    if (!(length > 1e-9)) return first_hit_geometry(std::make_shared<fcl::Sphered>(radius_m), T, aabb);
    T.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), d / length).toRotationMatrix();
    return first_hit_geometry(std::make_shared<fcl::Capsuled>(radius_m, length), T, aabb);
  }

 private:
  [[nodiscard]] result<std::size_t> push(obstacle_kind kind, std::string name,
                                         std::shared_ptr<fcl::CollisionGeometryd> geom, const Eigen::Isometry3d& T) {
    try {
      auto obj = std::make_shared<fcl::CollisionObjectd>(geom, detail::to_fcl(T));
      obj->computeAABB();
      const fcl::AABBd& a = obj->getAABB();
      infos_.push_back(info{kind, std::move(name), Eigen::AlignedBox3d(a.min_, a.max_)});
      objects_.push_back(std::move(obj));
    } catch (const std::exception& e) {
      return make_error(collision_errc::backend_failure, std::string("FCL: ") + e.what());
    }
    return objects_.size() - 1;
  }

  [[nodiscard]] result<std::optional<std::size_t>> first_hit_geometry(std::shared_ptr<fcl::CollisionGeometryd> geom,
                                                                      const Eigen::Isometry3d& T,
                                                                      const Eigen::AlignedBox3d& aabb_world) const {
    try {
      const fcl::CollisionObjectd query(std::move(geom), detail::to_fcl(T));
      const fcl::CollisionRequestd req = detail::overlap_request();
      fcl::CollisionResultd res;  // cleared before every narrow-phase call (detail::fcl_overlap)
      for (std::size_t i = 0; i < objects_.size(); ++i) {
        if (!infos_[i].aabb_world.intersects(aabb_world)) continue;  // broad phase
        if (detail::fcl_overlap(query, *objects_[i], req, res)) return std::optional<std::size_t>{i};
      }
    } catch (const std::exception& e) {
      return make_error(collision_errc::backend_failure, std::string("FCL: ") + e.what());
    }
    return std::optional<std::size_t>{};
  }

  std::vector<std::shared_ptr<const fcl::CollisionObjectd>> objects_;
  std::vector<info> infos_;
};

}  // namespace gvla
