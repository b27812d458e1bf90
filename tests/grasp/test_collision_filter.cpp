// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/collision_filter.hpp"

#include "grasp/grasp_test_util.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;
using gvla::test::make_candidate;

namespace {

using cloud = std::vector<Eigen::Vector3f>;
const double nan_d = std::numeric_limits<double>::quiet_NaN();
const float nan_f = std::numeric_limits<float>::quiet_NaN();

using gvla::test::dyadic_gripper;

// A reason per candidate by brute force.
std::vector<rejection_reason> oracle(const std::vector<grasp_candidate>& cs, const cloud& scene, const cloud& object,
                                     const parallel_jaw_gripper& g, std::size_t m, std::size_t mo) {
  std::vector<rejection_reason> r;
  for (const auto& c : cs) r.push_back(brute_force_reason(c, scene, object, g, m, mo));
  return r;
}

void check_same(const filter_result& got, const std::vector<rejection_reason>& want) {
  REQUIRE(got.reasons.size() == want.size());
  std::size_t diff = 0;
  for (std::size_t i = 0; i < want.size(); ++i)
    if (got.reasons[i] != want[i]) {
      if (diff < 5) INFO("candidate " << i << ": filter " << to_string(got.reasons[i]) << ", brute force " << to_string(want[i]));
      ++diff;
    }
  CHECK(diff == 0);
  rejection_counts counts;
  std::vector<std::uint32_t> accepted;
  for (std::size_t i = 0; i < want.size(); ++i) {
    counts.add(want[i]);
    if (want[i] == rejection_reason::none) accepted.push_back(static_cast<std::uint32_t>(i));
  }
  CHECK(got.counts == counts);
  CHECK(got.accepted == accepted);
}

}  // namespace

TEST_CASE("filter equals brute force on random clutter (thousands of candidates, fixed seed)") {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  const int candidates = 600;
#else
  const int candidates = 3000;
#endif
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  cloud scene, object;
  // Clutter: a plane, a few dense blobs and uniform noise.
  for (int i = 0; i < 3000; ++i) scene.emplace_back(float(u(rng)), float(u(rng)), -0.05f);
  for (int b = 0; b < 6; ++b) {
    const Eigen::Vector3d c(u(rng), u(rng), u(rng) * 0.3);
    std::normal_distribution<double> n(0.0, 0.02);
    for (int i = 0; i < 400; ++i) scene.push_back((c + Eigen::Vector3d(n(rng), n(rng), n(rng))).cast<float>());
  }
  for (int i = 0; i < 1000; ++i) scene.emplace_back(float(u(rng)), float(u(rng)), float(u(rng)));
  for (std::size_t i = 0; i < scene.size(); i += 3) object.push_back(scene[i]);

  std::vector<grasp_candidate> cs;
  std::uniform_real_distribution<double> uw(0.0, 0.08);
  // Fewer candidates under the sanitizers (the brute-force oracle is the slow part there).
  for (int k = 0; k < candidates; ++k) {
    // TCP near a random scene point so that many candidates touch something.
    const Eigen::Vector3d p = scene[std::uniform_int_distribution<std::size_t>(0, scene.size() - 1)(rng)].cast<double>();
    cs.push_back(make_candidate(test::random_rotation(rng), p + Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.3,
                                uw(rng)));
  }
  // The oracle depends on min_points and the corridor only: compute it once per pair and
  // compare every cell size against it.
  for (const std::size_t m : {std::size_t{1}, std::size_t{3}}) {
    for (const bool corridor : {true, false}) {
      grasp_filter<> f;
      f.settings.min_points = m;
      f.settings.min_object_points = m;
      if (!corridor) f.gripper.corridor_length_m = 0.0;
      const auto expected = oracle(cs, scene, object, f.gripper, m, m);
      for (const double cell : {0.0, 0.003, 0.02, 0.1}) {
        CAPTURE(cell);
        CAPTURE(m);
        CAPTURE(corridor);
        f.settings.cell_m = cell;
        f.use_simd = !f.use_simd;  // the portable and the vector kernels take turns
        CAPTURE(f.use_simd);
        auto r = f.filter(std::span<const grasp_candidate>(cs), scene, object);
        REQUIRE(r);
        check_same(*r, expected);
        CHECK(r->counts.finger > candidates / 30);
        CHECK(r->counts.palm > candidates / 300);
        CHECK(r->counts.empty > candidates / 30);
        CHECK(r->counts.accepted > candidates / 300);
        if (corridor) CHECK(r->counts.corridor > candidates / 300);
        else CHECK(r->counts.corridor == 0);
      }
    }
  }
}

TEST_CASE("filter equals brute force on the rendered benchmark scene") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(200, 150, 3));
  std::vector<std::uint8_t> labels;
  const cloud scene = test::world_cloud(s, &labels);
  cloud object;
  for (std::size_t i = 0; i < scene.size(); ++i)
    if (labels[i] == 1) object.push_back(scene[i]);
  REQUIRE(object.size() > 500);
  const auto cs = test::candidates_around_target(s, 2000, 7);
  grasp_filter<> f;
  const auto want = oracle(cs, scene, object, f.gripper, 1, 1);
  for (const bool simd : {true, false}) {
    CAPTURE(simd);
    f.use_simd = simd;
    auto r = f.filter(std::span<const grasp_candidate>(cs), scene, object);
    REQUIRE(r);
    check_same(*r, want);
    CHECK(r->counts.finger > 50);
    CHECK(r->counts.accepted > 20);
  }
}

TEST_CASE("points exactly on box faces follow the documented convention") {
  const parallel_jaw_gripper g = dyadic_gripper();
  const double w = 0.0625;
  // Two placements: at the origin, and translated by dyadic offsets (exact in float and double).
  for (const Eigen::Vector3d& t : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.5, 0.25, -0.125)}) {
    const grasp_candidate c = make_candidate(Eigen::Matrix3d::Identity(), t, w);
    const cloud object{(t + Eigen::Vector3d(0, 0, -0.03125)).cast<float>()};
    auto reason_for = [&](double x, double y, double z) {
      // The point once, and seven times (a run the vector kernels take four at a time);
      // the object likewise: the same reason from the portable and the vector kernels.
      const cloud one{(t + Eigen::Vector3d(x, y, z)).cast<float>()};
      const cloud seven(7, one[0]), objects(7, object[0]);
      const auto want = brute_force_reason(c, one, object, g);
      for (const bool simd : {false, true}) {
        CAPTURE(simd);
        grasp_filter<> f;
        f.gripper = g;
        f.use_simd = simd;
        auto r = f.filter(std::span<const grasp_candidate>(&c, 1), one, object);
        REQUIRE(r);
        CHECK(r->reasons[0] == want);
        auto r7 = f.filter(std::span<const grasp_candidate>(&c, 1), seven, objects);
        REQUIRE(r7);
        CHECK(r7->reasons[0] == want);
      }
      return want;
    };
    CHECK(reason_for(0.0390625, 0.0, -0.03125) == rejection_reason::finger);
    CHECK(reason_for(-0.0390625, 0.0, -0.03125) == rejection_reason::finger);
    CHECK(reason_for(0.03125, 0.0, -0.03125) == rejection_reason::none);     // inner face: open
    CHECK(reason_for(0.046875, 0.0, -0.03125) == rejection_reason::none);    // outer face: open
    CHECK(reason_for(0.0390625, 0.0, 0.0) == rejection_reason::none);        // fingertip face: open
    CHECK(reason_for(0.0390625, 0.015625, -0.03125) == rejection_reason::none);  // height face: open
    CHECK(reason_for(0.0390625, 0.0, -0.0625) == rejection_reason::palm);    // finger base = palm's closed face
    CHECK(reason_for(0.0, 0.0, -0.0625) == rejection_reason::palm);
    CHECK(reason_for(-0.046875, 0.0, -0.0664062) == rejection_reason::none);  // palm side: open
    CHECK(reason_for(0.0, 0.0, -0.0703125) == rejection_reason::corridor);   // palm back = corridor's closed face
    CHECK(reason_for(0.0, 0.0, -0.1015625) == rejection_reason::none);       // corridor back: open
    CHECK(reason_for(0.0, 0.0, -0.03125) == rejection_reason::none);         // between the fingers is free
  }
}

TEST_CASE("reasons, their order and the counts") {
  const parallel_jaw_gripper g;  // w = 0.04: fingers at |x| in (0.02, 0.03), z in (-0.06, 0)
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  // Candidates spaced 1 m apart along world x; the scene has a point in a chosen part of each.
  std::vector<grasp_candidate> cs;
  cloud scene, object;
  auto add = [&](Eigen::Vector3d scene_q, bool with_object) {
    const Eigen::Vector3d t(static_cast<double>(cs.size()), 0, 0);
    cs.push_back(make_candidate(I, t, 0.04));
    scene.push_back((t + scene_q).cast<float>());
    if (with_object) object.push_back((t + Eigen::Vector3d(0, 0, -0.03)).cast<float>());
  };
  add({0.025, 0, -0.03}, true);   // 0 finger (and palm below: finger wins)
  scene.push_back(Eigen::Vector3f(0.0f, 0.0f, -0.065f));
  add({0.0, 0, -0.065}, true);    // 1 palm
  add({0.0, 0, -0.085}, true);    // 2 corridor
  add({0.5, 0, 0.0}, false);      // 3 empty (nothing between the fingers)
  add({0.5, 0, 0.0}, true);       // 4 accepted
  add({0.5, 0, 0.0}, true);       // 5 obstacle (hook)
  add({0.5, 0, 0.0}, true);       // 6 invalid (width above the maximum)
  cs[6].width_m = 0.09;

  auto hook = [](const grasp_candidate& c) { return c.tcp_world().x() == 5.0; };
  grasp_filter<decltype(hook)> f{g, {}, hook};
  f.settings.on_invalid = invalid_candidate_policy::reject;
  auto r = f.filter(std::span<const grasp_candidate>(cs), scene, object);
  REQUIRE(r);
  const std::vector<rejection_reason> want{rejection_reason::finger,   rejection_reason::palm,
                                           rejection_reason::corridor, rejection_reason::empty,
                                           rejection_reason::none,     rejection_reason::obstacle,
                                           rejection_reason::invalid};
  CHECK(r->reasons == want);
  CHECK(r->accepted == std::vector<std::uint32_t>{4});
  CHECK(r->counts.accepted == 1);
  CHECK(r->counts.finger == 1);
  CHECK(r->counts.palm == 1);
  CHECK(r->counts.corridor == 1);
  CHECK(r->counts.empty == 1);
  CHECK(r->counts.obstacle == 1);
  CHECK(r->counts.invalid == 1);
  CHECK(r->counts.occluded == 0);
  CHECK(r->counts.total() == 7);
  CHECK(r->counts.summary() == "accepted 1, invalid 1, finger 1, palm 1, corridor 1, empty 1, occluded 0, obstacle 1");
  CHECK(r->occlusion.empty());

  // Default policy: the invalid candidate fails the call with its code and index.
  grasp_filter<decltype(hook)> strict{g, {}, hook};
  auto e = strict.filter(std::span<const grasp_candidate>(cs), scene, object);
  REQUIRE(!e);
  CHECK(e.error().code == grasp_errc::width_too_large);
  CHECK(e.error().index == std::optional<std::size_t>(6));

  // Without the empty-grasp rule, candidate 3 is accepted.
  grasp_filter<> no_empty;
  no_empty.settings.min_object_points = 0;
  auto r2 = no_empty.filter(std::span<const grasp_candidate>(cs.data(), 5), scene, cloud{});
  REQUIRE(r2);
  CHECK(r2->reasons[3] == rejection_reason::none);
}

TEST_CASE("min_points is per part") {
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const grasp_candidate c = make_candidate(I, Eigen::Vector3d::Zero(), 0.04);
  const cloud object{Eigen::Vector3f(0, 0, -0.03f)};
  const cloud two_fingers{Eigen::Vector3f(0.025f, 0, -0.03f), Eigen::Vector3f(-0.025f, 0, -0.02f),
                          Eigen::Vector3f(0.0f, 0, -0.065f)};
  grasp_filter<> f;
  f.settings.min_points = 2;
  CHECK(f.filter(std::span<const grasp_candidate>(&c, 1), two_fingers, object)->reasons[0] ==
        rejection_reason::finger);  // one point in each finger: the fingers count together
  f.settings.min_points = 3;
  CHECK(f.filter(std::span<const grasp_candidate>(&c, 1), two_fingers, object)->reasons[0] ==
        rejection_reason::none);  // 2 finger points + 1 palm point: no part holds 3
  f.settings.min_object_points = 2;
  CHECK(f.filter(std::span<const grasp_candidate>(&c, 1), two_fingers, object)->reasons[0] ==
        rejection_reason::empty);
}

TEST_CASE("bad inputs: each has its code or documented behaviour") {
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  const cloud scene{Eigen::Vector3f(1, 1, 1)};
  const cloud object{Eigen::Vector3f(0, 0, -0.03f)};
  auto code_of = [&](grasp_candidate c) {
    auto r = filter_grasps(std::span<const grasp_candidate>(&c, 1), scene, object);
    REQUIRE(!r);
    CHECK(r.error().index == std::optional<std::size_t>(0));
    return r.error().code;
  };
  grasp_candidate c = make_candidate(I, Eigen::Vector3d::Zero(), 0.04);
  grasp_candidate bad = c;
  bad.T_world_grasp.translation().y() = nan_d;
  CHECK(code_of(bad) == grasp_errc::non_finite_pose);
  bad = c;
  bad.T_world_grasp.linear()(0, 0) = nan_d;
  CHECK(code_of(bad) == grasp_errc::non_finite_pose);
  bad = c;
  bad.T_world_grasp.linear() *= 1.01;
  CHECK(code_of(bad) == grasp_errc::not_orthonormal);
  bad = c;
  bad.T_world_grasp.linear().col(0) *= -1.0;  // left-handed
  CHECK(code_of(bad) == grasp_errc::not_orthonormal);
  bad = c;
  bad.width_m = -0.01;
  CHECK(code_of(bad) == grasp_errc::negative_width);
  bad = c;
  bad.width_m = 0.081;
  CHECK(code_of(bad) == grasp_errc::width_too_large);
  bad = c;
  bad.score = nan_d;
  CHECK(code_of(bad) == grasp_errc::non_finite_score);

  const std::span<const grasp_candidate> one(&c, 1);
  CHECK(filter_grasps(one, cloud{}, object).error().code == grasp_errc::empty_scene);
  CHECK(filter_grasps(one, cloud{Eigen::Vector3f(nan_f, 0, 0)}, object).error().code == grasp_errc::empty_scene);
  CHECK(filter_grasps(one, scene, cloud{}).error().code == grasp_errc::empty_object);
  CHECK(filter_grasps(one, scene, cloud{Eigen::Vector3f(0, nan_f, 0)}).error().code == grasp_errc::empty_object);

  filter_settings s;
  s.min_points = 0;
  CHECK(filter_grasps(one, scene, object, {}, s).error().code == grasp_errc::invalid_settings);
  s = {};
  s.cell_m = nan_d;
  CHECK(filter_grasps(one, scene, object, {}, s).error().code == grasp_errc::invalid_settings);
  s = {};
  s.occlusion.policy = occlusion_policy::count_only;  // needs a depth image
  CHECK(filter_grasps(one, scene, object, {}, s).error().code == grasp_errc::invalid_settings);
  parallel_jaw_gripper g;
  g.finger_length_m = -1.0;
  CHECK(filter_grasps(one, scene, object, g).error().code == grasp_errc::invalid_gripper);

  // No candidates: an empty, successful result (the selection reports no_candidates).
  auto none = filter_grasps(std::span<const grasp_candidate>(), scene, object);
  REQUIRE(none);
  CHECK(none->reasons.empty());
  CHECK(none->counts.total() == 0);
}

TEST_CASE("non-finite scene and object points are skipped and counted, never inside") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  cloud scene, object;
  for (int i = 0; i < 2000; ++i) scene.emplace_back(float(u(rng)), float(u(rng)), float(u(rng)));
  for (int i = 0; i < 2000; i += 4) object.push_back(scene[static_cast<std::size_t>(i)]);
  std::vector<grasp_candidate> cs;
  for (int k = 0; k < 500; ++k)
    cs.push_back(make_candidate(test::random_rotation(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)), 0.04));
  auto clean = filter_grasps(std::span<const grasp_candidate>(cs), scene, object);
  REQUIRE(clean);
  cloud dirty_scene = scene, dirty_object = object;
  const float inf = std::numeric_limits<float>::infinity();
  dirty_scene.insert(dirty_scene.begin() + 10, Eigen::Vector3f(nan_f, 0, 0));
  dirty_scene.emplace_back(0.0f, inf, 0.0f);
  dirty_scene.emplace_back(0.0f, 0.0f, -inf);
  dirty_object.emplace_back(nan_f, nan_f, nan_f);
  auto dirty = filter_grasps(std::span<const grasp_candidate>(cs), dirty_scene, dirty_object);
  REQUIRE(dirty);
  CHECK(dirty->reasons == clean->reasons);
  CHECK(dirty->non_finite_scene_points == 3);
  CHECK(dirty->non_finite_object_points == 1);
  CHECK(clean->non_finite_scene_points == 0);
  for (std::size_t i = 0; i < cs.size(); ++i)
    CHECK(brute_force_reason(cs[i], dirty_scene, dirty_object, parallel_jaw_gripper{}) == clean->reasons[i]);
}

TEST_CASE("far outliers coarsen the grid instead of exploding it, answers unchanged") {
  cloud scene{Eigen::Vector3f(0.025f, 0, -0.03f), Eigen::Vector3f(1e6f, -1e6f, 1e6f), Eigen::Vector3f(-1e6f, 1e6f, -1e6f)};
  const cloud object{Eigen::Vector3f(0, 0, -0.03f)};
  const grasp_candidate c = make_candidate(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 0.04);
  auto r = filter_grasps(std::span<const grasp_candidate>(&c, 1), scene, object);
  REQUIRE(r);
  CHECK(r->reasons[0] == rejection_reason::finger);
}

TEST_CASE("other cloud types: point_cloud and Matrix3Xf give the same answer") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  point_cloud pc;
  Eigen::Matrix3Xf mat(3, 1500);
  for (int i = 0; i < 1500; ++i) {
    const Eigen::Vector3f p(float(u(rng)), float(u(rng)), float(u(rng)));
    pc.xyz.push_back(p);
    mat.col(i) = p;
  }
  std::vector<grasp_candidate> cs;
  for (int k = 0; k < 300; ++k)
    cs.push_back(make_candidate(test::random_rotation(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)), 0.03));
  auto a = filter_grasps(std::span<const grasp_candidate>(cs), pc, pc);
  auto b = filter_grasps(std::span<const grasp_candidate>(cs), mat, mat);
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->reasons == b->reasons);
  for (std::size_t i = 0; i < cs.size(); ++i) CHECK(a->reasons[i] == brute_force_reason(cs[i], pc, pc, parallel_jaw_gripper{}));
}

TEST_CASE("filter_settings::validate: every field, and both filter_grasps overloads return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = grasp_errc::invalid_settings;
  CHECK(filter_settings{}.validate());
  filter_settings s;
  std::string field;
  SUBCASE("min_points") {
    field = "filter_settings::min_points";
    s.min_points = 0;
  }
  SUBCASE("min_object_points: any value") {
    s.min_object_points = 0;
    CHECK(s.validate());
  }
  SUBCASE("on_invalid") {
    field = "filter_settings::on_invalid";
    s.on_invalid = static_cast<invalid_candidate_policy>(4);
  }
  SUBCASE("cell_m") {
    field = "filter_settings::cell_m";
    s.cell_m = -0.01;
  }
  SUBCASE("occlusion") {
    field = "filter_settings::occlusion: occlusion_settings::margin_m";
    s.occlusion.margin_m = -1.0;
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    const grasp_candidate c = make_candidate(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 0.04);
    const cloud scene{Eigen::Vector3f(1, 1, 1)};
    const cloud object{Eigen::Vector3f(0, 0, -0.03f)};
    const std::span<const grasp_candidate> one(&c, 1);
    check_setting_error(filter_grasps(one, scene, object, {}, s), bad, field);
    grasp_filter<> f;
    f.settings = s;
    check_setting_error(f.filter(one, scene, object), bad, field);
  }
}
