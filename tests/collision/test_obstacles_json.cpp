// SPDX-License-Identifier: Apache-2.0
#include "gvla/collision/obstacles_json.hpp"

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <optional>
#include <string>

namespace obstacles_json_test {

const std::string kIdentity = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
const std::string kBox = "{\"T_world_box\": " + kIdentity + ", \"half_extents\": [0.1, 0.2, 0.3]}";
const std::string kCylinder = "{\"T_world_cylinder\": " + kIdentity + ", \"radius\": 0.05, \"half_height\": 0.1}";

template <class Code>
void expect_bad(const std::string& text, Code code, std::optional<std::size_t> index = std::nullopt) {
  CAPTURE(text);
  auto r = gvla::read_obstacle_set(text);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::make_error_code(code));
  CHECK_FALSE(r.error().message.empty());
  if (index) CHECK(r.error().index == index);
}

}  // namespace obstacles_json_test

TEST_CASE("parse_obstacles_json: boxes and cylinders in file order, names") {
  using namespace obstacles_json_test;
  const std::string text = "{\"boxes\": [" + kBox + ", {\"T_world_box\": [[0,-1,0,0.5],[1,0,0,0],[0,0,1,0],[0,0,0,1]], "
                           "\"half_extents\": [1, 1, 1], \"name\": \"shelf\"}], \"cylinders\": [" + kCylinder + "]}";
  auto f = gvla::parse_obstacles_json(text);
  REQUIRE(f);
  REQUIRE(f->boxes.size() == 2);
  REQUIRE(f->cylinders.size() == 1);
  CHECK(f->boxes[0].half_extents.isApprox(Eigen::Vector3d(0.1, 0.2, 0.3)));
  CHECK(f->boxes[1].name == "shelf");
  CHECK(f->boxes[1].T_world_box.translation().isApprox(Eigen::Vector3d(0.5, 0, 0)));
  CHECK(f->cylinders[0].radius_m == 0.05);
  CHECK(f->cylinders[0].half_height_m == 0.1);
  auto set = gvla::make_obstacle_set(*f);
  REQUIRE(set);
  CHECK(set->size() == 3);
  // The box at the origin is found by a query there; nothing is found far away.
  auto hit = set->first_hit(gvla::world_box{Eigen::Isometry3d::Identity(), Eigen::Vector3d(0.01, 0.01, 0.01)});
  REQUIRE(hit);
  CHECK(hit->has_value());
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(10, 10, 10);
  auto miss = set->first_hit(gvla::world_box{far, Eigen::Vector3d(0.01, 0.01, 0.01)});
  REQUIRE(miss);
  CHECK_FALSE(miss->has_value());
  // Empty lists are an empty set, on purpose.
  for (const char* empty : {R"({"boxes": []})", R"({"cylinders": []})", R"({"boxes": [], "cylinders": []})"}) {
    auto none = gvla::read_obstacle_set(empty);
    REQUIRE(none);
    CHECK(none->size() == 0);
  }
}

TEST_CASE("parse_obstacles_json: nothing passes unnoticed (unknown keys, no obstacle key, a name not a string)") {
  using namespace obstacles_json_test;
  using gvla::core_errc;
  // A misspelt key would otherwise drop every obstacle, and the filter would accept grasps through them.
  expect_bad("{\"box\": [" + kBox + "]}", core_errc::bad_format);
  expect_bad("{\"boxes\": [" + kBox + "], \"note\": [1, 2]}", core_errc::bad_format);
  expect_bad("{}", core_errc::bad_format);
  // A camera JSON given by mistake.
  expect_bad(R"({"intrinsics": {"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480}, "depth_scale": 1000})",
             core_errc::bad_format);
  // In an obstacle: the index is the obstacle's.
  expect_bad("{\"boxes\": [" + kBox + ", {\"T_world_box\": " + kIdentity + ", \"half_extents\": [1, 1, 1], \"nmae\": \"x\"}]}",
             core_errc::bad_format, 1);
  expect_bad("{\"boxes\": [" + kBox + "], \"cylinders\": [{\"T_world_cylinder\": " + kIdentity +
                 ", \"radius\": 1, \"half_height\": 1, \"half_extents\": [1, 1, 1]}]}",
             core_errc::bad_format, 1);
  expect_bad("{\"cylinders\": [{\"T_world_cylinder\": " + kIdentity + ", \"radius\": 1, \"half_height\": 1, \"name\": 5}]}",
             core_errc::bad_format, 0);
  // The message names the key, clipped and printable.
  auto r = gvla::parse_obstacles_json("{\"boxes\": [], \"" + std::string(5000, 'k') + "\": 1}");
  REQUIRE_FALSE(r);
  CHECK(r.error().message.find("kkkk...") != std::string::npos);
  CHECK(r.error().message.size() < 300);
  auto typo = gvla::parse_obstacles_json("{\"box\": []}");
  REQUIRE_FALSE(typo);
  CHECK(typo.error().message.find("\"box\"") != std::string::npos);
}

TEST_CASE("parse_obstacles_json: wrong types and missing fields are bad_format with the obstacle index") {
  using namespace obstacles_json_test;
  using gvla::core_errc;
  expect_bad("[]", core_errc::bad_format);
  expect_bad("null", core_errc::bad_format);
  expect_bad(R"({"boxes": {}})", core_errc::bad_format);
  expect_bad(R"({"cylinders": 1})", core_errc::bad_format);
  expect_bad(R"({"boxes": null})", core_errc::bad_format);
  expect_bad("{\"boxes\": [" + kBox + ", 3]}", core_errc::bad_format, 1);
  expect_bad("{\"boxes\": [{\"half_extents\": [1, 1, 1]}]}", core_errc::bad_format, 0);
  expect_bad("{\"boxes\": [{\"T_world_box\": " + kIdentity + "}]}", core_errc::bad_format, 0);
  expect_bad("{\"boxes\": [{\"T_world_box\": " + kIdentity + ", \"half_extents\": [1, 1]}]}", core_errc::bad_format, 0);
  expect_bad("{\"boxes\": [{\"T_world_box\": " + kIdentity + ", \"half_extents\": [1, \"1\", 1]}]}", core_errc::bad_format, 0);
  expect_bad("{\"boxes\": [{\"T_world_box\": [[1,0,0,0],[0,1,0,0],[0,0,1,0]], \"half_extents\": [1, 1, 1]}]}",
             core_errc::bad_format, 0);
  expect_bad("{\"boxes\": [{\"T_world_box\": [1,2,3,4], \"half_extents\": [1, 1, 1]}]}", core_errc::bad_format, 0);
  // Cylinders count on after the boxes.
  expect_bad("{\"boxes\": [" + kBox + ", " + kBox + "], \"cylinders\": [\"c\"]}", core_errc::bad_format, 2);
  expect_bad("{\"boxes\": [" + kBox + "], \"cylinders\": [{\"T_world_cylinder\": " + kIdentity + ", \"radius\": 1}]}",
             core_errc::bad_format, 1);
  expect_bad("{\"cylinders\": [{\"T_world_cylinder\": " + kIdentity + ", \"radius\": 1, \"half_height\": [1]}]}",
             core_errc::bad_format, 0);
  expect_bad("{\"cylinders\": [{\"radius\": 1, \"half_height\": 1}]}", core_errc::bad_format, 0);
}

TEST_CASE("parse_obstacles_json: poses rejected by make_isometry and sizes rejected by the set") {
  using namespace obstacles_json_test;
  using gvla::core_errc;
  const auto box_with = [](const std::string& T, const std::string& h = "[0.1, 0.1, 0.1]") {
    return "{\"boxes\": [" + kBox + ", {\"T_world_box\": " + T + ", \"half_extents\": " + h + "}]}";
  };
  expect_bad(box_with("[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"), core_errc::invalid_argument, 1);   // not orthonormal
  expect_bad(box_with("[[-1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"), core_errc::invalid_argument, 1);  // left-handed
  expect_bad(box_with("[[1,0,0,1e7],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"), core_errc::invalid_argument, 1); // beyond 1e6 m
  expect_bad(box_with("[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]"), core_errc::invalid_argument, 1);   // last row
  expect_bad(box_with("[[1,0,0,1e308],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"), core_errc::invalid_argument, 1);
  // Within make_isometry's 1e-3 of orthonormal: parsed as written, then refused by the FCL
  // set, which wants 1e-6 (nothing is re-orthonormalised).
  auto near = gvla::parse_obstacles_json(box_with("[[1.0004,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"));
  REQUIRE(near);
  CHECK(near->boxes[1].T_world_box.matrix()(0, 0) == 1.0004);
  expect_bad(box_with("[[1.0004,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"), gvla::collision_errc::invalid_pose, 1);
  auto tiny = gvla::read_obstacle_set(box_with("[[1.0000001,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"));
  REQUIRE(tiny);
  CHECK(tiny->size() == 2);
  expect_bad(box_with(kIdentity, "[0, 0.1, 0.1]"), gvla::collision_errc::invalid_shape, 1);
  expect_bad(box_with(kIdentity, "[-0.1, 0.1, 0.1]"), gvla::collision_errc::invalid_shape, 1);
  expect_bad(box_with(kIdentity, "[1e308, 1e308, 4.9e-324]"), gvla::collision_errc::invalid_shape, 1);
  expect_bad("{\"boxes\": [" + kBox + "], \"cylinders\": [{\"T_world_cylinder\": " + kIdentity +
                 ", \"radius\": -1, \"half_height\": 1}]}",
             gvla::collision_errc::invalid_shape, 1);
}

TEST_CASE("parse_obstacles_json: syntax, NaN, huge numbers and deep nesting give a code and a byte offset") {
  auto deep = gvla::parse_obstacles_json("{\"boxes\": " + std::string(200000, '[') + std::string(200000, ']') + "}");
  REQUIRE_FALSE(deep);
  CHECK(deep.error().code == gvla::make_error_code(gvla::core_errc::too_large));
  CHECK(deep.error().offset == std::size_t{25});  // the 16th '[' (after the object's '{') is depth 17
  for (const char* t : {"{\"boxes\": [{\"half_extents\": [1e400, 1, 1]}]}", "{\"boxes\": NaN}", "{\"boxes\": [",
                        "{} x", "", "\xff"}) {
    CAPTURE(t);
    auto r = gvla::parse_obstacles_json(t);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == gvla::make_error_code(gvla::core_errc::bad_format));
    CHECK(r.error().offset.has_value());
  }
  auto big = gvla::parse_obstacles_json(std::string(gvla::max_obstacles_json_bytes + 1, ' '));
  REQUIRE_FALSE(big);
  CHECK(big.error().code == gvla::make_error_code(gvla::core_errc::too_large));
}
