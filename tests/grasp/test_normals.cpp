// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/normals.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

namespace {

// Brute-force oracle: k nearest by (float d², index), then the same PCA.
Eigen::Vector3f brute_normal(const std::vector<Eigen::Vector3f>& pts, std::size_t i, std::size_t k,
                             const Eigen::Vector3d& viewpoint) {
  std::vector<std::uint32_t> idx(pts.size());
  std::iota(idx.begin(), idx.end(), 0u);
  auto d2 = [&](std::uint32_t j) {
    const float dx = pts[i].x() - pts[j].x(), dy = pts[i].y() - pts[j].y(), dz = pts[i].z() - pts[j].z();
    return dx * dx + dy * dy + dz * dz;
  };
  std::sort(idx.begin(), idx.end(), [&](std::uint32_t a, std::uint32_t b) {
    const float da = d2(a), db = d2(b);
    return da < db || (da == db && a < b);
  });
  std::vector<Eigen::Vector3f> nb;
  for (std::size_t j = 0; j < k && j < idx.size(); ++j) nb.push_back(pts[idx[j]]);
  Eigen::Vector3f n;
  float v = 0;
  (void)gvla::detail::pca_normal(nb, pts[i].cast<double>(), viewpoint, n, v);
  return n;
}

}  // namespace

TEST_CASE("normals of a tilted plane are its normal, facing the viewpoint") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<float> u(-0.1f, 0.1f);
  const Eigen::Vector3f n_true = Eigen::Vector3f(0.2f, -0.3f, 1.0f).normalized();
  const Eigen::Vector3f a = n_true.unitOrthogonal(), b = n_true.cross(a);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 500; ++i) pts.push_back(Eigen::Vector3f(0.5f, 0.2f, 1.0f) + u(rng) * a + u(rng) * b);
  // Viewpoint on the +n side.
  auto r = gvla::estimate_normals(pts, Eigen::Vector3d(0.5, 0.2, 1.0) + 2.0 * n_true.cast<double>());
  REQUIRE(r.has_value());
  REQUIRE(r->size() == pts.size());
  CHECK(r->invalid_count == 0);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    CHECK(r->valid(i));
    CHECK(r->normal[i].dot(n_true) > 0.99999f);
    CHECK(r->variation[i] < 1e-6f);
  }
  // Viewpoint on the other side flips every normal.
  auto f = gvla::estimate_normals(pts, Eigen::Vector3d(0.5, 0.2, 1.0) - 2.0 * n_true.cast<double>());
  REQUIRE(f.has_value());
  for (std::size_t i = 0; i < pts.size(); ++i) CHECK(f->normal[i].dot(n_true) < -0.99999f);
}

TEST_CASE("normals of a sphere point outwards towards an outside viewpoint, inwards from the centre") {
  std::mt19937 rng{42};
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 3000; ++i) pts.push_back(Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized() * 0.05f);
  // From the centre: every normal points inwards (towards the viewpoint).
  auto in = gvla::estimate_normals(pts, Eigen::Vector3d::Zero(), {.k = 12});
  REQUIRE(in.has_value());
  CHECK(in->invalid_count == 0);
  for (std::size_t i = 0; i < pts.size(); ++i) CHECK(in->normal[i].dot(-pts[i].normalized()) > 0.98f);
  // From far along +z: points with z > 0 (visible) get outward normals.
  auto out = gvla::estimate_normals(pts, Eigen::Vector3d(0, 0, 10), {.k = 12});
  REQUIRE(out.has_value());
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (pts[i].z() > 0.01f) CHECK(out->normal[i].dot(pts[i].normalized()) > 0.98f);
}

TEST_CASE("kNN normals match a brute-force kNN + PCA oracle") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<float> u(-0.1f, 0.1f);
  std::vector<Eigen::Vector3f> pts;
  // A noisy curved surface z = x^2 + y^2 / 2 plus noise.
  for (int i = 0; i < 800; ++i) {
    const float x = u(rng), y = u(rng);
    pts.emplace_back(x, y, 2.0f * x * x + y * y + 0.001f * u(rng));
  }
  const Eigen::Vector3d view(0.0, 0.0, 1.0);
  auto r = gvla::estimate_normals(pts, view, {.k = 10});
  REQUIRE(r.has_value());
  for (std::size_t i = 0; i < pts.size(); i += 7) {
    const Eigen::Vector3f o = brute_normal(pts, i, 10, view);
    CHECK(r->normal[i].isApprox(o, 1e-5f));
  }
}

TEST_CASE("max_radius limits the neighbourhood; isolated and degenerate points get NaN") {
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j) pts.emplace_back(0.01f * static_cast<float>(i), 0.01f * static_cast<float>(j), 0.0f);
  pts.emplace_back(5.0f, 5.0f, 5.0f);  // isolated: no neighbour within 5 cm
  const float nan = std::numeric_limits<float>::quiet_NaN();
  pts.emplace_back(nan, 0.0f, 0.0f);  // non-finite point
  auto r = gvla::estimate_normals(pts, Eigen::Vector3d(0, 0, 1), {.k = 8, .max_radius_m = 0.05});
  REQUIRE(r.has_value());
  CHECK(r->invalid_count == 2);
  CHECK(!r->valid(100));
  CHECK(!r->valid(101));
  CHECK(std::isnan(r->variation[100]));
  for (std::size_t i = 0; i < 100; ++i) {
    CHECK(r->valid(i));
    CHECK(r->normal[i].z() == doctest::Approx(1.0f));
  }
  // Without the radius limit the isolated point borrows grid neighbours: a (bad but defined) normal.
  auto nolimit = gvla::estimate_normals(pts, Eigen::Vector3d(0, 0, 1), {.k = 8});
  REQUIRE(nolimit.has_value());
  CHECK(nolimit->valid(100));
  CHECK(nolimit->invalid_count == 1);

  // Collinear points: no normal.
  std::vector<Eigen::Vector3f> line;
  for (int i = 0; i < 20; ++i) line.emplace_back(0.01f * static_cast<float>(i), 0.0f, 0.0f);
  auto l = gvla::estimate_normals(line, Eigen::Vector3d(0, 0, 1), {.k = 5});
  REQUIRE(l.has_value());
  CHECK(l->invalid_count == 20);
  // Coincident points: no normal.
  const std::vector<Eigen::Vector3f> same(5, Eigen::Vector3f(1, 2, 3));
  auto s = gvla::estimate_normals(same, Eigen::Vector3d(0, 0, 0), {.k = 3});
  REQUIRE(s.has_value());
  CHECK(s->invalid_count == 5);
}

TEST_CASE("deterministic and order-independent per point") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<float> u(-0.1f, 0.1f);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 300; ++i) pts.emplace_back(u(rng), u(rng), 0.2f * u(rng));
  auto a = gvla::estimate_normals(pts, Eigen::Vector3d(0, 0, 1));
  auto b = gvla::estimate_normals(pts, Eigen::Vector3d(0, 0, 1));
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  for (std::size_t i = 0; i < pts.size(); ++i) CHECK(a->normal[i] == b->normal[i]);
}

TEST_CASE("bad settings and inputs are errors with specific codes") {
  const std::vector<Eigen::Vector3f> pts{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  const Eigen::Vector3d v(0, 0, 1);
  CHECK(gvla::estimate_normals(pts, v, {.k = 2}).error().code == gvla::grasp_errc::invalid_settings);
  CHECK(gvla::estimate_normals(pts, v, {.k = 5000}).error().code == gvla::grasp_errc::invalid_settings);
  CHECK(gvla::estimate_normals(pts, v, {.k = 4, .max_radius_m = -1.0}).error().code ==
        gvla::grasp_errc::invalid_settings);
  CHECK(gvla::estimate_normals(pts, v, {.k = 4, .max_radius_m = std::numeric_limits<double>::quiet_NaN()})
            .error()
            .code == gvla::grasp_errc::invalid_settings);
  CHECK(gvla::estimate_normals(pts, Eigen::Vector3d(0, std::numeric_limits<double>::infinity(), 0)).error().code ==
        gvla::core_errc::invalid_argument);
  CHECK(gvla::estimate_normals(std::vector<Eigen::Vector3f>{}, v).error().code == gvla::core_errc::empty_input);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  CHECK(gvla::estimate_normals(std::vector<Eigen::Vector3f>{{nan, 0, 0}}, v).error().code ==
        gvla::core_errc::empty_input);
  CHECK(gvla::estimate_normals(std::vector<Eigen::Vector3f>{{0, 0, 0}, {1, 0, 0}, {nan, 0, 0}}, v).error().code ==
        gvla::core_errc::too_few_points);
}

TEST_CASE("normal_settings::validate: every field, and estimate_normals returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::grasp_errc::invalid_settings;
  CHECK(gvla::normal_settings{}.validate());
  CHECK(gvla::normal_settings{.k = 3, .max_radius_m = 0.5}.validate());
  gvla::normal_settings s;
  std::string field;
  SUBCASE("k") {
    field = "normal_settings::k";
    s.k = 1025;
    check_setting_error(s.validate(), bad, field);
    s.k = 2;
  }
  SUBCASE("max_radius_m") {
    field = "normal_settings::max_radius_m";
    s.max_radius_m = std::numeric_limits<double>::infinity();
    check_setting_error(s.validate(), bad, field);
    s.max_radius_m = -0.01;
  }
  check_setting_error(s.validate(), bad, field);
  const std::vector<Eigen::Vector3f> pts{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  check_setting_error(gvla::estimate_normals(pts, Eigen::Vector3d(0, 0, 1), s), bad, field);
}
