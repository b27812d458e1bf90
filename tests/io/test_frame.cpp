// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/backproject.hpp"
#include "gvla/io/frame.hpp"

#include "gvla/sim/synthetic_scene.hpp"
#include "io/io_test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <string>

using namespace gvla;
using gvla::test::has_code;

namespace {

sim::scene frame_scene(int w, int h, const Eigen::Isometry3d& offset = Eigen::Isometry3d::Identity()) {
  auto c = sim::scene_config::tabletop(w, h, 3);
  c.noise_sigma = 0.0;
  c.camera_offset = offset;
  return sim::render(c);
}

template <class P>
void write_png(const std::filesystem::path& p, const image<P>& img) {
  auto bytes = io::encode_png(img.view());
  REQUIRE(bytes.has_value());
  REQUIRE(io::write_file_bytes(p, *bytes).has_value());
}

// The camera JSON of `s` with `extra` keys (a JSON fragment starting with a comma, or empty).
std::string camera_text(const sim::scene& s, const std::string& extra, bool with_scale = true) {
  const pinhole& K = s.cam.intrinsics;
  std::string t = "{\"width\": " + std::to_string(K.width) + ", \"height\": " + std::to_string(K.height) +
                  ", \"fx\": " + std::to_string(K.fx) + ", \"fy\": " + std::to_string(K.fy) +
                  ", \"cx\": " + std::to_string(K.cx) + ", \"cy\": " + std::to_string(K.cy);
  if (with_scale) t += ", \"depth_scale\": 1000";
  return t + extra + "}";
}

std::string matrix_text(const Eigen::Matrix4d& M) {
  std::string t = "[";
  for (int r = 0; r < 4; ++r) {
    t += r ? ", [" : "[";
    for (int c = 0; c < 4; ++c) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "%s%.17g", c ? ", " : "", M(r, c));
      t += buf;
    }
    t += "]";
  }
  return t + "]";
}

}  // namespace

TEST_CASE("load_frame: depth PNG, colour and labels of the depth's size, named by the camera JSON") {
  gvla::test::temp_dir dir("frame_same");
  const auto s = frame_scene(96, 72);
  write_png(dir / "depth.png", s.depth_mm);
  write_png(dir / "rgb.png", s.rgb);
  write_png(dir / "seg.png", s.labels);
  REQUIRE(io::write_file_text(dir / "camera.json",
                              camera_text(s, R"(, "depth_png": "depth.png", "color": "rgb.png", "seg": "seg.png")"))
              .has_value());
  const auto f = io::load_frame(dir / "camera.json");
  REQUIRE(f.has_value());
  CHECK(f->registration == io::colour_registration::same_grid);
  CHECK(f->files.size() == 3);
  REQUIRE(f->labels.has_value());
  for (int v = 0; v < 72; ++v)
    for (int u = 0; u < 96; ++u) {
      CHECK(f->depth(u, v) == doctest::Approx(s.depth_mm(u, v) / 1000.0f));
      CHECK(f->rgb(u, v) == s.rgb(u, v));
      CHECK((*f->labels)(u, v) == s.labels(u, v));
    }
  const auto view = f->view();
  CHECK(view.depth.width() == 96);
  CHECK(view.rgb.width() == 96);
  // The frame's float metres give the points the uint16 depth gives on its own, bit for bit
  // (the same product, `value * (1 / depth_scale)`), so both ways of reading a frame agree.
  const auto from_frame = backproject(depth_view<float>(f->depth.view()), s.cam);
  const auto from_units = backproject(depth_view<std::uint16_t>(s.depth_mm.view(), 1000.0f), s.cam);
  REQUIRE(from_frame.has_value());
  REQUIRE(from_units.has_value());
  REQUIRE(from_frame->size() == from_units->size());
  CHECK(from_frame->size() > 1000);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < from_frame->size(); ++i)
    differ += from_frame->xyz[i] == from_units->xyz[i] && from_frame->pixel_index[i] == from_units->pixel_index[i] ? 0 : 1;
  CHECK(differ == 0);
}

TEST_CASE("load_frame: a colour image at twice the depth resolution is the depth camera scaled, with a note") {
  gvla::test::temp_dir dir("frame_x2");
  const auto depth_scene = frame_scene(80, 60);
  const auto colour_scene = frame_scene(160, 120);
  REQUIRE(io::write_depth_f32_raw(dir / "depth.bin", depth_scene.depth.view()).has_value());
  write_png(dir / "colour.png", colour_scene.rgb);
  write_png(dir / "labels.png", colour_scene.labels);  // drawn on the colour image
  REQUIRE(io::write_file_text(dir / "camera.json",
                              camera_text(depth_scene, R"(, "depth_bin": "depth.bin", "colour": "colour.png", "labels": "labels.png")"))
              .has_value());
  const auto f = io::load_frame(dir / "camera.json");
  REQUIRE(f.has_value());
  CHECK(f->registration == io::colour_registration::scaled);
  REQUIRE(f->colour_intrinsics.has_value());
  CHECK(f->colour_intrinsics->width == 160);
  CHECK(f->colour_intrinsics->fx == doctest::Approx(colour_scene.cam.intrinsics.fx));
  REQUIRE_FALSE(f->notes.empty());
  CHECK(f->notes.front().find("2x") != std::string::npos);
  REQUIRE(f->labels.has_value());
  std::size_t same = 0, n = 0;
  for (int v = 0; v < 60; ++v)
    for (int u = 0; u < 80; ++u) {
      CHECK(f->depth(u, v) == depth_scene.depth(u, v));
      if (f->rgb_valid(u, v)) {
        ++n;
        same += (*f->labels)(u, v) == depth_scene.labels(u, v);
      }
    }
  CHECK(n > 4000);
  CHECK(double(same) / double(n) > 0.99);
}

TEST_CASE("load_frame: a colour camera of its own (color_camera with T_depth_colour) is registered") {
  gvla::test::temp_dir dir("frame_reg");
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.translation() = Eigen::Vector3d(0.04, 0.01, 0.0);
  const auto depth_scene = frame_scene(100, 75);
  const auto colour_scene = frame_scene(120, 90, offset);
  write_png(dir / "depth.png", depth_scene.depth_mm);
  write_png(dir / "rgb.png", colour_scene.rgb);
  const Eigen::Isometry3d T_depth_colour = depth_scene.cam.T_world_camera.inverse() * colour_scene.cam.T_world_camera;
  const pinhole& Kc = colour_scene.cam.intrinsics;
  const std::string cc = ", \"color_camera\": {\"width\": 120, \"height\": 90, \"fx\": " + std::to_string(Kc.fx) +
                         ", \"fy\": " + std::to_string(Kc.fy) + ", \"cx\": " + std::to_string(Kc.cx) +
                         ", \"cy\": " + std::to_string(Kc.cy) + ", \"T_depth_colour\": " +
                         matrix_text(T_depth_colour.matrix()) + "}";
  REQUIRE(io::write_file_text(dir / "camera.json", camera_text(depth_scene, R"(, "depth": "depth.png", "rgb": "rgb.png")" + cc))
              .has_value());
  const auto f = io::load_frame(dir / "camera.json");
  REQUIRE(f.has_value());
  CHECK(f->registration == io::colour_registration::registered);
  CHECK(f->T_colour_depth.isApprox(T_depth_colour.inverse(), 1e-9));
  // The same as registering by hand.
  const auto expect = align_to_depth(depth_view<float>(f->depth.view()), depth_scene.cam.intrinsics,
                                     colour_scene.rgb.view(), Kc, T_depth_colour.inverse(), rgb8{});
  REQUIRE(expect.has_value());
  CHECK(f->rgb.storage() == expect->pixels.storage());
  CHECK(f->colour_unseen == expect->occluded + expect->outside);
}

TEST_CASE("load_frame: paths given replace the JSON's; bad frames are errors with specific codes") {
  gvla::test::temp_dir dir("frame_bad");
  const auto s = frame_scene(64, 48);
  write_png(dir / "depth.png", s.depth_mm);
  write_png(dir / "rgb.png", s.rgb);
  const image<rgb8> odd(100, 100, rgb8{});
  write_png(dir / "odd.png", odd);

  // Given paths.
  REQUIRE(io::write_file_text(dir / "bare.json", camera_text(s, "")).has_value());
  io::frame_load_options given;
  given.paths.depth = dir / "depth.png";
  given.paths.colour = dir / "rgb.png";
  const auto f = io::load_frame(dir / "bare.json", given);
  REQUIRE(f.has_value());
  CHECK(f->registration == io::colour_registration::same_grid);

  // No depth named.
  CHECK(has_code(io::load_frame(dir / "bare.json"), core_errc::bad_format));
  // A depth PNG without a depth scale.
  REQUIRE(io::write_file_text(dir / "noscale.json", camera_text(s, R"(, "depth_png": "depth.png")", false)).has_value());
  CHECK(has_code(io::load_frame(dir / "noscale.json"), core_errc::invalid_argument));
  // A colour image of no known relation to the depth.
  REQUIRE(io::write_file_text(dir / "odd.json", camera_text(s, R"(, "depth_png": "depth.png", "color": "odd.png")")).has_value());
  const auto odd_r = io::load_frame(dir / "odd.json");
  REQUIRE(has_code(odd_r, core_errc::shape_mismatch));
  CHECK(odd_r.error().message.find("color_camera") != std::string::npos);
  // Labels of neither size.
  REQUIRE(io::write_file_text(dir / "oddseg.json", camera_text(s, R"(, "depth_png": "depth.png", "seg": "odd.png")")).has_value());
  CHECK(has_code(io::load_frame(dir / "oddseg.json"), core_errc::shape_mismatch));
  // A depth of another size than the camera's.
  REQUIRE(io::write_file_text(dir / "bigger.json", camera_text(frame_scene(80, 60), R"(, "depth_png": "depth.png")")).has_value());
  CHECK(has_code(io::load_frame(dir / "bigger.json"), core_errc::shape_mismatch));
  // Missing files, a missing camera JSON, broken JSON, a bad colour camera.
  REQUIRE(io::write_file_text(dir / "missing.json", camera_text(s, R"(, "depth_png": "nothere.png")")).has_value());
  CHECK(has_code(io::load_frame(dir / "missing.json"), core_errc::io_error));
  CHECK(has_code(io::load_frame(dir / "absent.json"), core_errc::io_error));
  REQUIRE(io::write_file_text(dir / "broken.json", "{\"width\": 64, ").has_value());
  CHECK(has_code(io::load_frame(dir / "broken.json"), core_errc::bad_format));
  REQUIRE(io::write_file_text(dir / "badcc.json",
                              camera_text(s, R"(, "depth_png": "depth.png", "color": "odd.png", "color_camera": {"width": 100, "height": 100, "fx": -1, "fy": 1, "cx": 0, "cy": 0})"))
              .has_value());
  CHECK(has_code(io::load_frame(dir / "badcc.json"), core_errc::invalid_argument));
  REQUIRE(io::write_file_text(dir / "badT.json",
                              camera_text(s, R"(, "depth_png": "depth.png", "color": "odd.png", "color_camera": {"width": 100, "height": 100, "fx": 90, "fy": 90, "cx": 49.5, "cy": 49.5, "T_depth_colour": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]})"))
              .has_value());
  CHECK(has_code(io::load_frame(dir / "badT.json"), core_errc::invalid_argument));
  // A file key of another type is an error naming it, not a key skipped for the next one
  // (a number under "depth_npy" would otherwise fall back to "depth_png").
  for (const char* extra : {R"(, "depth_npy": 5, "depth_png": "depth.png")", R"(, "depth_png": "depth.png", "seg": ["x"])",
                            R"(, "depth_png": "depth.png", "color": {"file": "rgb.png"})", R"(, "depth_png": true)"}) {
    CAPTURE(extra);
    REQUIRE(io::write_file_text(dir / "typed.json", camera_text(s, extra)).has_value());
    const auto t = io::load_frame(dir / "typed.json");
    REQUIRE(has_code(t, core_errc::bad_format));
    CHECK(t.error().message.find("must name a file") != std::string::npos);
    CHECK(t.error().message.find("typed.json") != std::string::npos);
  }
  // null and "" are absent.
  REQUIRE(io::write_file_text(dir / "nulls.json", camera_text(s, R"(, "depth_npy": null, "seg": "", "depth_png": "depth.png")")).has_value());
  CHECK(io::load_frame(dir / "nulls.json").has_value());
  // Settings.
  io::frame_load_options bad;
  bad.align.occlusion_margin_m = -1.0f;
  CHECK(has_code(io::load_frame(dir / "bare.json", bad), core_errc::invalid_settings));
  // No colour at all: black, with a note.
  REQUIRE(io::write_file_text(dir / "depthonly.json", camera_text(s, R"(, "depth_png": "depth.png")")).has_value());
  const auto d = io::load_frame(dir / "depthonly.json");
  REQUIRE(d.has_value());
  CHECK(d->registration == io::colour_registration::none);
  CHECK_FALSE(d->notes.empty());
}
