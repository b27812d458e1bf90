// SPDX-License-Identifier: Apache-2.0
#include "gvla/io/camera_json.hpp"

#include "io/io_test_util.hpp"

#include <doctest/doctest.h>

#include <numbers>

using namespace gvla;
using gvla::test::has_code;

namespace {
const std::string base = R"("width": 640, "height": 480, "fx": 615.5, "fy": 616.25, "cx": 319.5, "cy": 239.75)";
}

TEST_CASE("camera json: minimal, with depth scale, pose, unknown keys") {
  auto a = io::parse_camera_json("{" + base + "}");
  REQUIRE(a);
  CHECK(a->cam.intrinsics.width == 640);
  CHECK(a->cam.intrinsics.height == 480);
  CHECK(a->cam.intrinsics.fx == 615.5);
  CHECK(a->cam.intrinsics.fy == 616.25);
  CHECK(a->cam.intrinsics.cx == 319.5);
  CHECK(a->cam.intrinsics.cy == 239.75);
  CHECK_FALSE(a->depth_scale.has_value());
  CHECK_FALSE(a->has_T_world_camera);
  CHECK(a->cam.T_world_camera.matrix() == Eigen::Matrix4d::Identity());

  auto b = io::parse_camera_json("{" + base +
                                 R"(, "depth_scale": 1000, "depth_png": "depth.png", "notes": {"x": [1, 2]},
      "T_world_camera": [[0, -1, 0, 0.5], [1, 0, 0, -0.25], [0, 0, 1, 1.5], [0, 0, 0, 1]]})");
  REQUIRE(b);
  CHECK(b->depth_scale == 1000.0f);
  CHECK(b->has_T_world_camera);
  const Eigen::Vector3d p = b->cam.T_world_camera * Eigen::Vector3d(1, 0, 0);
  CHECK(p.x() == 0.5);
  CHECK(p.y() == 0.75);
  CHECK(p.z() == 1.5);

  auto n = io::parse_camera_json("{" + base + R"(, "depth_scale": null, "T_world_camera": null, "K": null})");
  REQUIRE(n);
  CHECK_FALSE(n->depth_scale.has_value());
  CHECK_FALSE(n->has_T_world_camera);
  // Integral floats are accepted as sizes.
  auto f = io::parse_camera_json(R"({"width": 64.0, "height": 48, "fx": 1, "fy": 1, "cx": 0, "cy": 0})");
  REQUIRE(f);
  CHECK(f->cam.intrinsics.width == 64);
}

TEST_CASE("camera json: K instead of fx/fy/cx/cy; both must agree") {
  auto k = io::parse_camera_json(
      R"({"width": 640, "height": 480, "K": [[600, 0, 320.5], [0, 601, 240.25], [0, 0, 1]]})");
  REQUIRE(k);
  CHECK(k->cam.intrinsics.fx == 600.0);
  CHECK(k->cam.intrinsics.fy == 601.0);
  CHECK(k->cam.intrinsics.cx == 320.5);
  CHECK(k->cam.intrinsics.cy == 240.25);
  auto both = io::parse_camera_json(
      R"({"width": 640, "height": 480, "fx": 600, "K": [[600, 0, 320.5], [0, 601, 240.25], [0, 0, 1]]})");
  CHECK(both);
  auto dis = io::parse_camera_json(
      R"({"width": 640, "height": 480, "fx": 650, "K": [[600, 0, 320.5], [0, 601, 240.25], [0, 0, 1]]})");
  REQUIRE(has_code(dis, core_errc::invalid_argument));
  CHECK(dis.error().message.find("'fx'") != std::string::npos);
  CHECK(has_code(io::parse_camera_json(
                     R"({"width": 640, "height": 480, "K": [[600, 2, 320.5], [0, 601, 240.25], [0, 0, 1]]})"),
                 core_errc::invalid_argument));  // skew
  CHECK(has_code(io::parse_camera_json(
                     R"({"width": 640, "height": 480, "K": [[600, 0, 320.5], [0, 601, 240.25], [0, 0, 2]]})"),
                 core_errc::invalid_argument));
  CHECK(has_code(io::parse_camera_json(R"({"width": 640, "height": 480, "K": [[600, 0, 320.5], [0, 601, 240.25]]})"),
                 core_errc::bad_format));
  CHECK(has_code(io::parse_camera_json(R"({"width": 640, "height": 480, "K": [[600, 0], [0, 601], [0, 0]]})"),
                 core_errc::bad_format));
  CHECK(has_code(
      io::parse_camera_json(R"({"width": 640, "height": 480, "K": [[600, 0, "a"], [0, 601, 240.25], [0, 0, 1]]})"),
      core_errc::bad_format));
  CHECK(has_code(io::parse_camera_json(R"({"width": 640, "height": 480, "K": 5})"), core_errc::bad_format));
}

TEST_CASE("camera json: each bad field has its code") {
  struct bad_case {
    const char* text;
    core_errc code;
  };
  const bad_case cases[] = {
      {R"({"height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fy": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0})", core_errc::bad_format},
      {R"({"width": "640", "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640.5, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 0, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::invalid_argument},
      {R"({"width": -3, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::invalid_argument},
      {R"({"width": 640, "height": -0.0, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::invalid_argument},
      {R"({"width": 40000, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::too_large},
      {R"({"width": 640, "height": 1e12, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::too_large},
      {R"({"width": 18446744073709551615, "height": 4, "fx": 1, "fy": 1, "cx": 0, "cy": 0})", core_errc::too_large},
      {R"({"width": 640, "height": 480, "fx": 0, "fy": 1, "cx": 0, "cy": 0})", core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": -5, "fy": 1, "cx": 0, "cy": 0})", core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 0, "cx": 0, "cy": 0})", core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1e400, "fy": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": "1", "fy": 1, "cx": 0, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": true, "cy": 0})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": [0]})", core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 0})",
       core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": -1000})",
       core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 1e300})",
       core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 1e-300})",
       core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": "mm"})",
       core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0,
           "T_world_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]})",
       core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0,
           "T_world_camera": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]})",
       core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0,
           "T_world_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]})",
       core_errc::invalid_argument},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0,
           "T_world_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]})",
       core_errc::bad_format},
      {R"({"width": 640, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0,
           "T_world_camera": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]})",
       core_errc::bad_format},
      {R"([1, 2, 3])", core_errc::bad_format},
      {R"("camera")", core_errc::bad_format},
      {R"(null)", core_errc::bad_format},
  };
  for (const auto& c : cases) {
    INFO(c.text);
    auto r = io::parse_camera_json(c.text);
    CHECK(has_code(r, c.code));
  }
}

TEST_CASE("camera json: syntax errors carry the byte offset") {
  auto r = io::parse_camera_json(R"({"width": 640, "height": 480,, "fx": 1})");
  REQUIRE(has_code(r, core_errc::bad_format));
  REQUIRE(r.error().offset.has_value());
  CHECK(*r.error().offset == 29);
  CHECK(has_code(io::parse_camera_json(""), core_errc::bad_format));
  CHECK(has_code(io::parse_camera_json(R"({"width": 640)"), core_errc::bad_format));
  CHECK(has_code(io::parse_camera_json(R"({"width": NaN})"), core_errc::bad_format));
  // Nesting beyond the camera reader's depth limit (16) is refused before any parsing.
  auto deep = io::parse_camera_json(std::string(1000, '['));
  REQUIRE(has_code(deep, core_errc::too_large));
  CHECK(deep.error().offset == std::optional<std::size_t>(16));
  CHECK(has_code(io::parse_camera_json(std::string(10, '[')), core_errc::bad_format));
}

TEST_CASE("camera json: write then read is exact; file errors") {
  io::camera_file c;
  c.cam.intrinsics = pinhole::create(927.1697387695312, 927.3668823242188, 651.3150634765625, 349.621337890625, 1280,
                                     720)
                         .value();
  c.depth_scale = 1000.0f;
  c.has_T_world_camera = true;
  c.cam.T_world_camera = Eigen::Isometry3d::Identity();
  c.cam.T_world_camera.linear() =
      Eigen::AngleAxisd(std::numbers::pi / 7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  c.cam.T_world_camera.translation() = Eigen::Vector3d(0.1, -0.2, 0.3);
  gvla::test::temp_dir dir("cam");
  REQUIRE(io::write_camera_json(dir / "camera.json", c));
  auto back = io::read_camera_json(dir / "camera.json");
  REQUIRE(back);
  CHECK(back->cam.intrinsics.fx == c.cam.intrinsics.fx);
  CHECK(back->cam.intrinsics.fy == c.cam.intrinsics.fy);
  CHECK(back->cam.intrinsics.cx == c.cam.intrinsics.cx);
  CHECK(back->cam.intrinsics.cy == c.cam.intrinsics.cy);
  CHECK(back->cam.intrinsics.width == 1280);
  CHECK(back->cam.intrinsics.height == 720);
  CHECK(back->depth_scale == 1000.0f);
  CHECK(back->has_T_world_camera);
  CHECK(back->cam.T_world_camera.matrix() == c.cam.T_world_camera.matrix());

  const auto j = io::camera_to_json(io::camera_file{});
  CHECK_FALSE(j.contains("depth_scale"));
  CHECK_FALSE(j.contains("T_world_camera"));
  CHECK(has_code(io::read_camera_json(dir / "missing.json"), core_errc::io_error));
  CHECK(has_code(io::write_camera_json("/nonexistent/dir/c.json", c), core_errc::io_error));
  CHECK(has_code(io::parse_camera_json(std::string(io::max_camera_json_bytes + 1, ' ')), core_errc::too_large));
}
