// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/align_to_depth.hpp"

#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstddef>
#include <limits>
#include <random>

using namespace gvla;

namespace {

sim::scene render_view(int width, int height, const Eigen::Isometry3d& offset) {
  auto c = sim::scene_config::tabletop(width, height, 11);
  c.noise_sigma = 0.0;
  c.camera_offset = offset;
  return sim::render(c);
}

// Share of the taken pixels whose registered label equals the depth camera's own label.
double label_agreement(const aligned_image<std::uint8_t>& a, const sim::scene& depth_scene) {
  std::size_t same = 0, n = 0;
  for (int v = 0; v < a.pixels.height(); ++v)
    for (int u = 0; u < a.pixels.width(); ++u)
      if (a.valid(u, v)) {
        ++n;
        same += a.pixels(u, v) == depth_scene.labels(u, v);
      }
  return n ? double(same) / double(n) : 0.0;
}

}  // namespace

TEST_CASE("align_to_depth: the same camera gives the image back wherever the depth is valid") {
  const auto s = render_view(160, 120, Eigen::Isometry3d::Identity());
  const depth_view<float> d(s.depth.view());
  const auto a = align_to_depth(d, s.cam.intrinsics, s.rgb.view(), s.cam.intrinsics, Eigen::Isometry3d::Identity(),
                                rgb8{1, 2, 3});
  REQUIRE(a.has_value());
  std::size_t invalid = 0;
  for (int v = 0; v < 120; ++v)
    for (int u = 0; u < 160; ++u) {
      if (!(d.metres(u, v) > 0.0f)) {
        ++invalid;
        CHECK(a->valid(u, v) == 0);
        CHECK(a->pixels(u, v) == rgb8{1, 2, 3});
      } else {
        REQUIRE(a->valid(u, v) == 1);
        CHECK(a->pixels(u, v) == s.rgb(u, v));
      }
    }
  CHECK(a->no_depth == invalid);
  CHECK(a->taken + a->no_depth == std::size_t{160} * 120);
  CHECK(a->outside == 0);
  CHECK(a->occluded == 0);
}

TEST_CASE("align_to_depth: a colour image at twice the depth resolution (the same camera, scaled intrinsics)") {
  const auto depth_scene = render_view(160, 120, Eigen::Isometry3d::Identity());
  const auto colour_scene = render_view(320, 240, Eigen::Isometry3d::Identity());
  const auto K2 = scaled_intrinsics(depth_scene.cam.intrinsics, 2);
  REQUIRE(K2.has_value());
  // The renderer's own intrinsics at 320 x 240 are the scaled ones.
  CHECK(K2->fx == doctest::Approx(colour_scene.cam.intrinsics.fx));
  CHECK(K2->cx == doctest::Approx(colour_scene.cam.intrinsics.cx));
  CHECK(K2->cy == doctest::Approx(colour_scene.cam.intrinsics.cy));
  CHECK(K2->width == 320);
  const depth_view<float> d(depth_scene.depth.view());
  const auto labels = align_to_depth(d, depth_scene.cam.intrinsics, colour_scene.labels.view(), *K2,
                                     Eigen::Isometry3d::Identity(), std::uint8_t{255});
  REQUIRE(labels.has_value());
  CHECK(labels->outside == 0);
  CHECK(labels->taken + labels->no_depth + labels->occluded == std::size_t{160} * 120);
  // The same optical centre: nothing is hidden from the colour camera, edges included (the
  // depth pixels' footprints tile the colour image without overlapping).
  CHECK(labels->occluded == 0);
  CHECK(label_agreement(*labels, depth_scene) > 0.99);
  for (const int k : {3, 4}) {
    CAPTURE(k);
    const auto colour_k = render_view(160 * k, 120 * k, Eigen::Isometry3d::Identity());
    const auto Kk = scaled_intrinsics(depth_scene.cam.intrinsics, k);
    REQUIRE(Kk.has_value());
    const auto lk = align_to_depth(d, depth_scene.cam.intrinsics, colour_k.labels.view(), *Kk,
                                   Eigen::Isometry3d::Identity(), std::uint8_t{255});
    REQUIRE(lk.has_value());
    CHECK(lk->occluded == 0);
    CHECK(lk->taken + lk->no_depth == std::size_t{160} * 120);
  }
}

TEST_CASE("align_to_depth: k times the resolution from the same optical centre hides nothing, at any edge") {
  // A checkerboard of 4-pixel squares at 0.5 and 0.6 m (an edge every 4 pixels) seen
  // through intrinsics whose scaled projections fall on half pixels, rounded either way.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const int W = 64, H = 48;
  image<float> z(W, H, 0.0f);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) z(u, v) = (u / 4 + v / 4) % 2 ? 0.5f : 0.6f;
  for (int trial = 0; trial < 20; ++trial) {
    const double f = 50.0 + 20.0 * U(rng);
    const auto K = pinhole::create(f, f, 30.0 + 3.0 * U(rng), 22.0 + 3.0 * U(rng), W, H);
    REQUIRE(K.has_value());
    for (const int k : {2, 3, 4}) {
      CAPTURE(trial);
      CAPTURE(k);
      const auto Kk = scaled_intrinsics(*K, k);
      REQUIRE(Kk.has_value());
      const image<std::uint8_t> colour(W * k, H * k, 7);
      const auto a = align_to_depth(depth_view<float>(z.view()), *K, colour.view(), *Kk, Eigen::Isometry3d::Identity(),
                                    std::uint8_t{0});
      REQUIRE(a.has_value());
      CHECK(a->occluded == 0);
      CHECK(a->taken == std::size_t{W} * H);
    }
  }
}

TEST_CASE("align_to_depth: a colour camera 6 cm beside the depth camera; occluded and outside pixels are marked") {
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.translation() = Eigen::Vector3d(0.06, 0.0, 0.0);
  offset.linear() = Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const auto depth_scene = render_view(200, 150, Eigen::Isometry3d::Identity());
  const auto colour_scene = render_view(240, 180, offset);
  const Eigen::Isometry3d T_colour_depth = colour_scene.cam.T_world_camera.inverse() * depth_scene.cam.T_world_camera;
  const depth_view<float> d(depth_scene.depth.view());
  const auto labels = align_to_depth(d, depth_scene.cam.intrinsics, colour_scene.labels.view(),
                                     colour_scene.cam.intrinsics, T_colour_depth, std::uint8_t{255});
  REQUIRE(labels.has_value());
  CHECK(labels->taken + labels->no_depth + labels->occluded + labels->outside == std::size_t{200} * 150);
  CHECK(labels->occluded > 0);  // the objects hide some of the table from the shifted camera
  CHECK(label_agreement(*labels, depth_scene) > 0.97);

  // Brute force: every taken pixel holds the value at the rounded projection, computed here
  // from the camera poses in the world frame.
  const auto rgb = align_to_depth(d, depth_scene.cam.intrinsics, colour_scene.rgb.view(), colour_scene.cam.intrinsics,
                                  T_colour_depth, rgb8{});
  REQUIRE(rgb.has_value());
  CHECK(rgb->taken == labels->taken);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> U(0, 199), V(0, 149);
  int checked = 0;
  for (int k = 0; k < 3000; ++k) {
    const int u = U(rng), v = V(rng);
    if (!rgb->valid(u, v)) continue;
    const Eigen::Vector3d p_world =
        depth_scene.cam.T_world_camera * depth_scene.cam.intrinsics.unproject({double(u), double(v)}, double(d.metres(u, v)));
    const auto uv = colour_scene.cam.intrinsics.project(colour_scene.cam.T_world_camera.inverse() * p_world);
    REQUIRE(uv.has_value());
    const int ou = static_cast<int>(std::lround(uv->x())), ov = static_cast<int>(std::lround(uv->y()));
    CHECK(rgb->pixels(u, v) == colour_scene.rgb(ou, ov));
    ++checked;
  }
  CHECK(checked > 1000);
}

TEST_CASE("align_to_depth: bad input is an error with a specific code") {
  const auto s = render_view(64, 48, Eigen::Isometry3d::Identity());
  const depth_view<float> d(s.depth.view());
  const pinhole& K = s.cam.intrinsics;
  const auto I = Eigen::Isometry3d::Identity();
  const image<rgb8> small(32, 24, rgb8{});
  auto e = align_to_depth(d, K, small.view(), K, I, rgb8{});
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == core_errc::shape_mismatch);
  const image<float> other_depth(32, 24, 1.0f);
  e = align_to_depth(depth_view<float>(other_depth.view()), K, s.rgb.view(), K, I, rgb8{});
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == core_errc::shape_mismatch);
  Eigen::Isometry3d scaled = I;
  scaled.linear() *= 2.0;
  e = align_to_depth(d, K, s.rgb.view(), K, scaled, rgb8{});
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == core_errc::invalid_argument);
  Eigen::Isometry3d nan = I;
  nan.translation().x() = std::numeric_limits<double>::quiet_NaN();
  e = align_to_depth(d, K, s.rgb.view(), K, nan, rgb8{});
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == core_errc::invalid_argument);
  e = align_to_depth(d, K, s.rgb.view(), K, I, rgb8{}, align_options{.occlusion_margin_m = -1.0f});
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == core_errc::invalid_settings);
  CHECK(e.error().message.find("align_options::occlusion_margin_m") != std::string::npos);
  e = align_to_depth(d, K, s.rgb.view(), K, I, rgb8{}, align_options{.occlusion_margin_m = std::nanf("")});
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == core_errc::invalid_settings);
  CHECK_FALSE(scaled_intrinsics(K, 0).has_value());
  CHECK_FALSE(scaled_intrinsics(K, 65).has_value());
  // A camera looking away from the scene sees nothing: every valid pixel is outside.
  Eigen::Isometry3d away = I;
  away.linear() = Eigen::AngleAxisd(3.14159265358979, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const auto a = align_to_depth(d, K, s.rgb.view(), K, away, rgb8{});
  REQUIRE(a.has_value());
  CHECK(a->taken == 0);
  CHECK(a->outside + a->no_depth == std::size_t{64} * 48);
}
