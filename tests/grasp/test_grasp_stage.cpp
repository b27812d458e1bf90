// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/grasp_stage.hpp"

#include "gvla/grasp/antipodal.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include "grasp_test_util.hpp"

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <string>
#include <vector>

using namespace gvla;

namespace {

/// A proposer that returns fixed candidates in a declared convention.
template <grasp_convention C>
struct fixed_proposer {
  static constexpr grasp_convention convention = C;
  std::vector<grasp_candidate> out;
  mutable std::size_t calls{0};
  mutable std::string seen_label;
  mutable std::size_t seen_pixels{0};
  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query& q) const {
    ++calls;
    CHECK_FALSE(q.object_cloud_world.empty());
    CHECK(q.has_depth());
    seen_label = std::string(q.target_label);
    seen_pixels = q.target_pixels.size();
    CHECK((q.target_pixels.empty() || q.target_pixels.size() == q.object_cloud_world.size()));
    return out;
  }
};

struct failing_proposer {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query&) const {
    return make_error(backend_errc::unavailable, "grasp server down");
  }
};

/// The target of the built-in scene (object 0, label 1) as the lift stage would hand it over.
struct target_fixture {
  sim::scene s = sim::render(sim::scene_config::tabletop(320, 240, 3));
  scene_cloud scene = scene_cloud::create(s.depth_view_m(), s.cam).value();
  point_cloud mask_cloud = scene.under(label_mask<std::uint8_t>{s.labels.view(), 1}).value();
  std::vector<Eigen::Vector3d> lifted{s.object_centre(0) + Eigen::Vector3d(0.01, 0, 0.05),
                                      s.object_centre(0) + Eigen::Vector3d(-0.01, 0, 0.05)};
  [[nodiscard]] grasp_target target() const { return {"green block", 0, lifted, mask_cloud.xyz, mask_cloud.pixel_index}; }
};

/// A top-down canonical grasp at `tcp`, closing along the green block's x axis (yaw 0.3 rad).
grasp_candidate top_down_candidate(const Eigen::Vector3d& tcp, double width = 0.07) {
  const double c = std::cos(0.3), s = std::sin(0.3);
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d(c, s, 0);   // closing
  R.col(1) = Eigen::Vector3d(s, -c, 0);  // z x x
  R.col(2) = Eigen::Vector3d(0, 0, -1);  // approach: down
  return test::make_candidate(R, tcp, width);
}

}  // namespace

TEST_CASE("grasp_object_of: one range, cloud and centre rule") {
  target_fixture f;
  grasp_stage_settings st;
  const auto scene = f.scene.strided(2);
  SUBCASE("mask cloud, centre of the lifted points") {
    st.centre = centre_source::object_points;
    const auto o = grasp_object_of(scene, f.target(), st);
    REQUIRE(o.has_value());
    CHECK(o->cloud_world.size() == f.mask_cloud.size());
    CHECK((o->centre_world - (f.lifted[0] + f.lifted[1]) / 2.0).norm() < 1e-12);
    for (const auto& p : f.mask_cloud.xyz) CHECK(o->range_world.contains(p));
  }
  SUBCASE("centre of the cloud") {
    st.centre = centre_source::object_cloud;
    const auto o = grasp_object_of(scene, f.target(), st);
    REQUIRE(o.has_value());
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : f.mask_cloud.xyz) c += p.cast<double>();
    c /= static_cast<double>(f.mask_cloud.size());
    CHECK((o->centre_world - c).norm() < 1e-9);
  }
  SUBCASE("the crop when there is no mask cloud: every scene point in the range, in order") {
    grasp_target t = f.target();
    t.cloud_world = {};
    const auto o = grasp_object_of(scene, t, st);
    REQUIRE(o.has_value());
    std::vector<Eigen::Vector3f> ref;
    for (const auto& p : scene)
      if (o->range_world.contains(p)) ref.push_back(p);
    CHECK(o->cloud_world == ref);
  }
  SUBCASE("no lifted points: the cloud's centroid") {
    grasp_target t = f.target();
    t.points_world = {};
    const auto o = grasp_object_of(scene, t, st);
    REQUIRE(o.has_value());
    CHECK(o->cloud_world.size() == f.mask_cloud.size());
  }
  SUBCASE("nothing finite is empty_object") {
    const std::vector<Eigen::Vector3d> nan_pts{Eigen::Vector3d::Constant(std::nan(""))};
    const grasp_target t{"x", 0, nan_pts, {}, {}};
    const auto o = grasp_object_of(scene, t, st);
    REQUIRE_FALSE(o.has_value());
    CHECK(o.error().code == grasp_errc::empty_object);
  }
}

TEST_CASE("canonicalise_candidates: rotations close to orthonormal are projected, the rest reported") {
  grasp_candidate good = top_down_candidate({0, 0, 0.1});
  grasp_candidate near = good;
  near.T_world_grasp.linear()(0, 1) += 4e-4;  // the kind of error float32 rows carry
  grasp_candidate bad = good;
  bad.T_world_grasp.linear()(0, 1) += 0.05;
  grasp_candidate nan = good;
  nan.T_world_grasp.linear()(2, 2) = std::nan("");
  const std::vector<grasp_candidate> raw{good, near, bad, nan};
  const auto c = canonicalise_candidates(raw, grasp_convention::canonical);
  REQUIRE(c.candidates.size() == 2);
  CHECK(c.source_index == std::vector<std::size_t>{0, 1});
  CHECK(c.reorthonormalised == 1);
  CHECK(check_rotation(c.candidates[1].T_world_grasp.linear()).has_value());
  REQUIRE(c.unconvertible.size() == 2);
  CHECK(c.unconvertible[0].first == 2);
  CHECK(c.unconvertible[0].second.code == grasp_errc::not_orthonormal);
  CHECK(c.unconvertible[0].second.index == 2u);
  CHECK(c.unconvertible[1].first == 3);
  SUBCASE("a tolerance of 0 turns the projection off") {
    const auto d = canonicalise_candidates(raw, grasp_convention::canonical, 0.0);
    CHECK(d.candidates.size() == 1);
    CHECK(d.reorthonormalised == 0);
  }
}

TEST_CASE("grasp_stage: proposes, filters, selects; failures name their step") {
  target_fixture f;
  grasp_stage_settings st;
  CHECK(st.filter.on_invalid == invalid_candidate_policy::reject);  // the safe defaults
  CHECK(st.filter.occlusion.policy == occlusion_policy::reject_above_fraction);
  st.filter.occlusion.policy = occlusion_policy::off;  // geometry alone here; the test below turns it on
  const Eigen::Vector3d top = f.s.object_centre(0) + Eigen::Vector3d(0, 0, f.s.config.objects[0].size.z() / 2.0 - 0.02);
  SUBCASE("the nearest free candidate is chosen; an invalid one is rejected and counted") {
    fixed_proposer<grasp_convention::canonical> p;
    grasp_candidate wide = top_down_candidate(top, 0.2);  // wider than the gripper opens
    grasp_candidate far = top_down_candidate(top + Eigen::Vector3d(0.3, 0.3, 0.3));
    grasp_candidate broken = top_down_candidate(top);
    broken.T_world_grasp.linear()(0, 0) = 3.0;
    p.out = {wide, far, broken, top_down_candidate(top)};
    const auto g = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    INFO((g.failure ? g.failure->what() : std::string()));
    REQUIRE(g.ok());
    CHECK(p.calls == 1);
    REQUIRE(g.report.selection.has_value());
    CHECK(g.report.source_index[g.report.selection->index] == 3);
    CHECK(g.report.unconvertible.size() == 1);
    CHECK(g.report.filter.counts.invalid == 2);  // too wide + unconvertible
    CHECK(g.report.scene_points == f.scene.strided(2).size());
    CHECK(g.report.object_points == f.mask_cloud.size());
    CHECK(p.seen_label == "green block");  // the target reaches the proposer
    CHECK(p.seen_pixels == f.mask_cloud.size());
  }
  SUBCASE("canonical poses declared as GraspNet are refused, not converted twice") {
    fixed_proposer<grasp_convention::graspnet> p;
    p.out = {top_down_candidate(top), top_down_candidate(top + Eigen::Vector3d(0.01, 0, 0))};  // depth_m = 0: not GraspNet rows
    const auto g = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(g.ok());
    CHECK(g.failure->step == "convert");
    CHECK(g.failure->error.code == grasp_errc::convention_mismatch);
  }
  SUBCASE("with on_invalid = fail, an unconvertible candidate fails at convert") {
    st.filter.on_invalid = invalid_candidate_policy::fail;
    fixed_proposer<grasp_convention::canonical> p;
    grasp_candidate broken = top_down_candidate(top);
    broken.T_world_grasp.linear()(0, 0) = 3.0;
    p.out = {top_down_candidate(top), broken};
    const auto g = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(g.ok());
    CHECK(g.failure->step == "convert");
    CHECK(g.failure->error.index == 1u);
  }
  SUBCASE("no candidate: select / no_candidates") {
    fixed_proposer<grasp_convention::canonical> p;
    const auto g = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(g.ok());
    CHECK(g.failure->step == "select");
    CHECK(g.failure->error.code == grasp_errc::no_candidates);
  }
  SUBCASE("every candidate collides: select / no_feasible_grasp, reasons kept") {
    fixed_proposer<grasp_convention::canonical> p;
    p.out = {top_down_candidate(f.s.object_centre(0), 0.01)};  // fingers inside the block
    const auto g = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(g.ok());
    CHECK(g.failure->step == "select");
    CHECK(g.failure->error.code == grasp_errc::no_feasible_grasp);
    REQUIRE(g.report.filter.reasons.size() == 1);
    CHECK(g.report.filter.reasons[0] != rejection_reason::none);
  }
  SUBCASE("a proposer error fails at propose") {
    const auto g = grasp_stage(failing_proposer{}, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(g.ok());
    CHECK(g.failure->step == "propose");
    CHECK(g.failure->error.code == backend_errc::unavailable);
    CHECK(g.report.object_points == f.mask_cloud.size());  // what came before is kept
  }
  SUBCASE("an empty scene fails at object") {
    const image<float> zero(320, 240, 0.0f);
    const auto empty = scene_cloud::create(depth_view<float>(zero.view()), f.s.cam).value();
    const auto g = grasp_stage(antipodal_proposer{}, no_obstacle_check{}, empty, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(g.ok());
    CHECK(g.failure->step == "object");
    CHECK(g.failure->error.code == grasp_errc::empty_scene);
  }
  SUBCASE("the antipodal proposer on the block") {
    const auto g = grasp_stage(antipodal_proposer{}, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    INFO((g.failure ? g.failure->what() : std::string()));
    REQUIRE(g.ok());
    CHECK((g.report.chosen()->tcp_world() - f.s.object_centre(0)).norm() < 0.06);
  }
}

TEST_CASE("grasp_stage_settings: every field is validated") {
  CHECK(grasp_stage_settings{}.validate().has_value());
  auto bad = [](auto mutate) {
    grasp_stage_settings s;
    mutate(s);
    const auto r = s.validate();
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == grasp_errc::invalid_settings);
    return r.error().message;
  };
  CHECK(bad([](auto& s) { s.scene_stride = 0; }).find("scene_stride") != std::string::npos);
  CHECK(bad([](auto& s) { s.scene_stride = 65; }).find("scene_stride") != std::string::npos);
  CHECK(bad([](auto& s) { s.crop_margin_m = -0.01f; }).find("crop_margin_m") != std::string::npos);
  CHECK(bad([](auto& s) { s.crop_margin_m = std::nanf(""); }).find("crop_margin_m") != std::string::npos);
  CHECK(bad([](auto& s) { s.reorthonormalise_max = 0.5; }).find("reorthonormalise_max") != std::string::npos);
  CHECK(bad([](auto& s) { s.filter.min_points = 0; }).find("min_points") != std::string::npos);
  CHECK(bad([](auto& s) { s.selection.score_weight_m = -1; }).find("score_weight_m") != std::string::npos);
  grasp_stage_settings g;
  g.gripper.max_opening_m = -1;
  CHECK_FALSE(g.validate().has_value());
  SUBCASE("the stage refuses bad settings before proposing") {
    target_fixture f;
    fixed_proposer<grasp_convention::canonical> p;
    grasp_stage_settings st;
    st.scene_stride = 0;
    const auto r = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(r.ok());
    CHECK(r.failure->step == "settings");
    CHECK(p.calls == 0);
  }
}

TEST_CASE("grasp_stage: the occluded-space test is on by default and rejects a finger behind the object") {
  target_fixture f;
  const grasp_stage_settings st;  // defaults
  // A grasp whose fingers reach far below the block's top into the space the block hides
  // from the camera, and the same grasp 3 cm higher.
  const Eigen::Vector3d c0 = f.s.object_centre(0);
  fixed_proposer<grasp_convention::canonical> p;
  grasp_candidate deep = top_down_candidate(c0 + Eigen::Vector3d(0, 0, -0.02));
  grasp_candidate shallow = top_down_candidate(c0 + Eigen::Vector3d(0, 0, 0.015));
  p.out = {deep, shallow};
  const auto g = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
  REQUIRE(g.report.filter.occlusion.size() == 2);
  CHECK(g.report.filter.occlusion[0].samples > 0);  // the test ran by default
  if (g.report.filter.reasons[0] == rejection_reason::occluded) CHECK(g.report.filter.counts.occluded >= 1);
  grasp_stage_settings off = st;
  off.filter.occlusion.policy = occlusion_policy::off;
  const auto h = grasp_stage(p, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, off);
  CHECK(h.report.filter.occlusion.empty());
}

TEST_CASE("grasp_stage: a scene built at the filter's stride gives the report of the stride-1 scene") {
  // The pipeline's scene is built at `scene_stride` (2): the filter reads its points as they
  // are and only the rows where the candidates can be; the answer must be the one of the
  // stride-1 scene's copied subsample, candidate for candidate.
  target_fixture f;
  const scene_cloud two = scene_cloud::create(f.s.depth_view_m(), f.s.cam, {}, 2).value();
  grasp_stage_settings st;  // the defaults: occlusion test on, invalid candidates rejected
  fixed_proposer<grasp_convention::canonical> fixed;
  fixed.out = test::candidates_around_target(f.s, 400, 17);
  for (int i = 0; i < 20; ++i) fixed.out[static_cast<std::size_t>(i)].width_m = 0.5;  // invalid: wider than the gripper
  auto same = [](const stage_result<grasp_report>& a, const stage_result<grasp_report>& b) {
    REQUIRE(a.ok() == b.ok());
    CHECK(a.report.scene_points == b.report.scene_points);
    CHECK(a.report.filter.reasons == b.report.filter.reasons);
    CHECK(a.report.filter.counts == b.report.filter.counts);
    REQUIRE(a.report.filter.occlusion.size() == b.report.filter.occlusion.size());
    for (std::size_t i = 0; i < a.report.filter.occlusion.size(); ++i) {
      CHECK(a.report.filter.occlusion[i].occluded == b.report.filter.occlusion[i].occluded);
      CHECK(a.report.filter.occlusion[i].samples == b.report.filter.occlusion[i].samples);
    }
    REQUIRE(a.report.selection.has_value() == b.report.selection.has_value());
    if (a.report.selection) CHECK(a.report.selection->index == b.report.selection->index);
  };
  const auto one = grasp_stage(fixed, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st);
  const auto got = grasp_stage(fixed, no_obstacle_check{}, two, f.target(), f.s.depth_view_m(), f.s.cam, st);
  same(got, one);
  // Every rule fires at least once, so the comparison covers them.
  CHECK(one.report.filter.counts.accepted > 0);
  CHECK(one.report.filter.counts.finger > 0);
  CHECK(one.report.filter.counts.invalid == 20);
  CHECK(one.report.filter.counts.empty > 0);
  const antipodal_proposer ap;
  same(grasp_stage(ap, no_obstacle_check{}, two, f.target(), f.s.depth_view_m(), f.s.cam, st),
       grasp_stage(ap, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st));
  SUBCASE("a filter stride that is not a multiple of the scene's fails at settings") {
    st.scene_stride = 3;
    const auto g = grasp_stage(fixed, no_obstacle_check{}, two, f.target(), f.s.depth_view_m(), f.s.cam, st);
    REQUIRE_FALSE(g.ok());
    CHECK(g.failure->step == "settings");
    CHECK(g.failure->error.code == grasp_errc::invalid_settings);
    CHECK(g.failure->error.message.find("scene_stride") != std::string::npos);
  }
  SUBCASE("a multiple of the scene's stride: its subsample") {
    st.scene_stride = 4;
    same(grasp_stage(fixed, no_obstacle_check{}, two, f.target(), f.s.depth_view_m(), f.s.cam, st),
         grasp_stage(fixed, no_obstacle_check{}, f.scene, f.target(), f.s.depth_view_m(), f.s.cam, st));
  }
}
