// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/lift.hpp"
#include "gvla/sim/synthetic_scene.hpp"
#include "test_util.hpp"

#include <ostream>

#include <doctest/doctest.h>

#include <cstdint>
#include <vector>

namespace {

constexpr int W = 40, H = 30;

/// A fronto-parallel plane at z = 1 m with a 9 x 9 hole (value 0) around pixel (30, 20).
struct plane_frame {
  gvla::image<float> depth{W, H, 1.0f};
  gvla::camera cam;
  plane_frame() {
    for (int y = 16; y <= 24; ++y)
      for (int x = 26; x <= 34; ++x) depth(x, y) = 0.0f;
    cam.intrinsics = gvla::pinhole::create(100.0, 100.0, (W - 1) / 2.0, (H - 1) / 2.0, W, H).value();
    cam.T_world_camera = Eigen::Isometry3d::Identity();
    cam.T_world_camera.translation() = Eigen::Vector3d(1.0, 2.0, 3.0);
  }
  [[nodiscard]] gvla::depth_view<float> view() const { return gvla::depth_view<float>(depth.view()); }
  [[nodiscard]] Eigen::Vector3d camera_point(const Eigen::Vector2d& uv) const {
    return {(uv.x() - cam.intrinsics.cx) / 100.0, (uv.y() - cam.intrinsics.cy) / 100.0, 1.0};
  }
};

gvla::asm_answer parse(const std::string& s) {
  auto r = gvla::parse_asm_answer(s);
  REQUIRE_MESSAGE(r.has_value(), (r ? std::string() : r.error().what()));
  return *r;
}

Eigen::Vector2d centre_n(int x, int y) { return gvla::pixel_to_normalized(Eigen::Vector2d(x, y), W, H); }

std::string point_text(int x, int y) {
  const Eigen::Vector2d n = centre_n(x, y);
  char buf[64];
  std::snprintf(buf, sizeof buf, "(%.17g, %.17g)", n.x(), n.y());
  return buf;
}

}  // namespace

TEST_CASE("lift_answer: normalised points to camera and world points, exactly") {
  const plane_frame f;
  const auto a = parse("<ans>[[cube," + point_text(5, 5) + "," + point_text(10, 8) + "," + point_text(0, 29) +
                       "],[mat," + point_text(20, 3) + "," + point_text(21, 3) + "," + point_text(22, 4) + "]]</ans>");
  auto r = gvla::lift_answer(f.view(), f.cam, a);
  REQUIRE(r);
  REQUIRE(r->objects.size() == 2);
  CHECK(r->drops.empty());
  const auto& cube = r->objects[0];
  CHECK(cube.label == "cube");
  CHECK(cube.role == gvla::object_role::target);
  CHECK(r->objects[1].role == gvla::object_role::other);
  REQUIRE(cube.points_px.size() == 3);
  REQUIRE(cube.points_camera.size() == 3);
  REQUIRE(cube.points_world.size() == 3);
  const std::vector<Eigen::Vector2d> px = {{5, 5}, {10, 8}, {0, 29}};
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK((cube.points_px[i] - px[i]).norm() < 1e-9);
    CHECK((cube.points_camera[i] - f.camera_point(px[i])).norm() < 1e-9);
    CHECK((cube.points_world[i] - (f.camera_point(px[i]) + Eigen::Vector3d(1, 2, 3))).norm() < 1e-9);
  }
}

TEST_CASE("lift_answer: points without valid depth are dropped and reported") {
  const plane_frame f;
  const auto a = parse("<ans>[[cube," + point_text(5, 5) + "," + point_text(30, 20) + "," + point_text(6, 5) + "," +
                       point_text(7, 5) + "]]</ans>");
  auto r = gvla::lift_answer(f.view(), f.cam, a);
  REQUIRE(r);
  REQUIRE(r->objects[0].points_world.size() == 3);
  REQUIRE(r->drops.size() == 1);
  CHECK(r->drops[0].object == 0);
  CHECK(r->drops[0].point == 1);
  CHECK((r->drops[0].px - Eigen::Vector2d(30, 20)).norm() < 1e-9);
  CHECK(r->drops[0].code == gvla::core_errc::no_valid_depth);
  CHECK((r->objects[0].points_px[1] - Eigen::Vector2d(6, 5)).norm() < 1e-9);
}

TEST_CASE("lift_answer: an object with fewer than the minimum points is an error") {
  const plane_frame f;
  const auto a = parse("<ans>[[mat," + point_text(1, 1) + "," + point_text(2, 2) + "," + point_text(3, 3) +
                       "],[cube," + point_text(5, 5) + "," + point_text(30, 20) + "," + point_text(6, 5) + "]]</ans>");
  auto r = gvla::lift_answer(f.view(), f.cam, a);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::perception_errc::too_few_points);
  CHECK(r.error().index == 1u);
  gvla::lift_options two;
  two.min_points = 2;
  two.roles = {gvla::object_role::other, gvla::object_role::target};
  auto ok = gvla::lift_answer(f.view(), f.cam, a, two);
  REQUIRE(ok);
  CHECK(ok->objects[0].role == gvla::object_role::other);
  CHECK(ok->objects[1].role == gvla::object_role::target);
  CHECK(ok->drops.size() == 1);
}

TEST_CASE("lift_answer: a depth image that does not match the intrinsics is an error") {
  const plane_frame f;
  gvla::camera wrong = f.cam;
  wrong.intrinsics.width = W + 2;
  const auto a = parse("<ans>[[cube," + point_text(5, 5) + "]]</ans>");
  auto r = gvla::lift_answer(f.view(), wrong, a);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::core_errc::shape_mismatch);
  CHECK(r.error().index == 0u);
}

TEST_CASE("lift_segments: mask pixels with valid depth, lifted") {
  const plane_frame f;
  gvla::object_mask s;
  s.label = "cube";
  s.role = gvla::object_role::obstacle;
  s.score = 0.75;
  s.mask = gvla::image<std::uint8_t>(W, H, 0);
  for (int y = 2; y < 12; ++y)
    for (int x = 3; x < 15; ++x) s.mask(x, y) = 1;
  std::vector<gvla::object_mask> segs = {s};
  auto r = gvla::lift_segments(f.view(), f.cam, std::span<const gvla::object_mask>(segs));
  REQUIRE(r);
  REQUIRE(r->objects.size() == 1);
  const auto& o = r->objects[0];
  CHECK(o.label == "cube");
  CHECK(o.role == gvla::object_role::obstacle);
  CHECK(o.score == 0.75);
  REQUIRE(o.points_px.size() == 3);
  for (std::size_t i = 0; i < 3; ++i) {
    const auto& p = o.points_px[i];
    CHECK(s.mask(static_cast<int>(p.x()), static_cast<int>(p.y())) != 0);
    CHECK((o.points_camera[i] - f.camera_point(p)).norm() < 1e-9);
    CHECK((o.points_world[i] - o.points_camera[i] - Eigen::Vector3d(1, 2, 3)).norm() < 1e-9);
  }
  // Well spread: no two points closer than 3 px.
  CHECK((o.points_px[0] - o.points_px[1]).norm() > 3.0);
  CHECK((o.points_px[1] - o.points_px[2]).norm() > 3.0);
  CHECK((o.points_px[0] - o.points_px[2]).norm() > 3.0);
}

TEST_CASE("lift_segments: bad masks are errors with the segment's index") {
  const plane_frame f;
  gvla::object_mask ok;
  ok.label = "a";
  ok.mask = gvla::image<std::uint8_t>(W, H, 1);
  gvla::object_mask small = ok;
  small.mask = gvla::image<std::uint8_t>(W - 1, H, 1);
  gvla::object_mask hole = ok;
  hole.mask = gvla::image<std::uint8_t>(W, H, 0);
  for (int y = 18; y <= 22; ++y)
    for (int x = 28; x <= 32; ++x) hole.mask(x, y) = 1;  // entirely inside the depth hole
  gvla::object_mask empty = ok;
  empty.mask = gvla::image<std::uint8_t>(W, H, 0);
  {
    std::vector<gvla::object_mask> segs = {ok, small};
    auto r = gvla::lift_segments(f.view(), f.cam, std::span<const gvla::object_mask>(segs));
    REQUIRE_FALSE(r);
    CHECK(r.error().code == gvla::core_errc::shape_mismatch);
    CHECK(r.error().index == 1u);
  }
  {
    std::vector<gvla::object_mask> segs = {hole};
    auto r = gvla::lift_segments(f.view(), f.cam, std::span<const gvla::object_mask>(segs));
    REQUIRE_FALSE(r);
    CHECK(r.error().code == gvla::perception_errc::too_few_points);
    CHECK(r.error().index == 0u);
  }
  {
    std::vector<gvla::object_mask> segs = {ok, ok, empty};
    auto r = gvla::lift_segments(f.view(), f.cam, std::span<const gvla::object_mask>(segs));
    REQUIRE_FALSE(r);
    CHECK(r.error().code == gvla::perception_errc::empty_mask);
    CHECK(r.error().index == 2u);
  }
}

TEST_CASE("any_set agrees with count_set for a single set pixel anywhere, and for an empty mask") {
  // 67 x 5: not a multiple of the 64-byte step, so the tail loop is exercised too.
  gvla::image<std::uint8_t> m(67, 5, 0);
  CHECK_FALSE(gvla::any_set(m));
  CHECK_FALSE(gvla::any_set(gvla::image<std::uint8_t>(0, 0, 0)));
  for (int i = 0; i < 67 * 5; ++i) {
    m.storage()[static_cast<std::size_t>(i)] = 1;
    CHECK(gvla::any_set(m) == (gvla::count_set(m) != 0));
    m.storage()[static_cast<std::size_t>(i)] = 0;
  }
  // 203 x 41: larger than the first pass's step (one 64-byte block in eight), every position.
  gvla::image<std::uint8_t> big(203, 41, 0);
  CHECK_FALSE(gvla::any_set(big));
  bool all = true;
  for (std::size_t i = 0; i < big.storage().size(); ++i) {
    big.storage()[i] = 9;
    all = all && gvla::any_set(big);
    big.storage()[i] = 0;
  }
  CHECK(all);
}

TEST_CASE("lift_segments on the synthetic tabletop: points lie on the labelled object") {
  const gvla::sim::scene s = gvla::sim::render(gvla::sim::scene_config::tabletop(160, 120));
  REQUIRE(!s.config.objects.empty());
  std::vector<gvla::object_mask> segs;
  for (std::size_t i = 0; i < s.config.objects.size(); ++i) {
    gvla::object_mask g;
    g.label = s.config.objects[i].label;
    g.mask = gvla::image<std::uint8_t>(160, 120, 0);
    std::size_t n = 0;
    for (int y = 0; y < 120; ++y)
      for (int x = 0; x < 160; ++x)
        if (s.labels(x, y) == i + 1) {
          g.mask(x, y) = 1;
          ++n;
        }
    if (n >= 30) segs.push_back(std::move(g));
  }
  REQUIRE(!segs.empty());
  gvla::lift_options opt;
  opt.sampling.k = 4;
  auto r = gvla::lift_segments(s.depth_view_m(), s.cam, std::span<const gvla::object_mask>(segs), opt);
  REQUIRE_MESSAGE(r.has_value(), (r ? std::string() : r.error().what()));
  for (std::size_t i = 0; i < r->objects.size(); ++i) {
    std::size_t obj = 0;
    while (s.config.objects[obj].label != r->objects[i].label) ++obj;
    CHECK(r->objects[i].points_world.size() == 4);
    for (const auto& p : r->objects[i].points_world) CHECK(s.distance_to_object(obj, p) < 0.01);
  }
}

TEST_CASE("lift_options::validate: every field, and the three lifts return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::perception_errc::invalid_settings;
  CHECK(gvla::lift_options{}.validate());
  gvla::lift_options o;
  std::string field;
  SUBCASE("sampling") {
    field = "lift_options::sampling: mask_sampling_options::k";
    o.sampling.k = 0;
  }
  SUBCASE("lookup") {
    field = "lift_options::lookup: lookup_options::radius";
    o.lookup.radius = -1;
  }
  SUBCASE("min_points") {
    field = "lift_options::min_points";
    o.min_points = 0;
  }
  SUBCASE("roles") {
    field = "lift_options::roles[1]";
    o.roles = {gvla::object_role::obstacle, static_cast<gvla::object_role>(7)};
  }
  check_setting_error(o.validate(), bad, field);
  const plane_frame f;
  const std::vector<Eigen::Vector2d> px{{5, 5}, {6, 6}, {7, 7}};
  std::vector<gvla::lift_drop> drops;
  check_setting_error(gvla::lift_pixels(f.view(), f.cam, "cube", gvla::object_role::target, 1.0, px, o, drops), bad,
                      field);
  gvla::object_mask seg;
  seg.label = "cube";
  seg.mask = gvla::image<std::uint8_t>(W, H, 1);
  const std::vector<gvla::object_mask> segs{seg};
  check_setting_error(gvla::lift_segments(f.view(), f.cam, std::span<const gvla::object_mask>(segs), o), bad, field);
  const auto answer = parse("<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>");
  check_setting_error(gvla::lift_answer(f.view(), f.cam, answer, o), bad, field);
}
