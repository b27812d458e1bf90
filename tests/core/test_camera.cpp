// SPDX-License-Identifier: Apache-2.0
#include "gvla/core/camera.hpp"

#include <doctest/doctest.h>

#include <ostream>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>

using namespace gvla;

namespace {
const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();
}  // namespace

TEST_CASE("pinhole::create validates each field") {
  auto ok = pinhole::create(615.0, 616.0, 319.5, 239.5, 640, 480);
  REQUIRE(ok);
  CHECK(ok->fx == 615.0);
  CHECK(ok->fy == 616.0);
  CHECK(ok->cx == 319.5);
  CHECK(ok->cy == 239.5);
  CHECK(ok->width == 640);
  CHECK(ok->height == 480);
  struct bad {
    double fx, fy, cx, cy;
    int w, h;
    core_errc code;
    const char* field;
  };
  const bad cases[] = {
      {0, 1, 0, 0, 4, 4, core_errc::invalid_argument, "fx"},     {-1, 1, 0, 0, 4, 4, core_errc::invalid_argument, "fx"},
      {kNaN, 1, 0, 0, 4, 4, core_errc::invalid_argument, "fx"},   {kInf, 1, 0, 0, 4, 4, core_errc::invalid_argument, "fx"},
      {1, 0, 0, 0, 4, 4, core_errc::invalid_argument, "fy"},     {1, -2, 0, 0, 4, 4, core_errc::invalid_argument, "fy"},
      {1, kNaN, 0, 0, 4, 4, core_errc::invalid_argument, "fy"},   {1, kInf, 0, 0, 4, 4, core_errc::invalid_argument, "fy"},
      {1, 1, kNaN, 0, 4, 4, core_errc::invalid_argument, "cx"},   {1, 1, -kInf, 0, 4, 4, core_errc::invalid_argument, "cx"},
      {1, 1, 0, kNaN, 4, 4, core_errc::invalid_argument, "cy"},   {1, 1, 0, kInf, 4, 4, core_errc::invalid_argument, "cy"},
      {1, 1, 0, 0, 0, 4, core_errc::invalid_argument, "size"},   {1, 1, 0, 0, -4, 4, core_errc::invalid_argument, "size"},
      {1, 1, 0, 0, 4, 0, core_errc::invalid_argument, "size"},   {1, 1, 0, 0, 4, -1, core_errc::invalid_argument, "size"},
      {1, 1, 0, 0, 32769, 4, core_errc::too_large, "32768"},     {1, 1, 0, 0, 4, 32769, core_errc::too_large, "32768"},
  };
  for (const auto& c : cases) {
    INFO(c.field << " " << c.fx << " " << c.fy << " " << c.cx << " " << c.cy << " " << c.w << " " << c.h);
    auto r = pinhole::create(c.fx, c.fy, c.cx, c.cy, c.w, c.h);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == c.code);
    CHECK(r.error().message.find(c.field) != std::string::npos);
  }
  CHECK(pinhole::create(1, 1, -100, 1e6, 32768, 32768));  // principal point may lie anywhere
}

TEST_CASE("pinhole::from_K and K()") {
  Eigen::Matrix3d K;
  K << 600, 0, 320.5, 0, 601, 240.25, 0, 0, 1;
  auto p = pinhole::from_K(K, 641, 481);
  REQUIRE(p);
  CHECK(p->fx == 600);
  CHECK(p->fy == 601);
  CHECK(p->cx == 320.5);
  CHECK(p->cy == 240.25);
  CHECK(p->K() == K);
  Eigen::Matrix3d s = K;
  s(0, 1) = 0.5;
  CHECK(pinhole::from_K(s, 641, 481).error().code == core_errc::invalid_argument);
  s = K;
  s(0, 1) = 1e-12;  // numerically zero skew is accepted
  CHECK(pinhole::from_K(s, 641, 481));
  for (const auto& [r, c] : {std::pair{1, 0}, std::pair{2, 0}, std::pair{2, 1}, std::pair{2, 2}}) {
    Eigen::Matrix3d b = K;
    b(r, c) += 0.5;
    CHECK(pinhole::from_K(b, 641, 481).error().code == core_errc::invalid_argument);
  }
  Eigen::Matrix3d n = K;
  n(1, 2) = kNaN;
  CHECK(pinhole::from_K(n, 641, 481).error().code == core_errc::invalid_argument);
  Eigen::Matrix3d z = K;
  z(0, 0) = 0;
  CHECK(pinhole::from_K(z, 641, 481).error().code == core_errc::invalid_argument);
  CHECK(pinhole::from_K(K, 0, 481).error().code == core_errc::invalid_argument);
}

TEST_CASE("project / unproject / ray round trips") {
  const pinhole K = pinhole::create(612.5, 611.25, 317.75, 242.125, 640, 480).value();
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> uu(-0.5, 639.5), vv(-0.5, 479.5), zz(0.2, 5.0);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector2d uv(uu(rng), vv(rng));
    const double z = zz(rng);
    const Eigen::Vector3d p = K.unproject(uv, z);
    CHECK(p.z() == z);
    const auto back = K.project(p);
    REQUIRE(back);
    CHECK(std::abs(back->x() - uv.x()) < 1e-9);
    CHECK(std::abs(back->y() - uv.y()) < 1e-9);
  }
  CHECK(K.ray({317.75, 242.125}) == Eigen::Vector3d(0, 0, 1));
  CHECK(K.project({0, 0, 2}).value() == Eigen::Vector2d(317.75, 242.125));
  CHECK(K.project({1.0, -2.0, 4.0}).value() == Eigen::Vector2d(612.5 * 0.25 + 317.75, 611.25 * -0.5 + 242.125));
  CHECK_FALSE(K.project({0, 0, 0}));
  CHECK_FALSE(K.project({1, 1, -1}));
  CHECK_FALSE(K.project({1, 1, kNaN}));
}

TEST_CASE_TEMPLATE("pixel <-> normalised: exact at the borders and corners", Size, std::integral_constant<int, 7>,
                   std::integral_constant<int, 640>, std::integral_constant<int, 1>) {
  const int W = Size::value, H = Size::value == 640 ? 480 : (Size::value == 7 ? 5 : 1);
  const double Wd = W, Hd = H;
  // Image corners in continuous pixel coordinates <-> the unit square's corners.
  CHECK(pixel_to_normalized({-0.5, Hd - 0.5}, W, H) == Eigen::Vector2d(0, 0));  // bottom-left
  CHECK(pixel_to_normalized({Wd - 0.5, -0.5}, W, H) == Eigen::Vector2d(1, 1));  // top-right
  CHECK(pixel_to_normalized({-0.5, -0.5}, W, H) == Eigen::Vector2d(0, 1));      // top-left
  CHECK(pixel_to_normalized({Wd - 0.5, Hd - 0.5}, W, H) == Eigen::Vector2d(1, 0));
  CHECK(normalized_to_pixel({0, 0}, W, H) == Eigen::Vector2d(-0.5, Hd - 0.5));
  CHECK(normalized_to_pixel({1, 1}, W, H) == Eigen::Vector2d(Wd - 0.5, -0.5));
  CHECK(normalized_to_pixel({0, 1}, W, H) == Eigen::Vector2d(-0.5, -0.5));
  CHECK(normalized_to_pixel({1, 0}, W, H) == Eigen::Vector2d(Wd - 0.5, Hd - 0.5));
  // Centre of pixel (i, j) is ((i + 0.5) / W, 1 - (j + 0.5) / H), and back to the same pixel.
  for (int j = 0; j < H; j += std::max(1, H / 7))
    for (int i = 0; i < W; i += std::max(1, W / 9)) {
      const Eigen::Vector2d n = pixel_to_normalized({double(i), double(j)}, W, H);
      CHECK(n.x() == (i + 0.5) / Wd);
      CHECK(n.y() == 1.0 - (j + 0.5) / Hd);
      const Eigen::Vector2d uv = normalized_to_pixel(n, W, H);
      CHECK(std::abs(uv.x() - i) < 1e-12);
      CHECK(std::abs(uv.y() - j) < 1e-12);
      CHECK(normalized_to_pixel_index(n, W, H).value() == pixel{i, j});
      CHECK(containing_pixel(uv, W, H).value() == pixel{i, j});
    }
  // Normalised 0 and 1 map to the border pixels (the closed upper edge belongs to the image).
  CHECK(normalized_to_pixel_index({0, 0}, W, H).value() == pixel{0, H - 1});
  CHECK(normalized_to_pixel_index({1, 1}, W, H).value() == pixel{W - 1, 0});
  CHECK(normalized_to_pixel_index({0, 1}, W, H).value() == pixel{0, 0});
  CHECK(normalized_to_pixel_index({1, 0}, W, H).value() == pixel{W - 1, H - 1});
  const double below = -1e-12, above = 1.0 + 1e-12;
  for (const Eigen::Vector2d& bad : {Eigen::Vector2d(below, 0.5), Eigen::Vector2d(0.5, below),
                                    Eigen::Vector2d(above, 0.5), Eigen::Vector2d(0.5, above),
                                    Eigen::Vector2d(kNaN, 0.5), Eigen::Vector2d(0.5, kInf)})
    CHECK(normalized_to_pixel_index(bad, W, H).error().code == core_errc::out_of_range);
  // containing_pixel at the exact image extent [-0.5, W - 0.5).
  CHECK(containing_pixel({-0.5, -0.5}, W, H).value() == pixel{0, 0});
  CHECK(containing_pixel({std::nextafter(Wd - 0.5, 0.0), std::nextafter(Hd - 0.5, 0.0)}, W, H).value() ==
        pixel{W - 1, H - 1});
  CHECK(containing_pixel({Wd - 0.5, 0}, W, H).error().code == core_errc::out_of_range);
  CHECK(containing_pixel({0, Hd - 0.5}, W, H).error().code == core_errc::out_of_range);
  CHECK(containing_pixel({std::nextafter(-0.5, -1.0), 0}, W, H).error().code == core_errc::out_of_range);
  CHECK(containing_pixel({0, std::nextafter(-0.5, -1.0)}, W, H).error().code == core_errc::out_of_range);
  CHECK(containing_pixel({kNaN, 0}, W, H).error().code == core_errc::out_of_range);
  CHECK(containing_pixel({0, -kInf}, W, H).error().code == core_errc::out_of_range);
  // round_half_up is floor(u + 0.5) in exact arithmetic, also where u + 0.5 rounds up.
  CHECK(gvla::round_half_up(0.49999999999999994) == 0.0);
  CHECK(std::floor(0.49999999999999994 + 0.5) == 1.0);  // the naive form is off by one here
  CHECK(gvla::round_half_up(0.5) == 1.0);
  CHECK(gvla::round_half_up(-0.5) == 0.0);
  CHECK(gvla::round_half_up(std::nextafter(-0.5, -1.0)) == -1.0);
  CHECK(gvla::round_half_up(2.5) == 3.0);
  CHECK(gvla::round_half_up(-2.5) == -2.0);
  // Pixel boundaries: x.5 belongs to the pixel on the right.
  if (W > 1) {
    CHECK(containing_pixel({0.5, 0}, W, H).value() == pixel{1, 0});
    CHECK(containing_pixel({std::nextafter(0.5, 0.0), 0}, W, H).value() == pixel{0, 0});
  }
  const pinhole K = pinhole::create(100, 100, (W - 1) / 2.0, (H - 1) / 2.0, W, H).value();
  CHECK(K.in_image({-0.5, -0.5}));
  CHECK_FALSE(K.in_image({Wd - 0.5, 0}));
  CHECK_FALSE(K.in_image({0, Hd - 0.5}));
  CHECK_FALSE(K.in_image({std::nextafter(-0.5, -1.0), 0}));
  CHECK(K.in_image({std::nextafter(Wd - 0.5, 0.0), std::nextafter(Hd - 0.5, 0.0)}));
}

TEST_CASE("make_isometry and camera") {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(0.1, 0.2, 0.3);
  auto iso = make_isometry(T);
  REQUIRE(iso);
  CHECK(iso->matrix() == T);
  CHECK((*iso * Eigen::Vector3d::Zero()) == Eigen::Vector3d(0.1, 0.2, 0.3));
  Eigen::Matrix4d r = T;
  r.topLeftCorner<3, 3>() *= -1.0;  // a reflection: det = -1
  CHECK(make_isometry(r).error().code == core_errc::invalid_argument);
  Eigen::Matrix4d s = T;
  s.topLeftCorner<3, 3>() *= 1.01;
  CHECK(make_isometry(s).error().code == core_errc::invalid_argument);
  CHECK(make_isometry(s, 0.05));  // within a looser tolerance
  Eigen::Matrix4d l = T;
  l(3, 0) = 1e-9;
  CHECK(make_isometry(l).error().code == core_errc::invalid_argument);
  l = T;
  l(3, 3) = 2;
  CHECK(make_isometry(l).error().code == core_errc::invalid_argument);
  Eigen::Matrix4d n = T;
  n(0, 3) = kNaN;
  CHECK(make_isometry(n).error().code == core_errc::invalid_argument);
  const camera c;
  CHECK(c.T_world_camera.matrix() == Eigen::Matrix4d::Identity());
  CHECK(c.intrinsics.width == 0);
}

TEST_CASE("intrinsics and poses outside the documented ranges are refused (they would give non-finite points)") {
  CHECK(pinhole::create(1e-308, 500, 320, 240, 640, 480).error().code == core_errc::invalid_argument);
  CHECK(pinhole::create(500, 1e-4, 320, 240, 640, 480).error().code == core_errc::invalid_argument);
  CHECK(pinhole::create(1e8, 500, 320, 240, 640, 480).error().code == core_errc::invalid_argument);
  CHECK(pinhole::create(500, 500, 1e300, 240, 640, 480).error().code == core_errc::invalid_argument);
  CHECK(pinhole::create(1e-3, 1e7, -1e7, 1e7, 640, 480).has_value());  // the range is inclusive
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 3) = 1e308;
  CHECK(make_isometry(T).error().code == core_errc::invalid_argument);
  T(0, 3) = 1e6;
  CHECK(make_isometry(T).has_value());
}
