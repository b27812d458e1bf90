// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/antipodal.hpp"

#include "gvla/grasp/collision_filter.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

static_assert(gvla::grasp_proposer<gvla::antipodal_proposer>);
static_assert(gvla::antipodal_proposer::convention == gvla::grasp_convention::canonical);

namespace {

struct rendered {
  gvla::sim::scene s;
  std::vector<Eigen::Vector3f> scene_world;
  std::vector<Eigen::Vector3f> object_world;
};

// One object on the table, rendered, back-projected (valid depth only) and cropped by the
// object's true 3D range grown by 1 cm (so a rim of table points comes along, as in real crops).
rendered render_one(const gvla::sim::object_spec& o, std::uint32_t seed = 42) {
  gvla::sim::scene_config cfg;
  cfg.width = 320;
  cfg.height = 240;
  cfg.seed = seed;
  cfg.objects = {o};
  rendered r{gvla::sim::render(cfg), {}, {}};
  const auto& K = r.s.cam.intrinsics;
  const Eigen::Isometry3d T_obj_world = r.s.T_world_object(0).inverse();
  const Eigen::Vector3d half = o.size / 2.0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      const float z = r.s.depth(u, v);
      if (!(z > 0.0f)) continue;
      const Eigen::Vector3d p = r.s.cam.T_world_camera * K.unproject({double(u), double(v)}, z);
      r.scene_world.push_back(p.cast<float>());
      Eigen::Vector3d q = T_obj_world * p;
      q.z() -= half.z();
      const bool in = o.shape == gvla::sim::shape_kind::box
                          ? (q.cwiseAbs() - half).maxCoeff() < 0.01
                          : std::hypot(q.x(), q.y()) < half.x() + 0.01 && std::abs(q.z()) < half.z() + 0.01;
      if (in) r.object_world.push_back(p.cast<float>());
    }
  return r;
}

gvla::grasp_query query_for(const rendered& r) {
  gvla::grasp_query q;
  q.object_cloud_world = r.object_world;
  q.scene_cloud_world = r.scene_world;
  q.object_centre_world = r.s.object_centre(0);
  q.cam = r.s.cam;
  return q;
}

// True when p (world) is inside the true object.
bool inside(const gvla::sim::scene& s, const Eigen::Vector3d& p) {
  const auto& o = s.config.objects[0];
  Eigen::Vector3d q = s.T_world_object(0).inverse() * p;
  q.z() -= o.size.z() / 2.0;
  if (o.shape == gvla::sim::shape_kind::box) return ((q.cwiseAbs() - o.size / 2.0).array() <= 0.0).all();
  return std::hypot(q.x(), q.y()) <= o.size.x() / 2.0 && std::abs(q.z()) <= o.size.z() / 2.0;
}

// The true outward normal (world) of the object surface nearest to p.
Eigen::Vector3d true_normal(const gvla::sim::scene& s, const Eigen::Vector3d& p) {
  const auto& o = s.config.objects[0];
  const Eigen::Isometry3d T = s.T_world_object(0);
  Eigen::Vector3d q = T.inverse() * p;
  q.z() -= o.size.z() / 2.0;
  Eigen::Vector3d n_local = Eigen::Vector3d::Zero();
  if (o.shape == gvla::sim::shape_kind::box) {
    const Eigen::Vector3d h = o.size / 2.0;
    int axis = 0;
    double best = -1e9;
    for (int i = 0; i < 3; ++i)
      if (std::abs(q[i]) - h[i] > best) {
        best = std::abs(q[i]) - h[i];
        axis = i;
      }
    n_local[axis] = q[axis] > 0 ? 1.0 : -1.0;
  } else {
    const double r = o.size.x() / 2.0;
    if (std::abs(std::abs(q.z()) - o.size.z() / 2.0) < std::abs(std::hypot(q.x(), q.y()) - r))
      n_local.z() = q.z() > 0 ? 1.0 : -1.0;
    else
      n_local = Eigen::Vector3d(q.x(), q.y(), 0.0).normalized();
  }
  return T.linear() * n_local;
}

// Closes the fingers of `c` on the true object, 5 mm back from the fingertips: walks from each
// fingertip inwards along the closing axis to the first point inside the object. Checks that both
// contacts exist and that the line of action lies inside both friction cones (true normals).
void check_true_antipodal(const gvla::sim::scene& s, const gvla::grasp_candidate& c, double mu) {
  const Eigen::Vector3d x = c.closing_world();
  const Eigen::Vector3d mid = c.tcp_world() - 0.005 * c.approach_world();
  const double half = 0.5 * c.width_m;
  std::optional<Eigen::Vector3d> c1, c2;
  for (double t = 0.0; t <= half && !c1; t += 0.0002)
    if (inside(s, mid - (half - t) * x)) c1 = mid - (half - t) * x;
  for (double t = 0.0; t <= half && !c2; t += 0.0002)
    if (inside(s, mid + (half - t) * x)) c2 = mid + (half - t) * x;
  REQUIRE(c1.has_value());
  REQUIRE(c2.has_value());
  const double cos_cone = std::cos(std::atan(mu));
  const Eigen::Vector3d n1 = true_normal(s, *c1), n2 = true_normal(s, *c2);
  // The finger at c1 pushes along +x into the surface: -n1 must be within the cone of +x.
  CHECK(-n1.dot(x) >= cos_cone);
  CHECK(n2.dot(x) >= cos_cone);
}

void check_scene(const gvla::sim::object_spec& o) {
  const rendered r = render_one(o);
  REQUIRE(r.object_world.size() > 100);
  gvla::antipodal_proposer proposer;
  auto cands = proposer.propose(query_for(r));
  REQUIRE(cands.has_value());
  REQUIRE(!cands->empty());
  // Every candidate is canonical and valid; scores are sorted.
  for (std::size_t i = 0; i < cands->size(); ++i) {
    const auto& c = (*cands)[i];
    CHECK(gvla::validate_candidate(c, proposer.gripper.max_opening_m).has_value());
    CHECK(c.contact_world.has_value());
    if (i > 0) CHECK((*cands)[i - 1].score >= c.score);
  }
  // The filter accepts the best candidate, and it holds a true antipodal pair.
  gvla::grasp_filter<> filter;
  auto f = filter.filter(std::span<const gvla::grasp_candidate>(*cands), r.scene_world, r.object_world);
  REQUIRE(f.has_value());
  CHECK(f->reasons.front() == gvla::rejection_reason::none);
  check_true_antipodal(r.s, cands->front(), proposer.settings.friction_coefficient);
  // Most of the accepted candidates are true antipodal pairs too (all of the first five).
  for (std::size_t i = 0; i < std::min<std::size_t>(5, cands->size()); ++i)
    check_true_antipodal(r.s, (*cands)[i], proposer.settings.friction_coefficient);
  // Top-down by default: the best approach is within the tilt of -z.
  CHECK(cands->front().approach_world().dot(Eigen::Vector3d(0, 0, -1)) >=
        std::cos(proposer.settings.approach_tilt_rad) - 1e-9);
}

}  // namespace

TEST_CASE("antipodal proposer on a synthetic box: filter-clean, truly antipodal") {
  check_scene({"box", gvla::sim::shape_kind::box, {0.05, 0.06, 0.08}, {0.02, -0.03}, 0.3, {200, 40, 40}});
}

TEST_CASE("antipodal proposer on a synthetic cylinder: filter-clean, truly antipodal") {
  check_scene({"can", gvla::sim::shape_kind::cylinder, {0.06, 0.06, 0.10}, {-0.05, 0.04}, 0.0, {200, 200, 40}});
}

TEST_CASE("antipodal proposer on a flat wide box grasps across its short side") {
  const rendered r = render_one({"tray", gvla::sim::shape_kind::box, {0.04, 0.16, 0.06}, {0.0, 0.0}, -0.4, {1, 2, 3}});
  gvla::antipodal_proposer proposer;
  auto cands = proposer.propose(query_for(r));
  REQUIRE(cands.has_value());
  REQUIRE(!cands->empty());
  // The closing axis is across the 4 cm side (object x axis after the yaw), never the 16 cm one.
  const Eigen::Vector3d short_axis = r.s.T_world_object(0).linear().col(0);
  for (const auto& c : *cands) CHECK(std::abs(c.closing_world().dot(short_axis)) > std::cos(std::atan(0.4)));
  check_true_antipodal(r.s, cands->front(), 0.4);
}

TEST_CASE("antipodal proposer is deterministic for a seed and camera-view approach works") {
  const rendered r = render_one({"box", gvla::sim::shape_kind::box, {0.05, 0.06, 0.08}, {0.02, -0.03}, 0.3, {}});
  gvla::antipodal_proposer p;
  auto a = p.propose(query_for(r));
  auto b = p.propose(query_for(r));
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  REQUIRE(a->size() == b->size());
  for (std::size_t i = 0; i < a->size(); ++i) {
    CHECK((*a)[i].T_world_grasp.matrix() == (*b)[i].T_world_grasp.matrix());
    CHECK((*a)[i].width_m == (*b)[i].width_m);
    CHECK((*a)[i].score == (*b)[i].score);
  }
  // Fewer seeds: a subset of the work, still deterministic and valid.
  p.settings.seed_count = 40;
  p.settings.seed = 7;
  auto c = p.propose(query_for(r));
  auto d = p.propose(query_for(r));
  REQUIRE(c.has_value());
  REQUIRE(d.has_value());
  REQUIRE(c->size() == d->size());
  for (std::size_t i = 0; i < c->size(); ++i) CHECK((*c)[i].T_world_grasp.matrix() == (*d)[i].T_world_grasp.matrix());
  // Approach along the camera's optical axis instead of top-down.
  gvla::antipodal_proposer view;
  view.settings.up_world.reset();
  view.settings.approach_tilt_rad = 0.0;
  auto e = view.propose(query_for(r));
  REQUIRE(e.has_value());
  for (const auto& g : *e)
    CHECK(g.approach_world().dot(r.s.cam.T_world_camera.linear().col(2)) == doctest::Approx(1.0));
}

TEST_CASE("antipodal proposer: an object wider than the opening gives no candidates") {
  const rendered r = render_one({"crate", gvla::sim::shape_kind::box, {0.14, 0.14, 0.06}, {0.0, 0.0}, 0.0, {}});
  gvla::antipodal_proposer p;
  auto c = p.propose(query_for(r));
  REQUIRE(c.has_value());
  CHECK(c->empty());
}

TEST_CASE("antipodal proposer: bad settings and inputs are errors with specific codes") {
  const rendered r = render_one({"box", gvla::sim::shape_kind::box, {0.05, 0.06, 0.08}, {0.0, 0.0}, 0.0, {}});
  const gvla::grasp_query good = query_for(r);
  auto code = [&](const gvla::antipodal_proposer& p, const gvla::grasp_query& q) {
    auto res = p.propose(q);
    REQUIRE(!res.has_value());
    return res.error().code;
  };
  gvla::antipodal_proposer p;
  p.settings.friction_coefficient = 0.0;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.friction_coefficient = std::numeric_limits<double>::quiet_NaN();
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.normal_k = 2;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.seed_count = 0;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.max_candidates = 0;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.finger_clearance_m = -0.01;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.approach_tilt_rad = 2.0;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.up_world = Eigen::Vector3d::Zero();
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.settings.max_surface_variation = 0.0;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_settings);
  p = {};
  p.gripper.max_opening_m = -1.0;
  CHECK(code(p, good) == gvla::grasp_errc::invalid_gripper);

  const gvla::antipodal_proposer ok;
  gvla::grasp_query empty = good;
  empty.object_cloud_world = {};
  CHECK(code(ok, empty) == gvla::grasp_errc::empty_object);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<Eigen::Vector3f> junk{{nan, 0, 0}, {0, nan, 0}, {1, 2, 3}, {1, 2, 4}};
  gvla::grasp_query few = good;
  few.object_cloud_world = junk;
  CHECK(code(ok, few) == gvla::grasp_errc::empty_object);
  gvla::grasp_query bad_cam = good;
  bad_cam.cam.T_world_camera.translation().x() = std::numeric_limits<double>::infinity();
  CHECK(code(ok, bad_cam) == gvla::core_errc::invalid_argument);
  // Collinear object points: no normals, no candidates (not an error, not a crash).
  std::vector<Eigen::Vector3f> line;
  for (int i = 0; i < 50; ++i) line.emplace_back(0.001f * static_cast<float>(i), 0.0f, 0.05f);
  gvla::grasp_query q_line = good;
  q_line.object_cloud_world = line;
  auto l = ok.propose(q_line);
  REQUIRE(l.has_value());
  CHECK(l->empty());
}

TEST_CASE("antipodal_settings::validate: every field, and propose() returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::grasp_errc::invalid_settings;
  CHECK(gvla::antipodal_settings{}.validate());
  gvla::antipodal_settings s;
  std::string field;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  SUBCASE("seed: any value") {
    s.seed = 0xFFFFFFFFu;
    CHECK(s.validate());
  }
  SUBCASE("seed_count") {
    field = "antipodal_settings::seed_count";
    s.seed_count = 1000001;
    check_setting_error(s.validate(), bad, field);
    s.seed_count = 0;
  }
  SUBCASE("max_candidates") {
    field = "antipodal_settings::max_candidates";
    s.max_candidates = 0;
  }
  SUBCASE("friction_coefficient") {
    field = "antipodal_settings::friction_coefficient";
    s.friction_coefficient = 10.5;
    check_setting_error(s.validate(), bad, field);
    s.friction_coefficient = nan;
  }
  SUBCASE("normal_k") {
    field = "antipodal_settings::normal_k";
    s.normal_k = 1025;
    check_setting_error(s.validate(), bad, field);
    s.normal_k = 2;
  }
  SUBCASE("max_surface_variation") {
    field = "antipodal_settings::max_surface_variation";
    s.max_surface_variation = -0.1;
  }
  SUBCASE("min_contact_width_m") {
    field = "antipodal_settings::min_contact_width_m";
    s.min_contact_width_m = -0.001;
  }
  SUBCASE("finger_clearance_m") {
    field = "antipodal_settings::finger_clearance_m";
    s.finger_clearance_m = std::numeric_limits<double>::infinity();
  }
  SUBCASE("fingertip_below_contact_m") {
    field = "antipodal_settings::fingertip_below_contact_m";
    s.fingertip_below_contact_m = nan;
  }
  SUBCASE("floor_clearance_m") {
    field = "antipodal_settings::floor_clearance_m";
    s.floor_clearance_m = -1.0;
  }
  SUBCASE("approach_tilt_rad") {
    field = "antipodal_settings::approach_tilt_rad";
    s.approach_tilt_rad = -0.1;
    check_setting_error(s.validate(), bad, field);
    s.approach_tilt_rad = 1.5;
  }
  SUBCASE("up_world") {
    field = "antipodal_settings::up_world";
    s.up_world = Eigen::Vector3d(nan, 0, 1);
    check_setting_error(s.validate(), bad, field);
    s.up_world.reset();  // unset = the camera's view
    CHECK(s.validate());
    s.up_world = Eigen::Vector3d::Zero();
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    gvla::antipodal_proposer p;
    p.settings = s;
    check_setting_error(p.validate(), bad, field);
    const rendered r = render_one({"box", gvla::sim::shape_kind::box, {0.05, 0.06, 0.08}, {0.0, 0.0}, 0.0, {}});
    check_setting_error(p.propose(query_for(r)), bad, field);
  }
}
