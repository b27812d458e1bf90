// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/crop.hpp"

#include "gvla/sim/synthetic_scene.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <limits>
#include <list>
#include <numbers>
#include <random>
#include <stdexcept>
#include <vector>

using namespace gvla;

namespace {

using gvla::test::inf_f;
using gvla::test::nan_f;

std::vector<Eigen::Vector3f> random_cloud(std::size_t n, std::mt19937& rng, float lo = -1.0f, float hi = 1.0f) {
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<Eigen::Vector3f> pts(n);
  for (auto& p : pts) p = Eigen::Vector3f(u(rng), u(rng), u(rng));
  return pts;
}

std::vector<std::uint32_t> brute_crop(const std::vector<Eigen::Vector3f>& pts, const Eigen::AlignedBox3f& b) {
  std::vector<std::uint32_t> out;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto& p = pts[i];
    bool in = true;
    for (int d = 0; d < 3; ++d) in = in && p[d] >= b.min()[d] && p[d] <= b.max()[d];
    if (in) out.push_back(static_cast<std::uint32_t>(i));
  }
  return out;
}

// Double-precision oracle of the oriented test; `ambiguous` counts points within `band`
// of the boundary, where float and double may disagree.
std::vector<std::uint32_t> brute_crop_oriented(const std::vector<Eigen::Vector3f>& pts, const oriented_box& b,
                                               double band, std::vector<std::uint32_t>& ambiguous) {
  const Eigen::Isometry3d T = b.T_frame_box.cast<double>();
  const Eigen::Vector3d h = b.half_extents.cast<double>();
  std::vector<std::uint32_t> out;
  ambiguous.clear();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (!pts[i].allFinite()) continue;
    const Eigen::Vector3d q = T.inverse() * pts[i].cast<double>();
    const Eigen::Vector3d m = q.cwiseAbs() - h;
    if (std::abs(m.maxCoeff()) <= band) ambiguous.push_back(static_cast<std::uint32_t>(i));
    if (m.maxCoeff() <= 0.0) out.push_back(static_cast<std::uint32_t>(i));
  }
  return out;
}

// Equal up to the listed ambiguous indices.
void check_same_except(const std::vector<std::uint32_t>& got, const std::vector<std::uint32_t>& want,
                       const std::vector<std::uint32_t>& ambiguous) {
  std::vector<std::uint32_t> a, b;
  auto strip = [&](const std::vector<std::uint32_t>& v, std::vector<std::uint32_t>& o) {
    for (auto i : v)
      if (!std::binary_search(ambiguous.begin(), ambiguous.end(), i)) o.push_back(i);
  };
  strip(got, a);
  strip(want, b);
  CHECK(a == b);
}

Eigen::Isometry3f pose(float roll, float pitch, float yaw, const Eigen::Vector3f& t) {
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.linear() = (Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()) * Eigen::AngleAxisf(pitch, Eigen::Vector3f::UnitY()) *
                Eigen::AngleAxisf(roll, Eigen::Vector3f::UnitX()))
                   .toRotationMatrix();
  T.translation() = t;
  return T;
}

// Points filling a box of half extents h (box frame), mapped by T.
std::vector<Eigen::Vector3f> box_points(const Eigen::Isometry3f& T, const Eigen::Vector3f& h, std::size_t n,
                                        std::mt19937& rng) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Eigen::Vector3f> pts;
  for (std::size_t i = 0; i < n; ++i) pts.push_back(T * Eigen::Vector3f(u(rng) * h.x(), u(rng) * h.y(), u(rng) * h.z()));
  // The 8 corners, so the true extents are attained.
  for (int c = 0; c < 8; ++c)
    pts.push_back(T * Eigen::Vector3f((c & 1 ? 1 : -1) * h.x(), (c & 2 ? 1 : -1) * h.y(), (c & 4 ? 1 : -1) * h.z()));
  return pts;
}

// A regular grid filling the box (symmetric, so its covariance is diagonal in the box frame).
std::vector<Eigen::Vector3f> box_grid(const Eigen::Isometry3f& T, const Eigen::Vector3f& h, int nx, int ny, int nz) {
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k)
        pts.push_back(T * Eigen::Vector3f(h.x() * (2.0f * i / (nx - 1) - 1.0f), h.y() * (2.0f * j / (ny - 1) - 1.0f),
                                          h.z() * (2.0f * k / (nz - 1) - 1.0f)));
  return pts;
}

double angle_mod(double a, double period) {
  a = std::fmod(a, period);
  if (a < 0) a += period;
  return std::min(a, period - a);
}

}  // namespace

TEST_CASE("object_range: AABB of the finite points grown by the margin, any point source") {
  const std::vector<Eigen::Vector3f> pts = {{0.1f, 0.2f, 0.3f}, {-0.5f, 0.25f, 1.0f}, {nan_f, 9.0f, 9.0f}, {0.0f, -0.75f, inf_f}, {0.2f, 0.0f, 0.5f}};
  const auto r = object_range(pts, 0.0f);
  REQUIRE(r.has_value());
  CHECK(r->min() == Eigen::Vector3f(-0.5f, 0.0f, 0.3f));
  CHECK(r->max() == Eigen::Vector3f(0.2f, 0.25f, 1.0f));

  const auto g = object_range(pts, 0.25f);
  REQUIRE(g.has_value());
  CHECK(g->min() == Eigen::Vector3f(-0.75f, -0.25f, 0.3f - 0.25f));
  CHECK(g->max() == Eigen::Vector3f(0.45f, 0.5f, 1.25f));

  // Double points, a std::array, a std::list (a plain range), a point_cloud, a Matrix3Xf.
  std::vector<Eigen::Vector3d> pd = {{0.5, 1.5, -2.0}, {1.0, -1.0, 0.0}};
  const auto rd = object_range(pd, 0.0f);
  REQUIRE(rd.has_value());
  CHECK(rd->min() == Eigen::Vector3f(0.5f, -1.0f, -2.0f));
  CHECK(rd->max() == Eigen::Vector3f(1.0f, 1.5f, 0.0f));
  const std::array<Eigen::Vector3f, 2> pa = {Eigen::Vector3f(1, 2, 3), Eigen::Vector3f(-1, 0, 5)};
  CHECK(object_range(pa, 0.5f)->min() == Eigen::Vector3f(-1.5f, -0.5f, 2.5f));
  const std::list<Eigen::Vector3d> pl = {Eigen::Vector3d(1, 2, 3)};
  CHECK(object_range(pl, 0.0f)->max() == Eigen::Vector3f(1, 2, 3));
  point_cloud pc;
  pc.xyz = {Eigen::Vector3f(3, 2, 1)};
  CHECK(object_range(pc, 1.0f)->max() == Eigen::Vector3f(4, 3, 2));
  Eigen::Matrix3Xf m(3, 2);
  m << 0, 1, 0, 2, 0, 3;
  CHECK(object_range(m, 0.0f)->max() == Eigen::Vector3f(1, 2, 3));
}

TEST_CASE("object_range / object_oriented_range: bad inputs by error code") {
  const std::vector<Eigen::Vector3f> none;
  const std::vector<Eigen::Vector3f> all_bad = {{nan_f, 0, 0}, {0, inf_f, 0}, {0, 0, -inf_f}};
  const std::vector<Eigen::Vector3d> too_big = {{1e300, 0.0, 0.0}};  // not finite as float
  const std::vector<Eigen::Vector3f> ok = {{0, 0, 0}, {1, 1, 1}};
  CHECK(object_range(none, 0.01f).error().code == core_errc::empty_input);
  CHECK(object_range(all_bad, 0.01f).error().code == core_errc::empty_input);
  CHECK(object_range(too_big, 0.01f).error().code == core_errc::empty_input);
  for (const float bad : {-0.01f, nan_f, inf_f, -inf_f}) {
    CHECK(object_range(ok, bad).error().code == core_errc::invalid_argument);
    CHECK(object_oriented_range(ok, bad).error().code == core_errc::invalid_argument);
    CHECK(object_oriented_range(ok, bad, Eigen::Vector3f::UnitZ()).error().code == core_errc::invalid_argument);
  }
  CHECK(object_oriented_range(none, 0.0f).error().code == core_errc::empty_input);
  CHECK(object_oriented_range(all_bad, 0.0f).error().code == core_errc::empty_input);
  CHECK(object_oriented_range(none, 0.0f, Eigen::Vector3f::UnitZ()).error().code == core_errc::empty_input);
  CHECK(object_oriented_range(all_bad, 0.0f, Eigen::Vector3f::UnitZ()).error().code == core_errc::empty_input);
  for (const Eigen::Vector3f& up : {Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(nan_f, 0, 1), Eigen::Vector3f(0, inf_f, 1)})
    CHECK(object_oriented_range(ok, 0.0f, up).error().code == core_errc::invalid_argument);
  // A zero margin is fine.
  CHECK(object_range(ok, 0.0f).has_value());
}

TEST_CASE("crop_indices (AABB) equals brute force, packed and traits paths, any size") {
  std::mt19937 rng{42};
  for (const std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{7}, std::size_t{8}, std::size_t{9},
                              std::size_t{63}, std::size_t{1000}, std::size_t{4099}}) {
    auto pts = random_cloud(n, rng);
    // Sprinkle NaN / inf and points exactly on the box faces and corners.
    const Eigen::AlignedBox3f box(Eigen::Vector3f(-0.5f, -0.25f, 0.0f), Eigen::Vector3f(0.5f, 0.75f, 0.5f));
    for (std::size_t i = 0; i < n; i += 5) pts[i].x() = box.min().x();
    for (std::size_t i = 2; i < n; i += 9) pts[i] = box.max();
    for (std::size_t i = 3; i < n; i += 13) pts[i].y() = nan_f;
    for (std::size_t i = 4; i < n; i += 17) pts[i].z() = inf_f;
    for (std::size_t i = 6; i < n; i += 19) pts[i].z() = std::nextafter(box.max().z(), 1.0f);
    const auto want = brute_crop(pts, box);
    CHECK(crop_indices(pts, box) == want);

    std::vector<Eigen::Vector3d> pd;
    for (const auto& p : pts) pd.push_back(p.cast<double>());
    CHECK(crop_indices(pd, box) == want);

    point_cloud pc;
    pc.xyz = pts;
    CHECK(crop_indices(pc, box) == want);

    std::vector<std::uint32_t> buf(n + 3, 0xDEADBEEFu);
    const std::size_t k = crop_indices_into(pts, box, std::span<std::uint32_t>(buf));
    REQUIRE(k == want.size());
    CHECK(std::vector<std::uint32_t>(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(k)) == want);
    for (std::size_t i = n; i < n + 3; ++i) CHECK(buf[i] == 0xDEADBEEFu);  // nothing past size(cloud)
  }
}

TEST_CASE("crop_indices: empty, NaN and infinite boxes") {
  std::mt19937 rng{42};
  const auto pts = random_cloud(257, rng);
  CHECK(crop_indices(pts, Eigen::AlignedBox3f()).empty());  // default box is empty
  const Eigen::AlignedBox3f inverted(Eigen::Vector3f(1, 1, 1), Eigen::Vector3f(-1, -1, -1));
  CHECK(crop_indices(pts, inverted).empty());
  Eigen::AlignedBox3f nan_box(Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 1, 1));
  nan_box.max().y() = nan_f;
  CHECK(crop_indices(pts, nan_box).empty());
  const Eigen::AlignedBox3f everything(Eigen::Vector3f::Constant(-inf_f), Eigen::Vector3f::Constant(inf_f));
  CHECK(crop_indices(pts, everything).size() == pts.size());
  // A degenerate (single point) box keeps exactly the points equal to it.
  const Eigen::AlignedBox3f one(pts[10], pts[10]);
  CHECK(crop_indices(pts, one) == std::vector<std::uint32_t>{10});
}

TEST_CASE("crop_indices_into: a buffer smaller than the cloud is std::invalid_argument") {
  std::mt19937 rng{42};
  const auto pts = random_cloud(20, rng);
  std::vector<std::uint32_t> small(19);
  const Eigen::AlignedBox3f box(Eigen::Vector3f::Constant(-1), Eigen::Vector3f::Constant(1));
  CHECK_THROWS_AS(static_cast<void>(crop_indices_into(pts, box, std::span<std::uint32_t>(small))), std::invalid_argument);
}

TEST_CASE("crop_indices (oriented) equals a double-precision brute force") {
  std::mt19937 rng{42};
  auto pts = random_cloud(5000, rng);
  for (std::size_t i = 0; i < pts.size(); i += 23) pts[i].x() = nan_f;
  for (int trial = 0; trial < 6; ++trial) {
    oriented_box b;
    b.T_frame_box = pose(0.3f * trial, -0.2f * trial, 0.7f * trial, Eigen::Vector3f(0.1f * trial, -0.05f, 0.2f));
    b.half_extents = Eigen::Vector3f(0.4f, 0.25f, 0.15f + 0.05f * trial);
    std::vector<std::uint32_t> ambiguous;
    const auto want = brute_crop_oriented(pts, b, 1e-5, ambiguous);
    const auto got = crop_indices(pts, b);
    CHECK(ambiguous.size() < 10);
    CHECK(want.size() > 30);
    check_same_except(got, want, ambiguous);
    for (const auto i : got) CHECK(pts[i].allFinite());
  }
  // Axis-aligned oriented box == AABB crop (points on the faces included).
  oriented_box b;
  b.T_frame_box.translation() = Eigen::Vector3f(0.25f, 0.0f, -0.25f);
  b.half_extents = Eigen::Vector3f(0.25f, 0.5f, 0.25f);
  pts[1] = Eigen::Vector3f(0.5f, 0.5f, 0.0f);  // a corner
  const Eigen::AlignedBox3f aabb(Eigen::Vector3f(0.0f, -0.5f, -0.5f), Eigen::Vector3f(0.5f, 0.5f, 0.0f));
  CHECK(crop_indices(pts, b) == crop_indices(pts, aabb));
  // Negative or NaN half extents contain nothing.
  b.half_extents = Eigen::Vector3f(0.25f, -0.5f, 0.25f);
  CHECK(crop_indices(pts, b).empty());
  b.half_extents = Eigen::Vector3f(0.25f, nan_f, 0.25f);
  CHECK(crop_indices(pts, b).empty());
}

TEST_CASE("crop: a new cloud keeping the rgb and pixel_index channels") {
  std::mt19937 rng{42};
  point_cloud pc;
  pc.xyz = random_cloud(600, rng);
  for (std::size_t i = 0; i < pc.size(); ++i) {
    pc.rgb.push_back(rgb8{static_cast<std::uint8_t>(i), static_cast<std::uint8_t>(i / 3), 7});
    pc.pixel_index.push_back(static_cast<std::uint32_t>(1000 + i));
  }
  const Eigen::AlignedBox3f box(Eigen::Vector3f(-0.3f, -0.3f, -0.3f), Eigen::Vector3f(0.4f, 0.4f, 0.4f));
  const auto idx = brute_crop(pc.xyz, box);
  const point_cloud out = crop(pc, box);
  REQUIRE(out.size() == idx.size());
  REQUIRE(out.rgb.size() == idx.size());
  REQUIRE(out.pixel_index.size() == idx.size());
  for (std::size_t j = 0; j < idx.size(); ++j) {
    CHECK(out.xyz[j] == pc.xyz[idx[j]]);
    CHECK(out.rgb[j] == pc.rgb[idx[j]]);
    CHECK(out.pixel_index[j] == 1000 + idx[j]);
  }
  oriented_box ob;
  ob.T_frame_box = pose(0.1f, 0.2f, 0.3f, Eigen::Vector3f(0.05f, 0.0f, 0.0f));
  ob.half_extents = Eigen::Vector3f(0.3f, 0.2f, 0.1f);
  const auto oidx = crop_indices(pc, ob);
  const point_cloud oout = crop(pc, ob);
  REQUIRE(oout.size() == oidx.size());
  REQUIRE(oout.pixel_index.size() == oidx.size());
  for (std::size_t j = 0; j < oidx.size(); ++j) CHECK(oout.pixel_index[j] == 1000 + oidx[j]);

  // Without optional channels, the output has none.
  point_cloud bare;
  bare.xyz = pc.xyz;
  const point_cloud bout = crop(bare, box);
  CHECK(bout.size() == idx.size());
  CHECK_FALSE(bout.has_rgb());
  CHECK_FALSE(bout.has_pixel_index());
  // Inconsistent channels are a contract violation.
  bare.rgb.resize(3);
  CHECK_THROWS_AS(static_cast<void>(crop(bare, box)), std::invalid_argument);
  CHECK_THROWS_AS(static_cast<void>(crop(bare, ob)), std::invalid_argument);
}

TEST_CASE("object_oriented_range (PCA): recovers a rotated box and contains its points") {
  const Eigen::Isometry3f T = pose(0.4f, -0.3f, 1.1f, Eigen::Vector3f(0.5f, -0.2f, 0.9f));
  const Eigen::Vector3f h(0.14f, 0.07f, 0.03f);
  auto pts = box_grid(T, h, 15, 9, 5);
  pts.push_back(Eigen::Vector3f(nan_f, 0, 0));  // skipped
  const auto r = object_oriented_range(pts, 0.0f);
  REQUIRE(r.has_value());
  const Eigen::Matrix3f R = r->T_frame_box.linear();
  CHECK((R.transpose() * R - Eigen::Matrix3f::Identity()).cwiseAbs().maxCoeff() < 1e-5f);
  CHECK(R.determinant() == doctest::Approx(1.0f).epsilon(1e-5));
  // Axes match the true ones up to sign, extents to the sampling.
  for (int a = 0; a < 3; ++a) CHECK(std::abs(R.col(a).dot(T.linear().col(a))) > 0.999f);
  for (int a = 0; a < 3; ++a) CHECK(r->half_extents[a] == doctest::Approx(h[a]).epsilon(1e-4));
  CHECK((r->T_frame_box.translation() - T.translation()).norm() < 1e-4f);
  // Every finite point is inside the fitted box (float test of crop_indices).
  CHECK(crop_indices(pts, *r).size() == pts.size() - 1);
  // The margin grows every half extent.
  const auto g = object_oriented_range(pts, 0.02f);
  REQUIRE(g.has_value());
  for (int a = 0; a < 3; ++a) CHECK(g->half_extents[a] == doctest::Approx(r->half_extents[a] + 0.02f));
  // A single point: a cube of half extent margin around it, identity axes.
  const std::vector<Eigen::Vector3f> one = {{1.0f, 2.0f, 3.0f}};
  const auto c = object_oriented_range(one, 0.05f);
  REQUIRE(c.has_value());
  CHECK(c->T_frame_box.linear() == Eigen::Matrix3f::Identity());
  CHECK(c->T_frame_box.translation() == Eigen::Vector3f(1.0f, 2.0f, 3.0f));
  for (int a = 0; a < 3; ++a) CHECK(c->half_extents[a] == doctest::Approx(0.05f).epsilon(1e-4));
  // Deterministic: same input, same box.
  const auto r2 = object_oriented_range(pts, 0.0f);
  CHECK(r2->T_frame_box.matrix() == r->T_frame_box.matrix());
  CHECK(r2->half_extents == r->half_extents);
}

TEST_CASE("object_oriented_range (up axis): min-area rectangle about a given up") {
  std::mt19937 rng{42};
  const float yaw = 0.35f;
  const Eigen::Isometry3f T = pose(0.0f, 0.0f, yaw, Eigen::Vector3f(0.02f, -0.03f, 0.07f));
  const Eigen::Vector3f h(0.14f, 0.105f, 0.07f);
  const auto pts = box_points(T, h, 2000, rng);
  const auto r = object_oriented_range(pts, 0.01f, Eigen::Vector3f(0.0f, 0.0f, 2.0f));
  REQUIRE(r.has_value());
  const Eigen::Matrix3f R = r->T_frame_box.linear();
  CHECK(R.col(2).isApprox(Eigen::Vector3f::UnitZ(), 1e-6f));
  CHECK(R.determinant() == doctest::Approx(1.0f).epsilon(1e-5));
  const double got_yaw = std::atan2(R(1, 0), R(0, 0));
  CHECK(angle_mod(got_yaw - yaw, std::numbers::pi) < 1e-4);
  CHECK(r->half_extents.x() == doctest::Approx(h.x() + 0.01f).epsilon(1e-4));
  CHECK(r->half_extents.y() == doctest::Approx(h.y() + 0.01f).epsilon(1e-4));
  CHECK(r->half_extents.z() == doctest::Approx(h.z() + 0.01f).epsilon(1e-4));
  CHECK((r->T_frame_box.translation() - T.translation()).norm() < 1e-5f);
  CHECK(crop_indices(pts, *r).size() == pts.size());

  // Collinear and single points do not break the hull.
  const std::vector<Eigen::Vector3f> line = {{0, 0, 0}, {1, 1, 0}, {2, 2, 0.5f}, {0.5f, 0.5f, 0.1f}};
  const auto l = object_oriented_range(line, 0.0f, Eigen::Vector3f::UnitZ());
  REQUIRE(l.has_value());
  CHECK(l->half_extents.x() == doctest::Approx(std::sqrt(2.0f)).epsilon(1e-5));
  CHECK(l->half_extents.y() == doctest::Approx(0.0f).epsilon(1e-5));
  CHECK(l->half_extents.z() == doctest::Approx(0.25f).epsilon(1e-5));
  CHECK(crop_indices(line, *l).size() == line.size());
  const std::vector<Eigen::Vector3f> single = {{0.3f, 0.2f, 0.1f}};
  const auto s = object_oriented_range(single, 0.0f, Eigen::Vector3f::UnitZ());
  REQUIRE(s.has_value());
  CHECK(crop_indices(single, *s).size() == 1);
}

TEST_CASE("synthetic scene: the target object's crop equals a brute-force crop") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(160, 120));
  const pinhole& K = s.cam.intrinsics;
  // Back-project every valid pixel into the camera frame, keeping rgb and pixel index.
  point_cloud cloud_camera;
  std::vector<Eigen::Vector3f> target_camera, target_world;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      const float z = s.depth(u, v);
      if (!(z > 0.0f)) continue;
      const Eigen::Vector3f p = K.unproject({double(u), double(v)}, z).cast<float>();
      cloud_camera.xyz.push_back(p);
      cloud_camera.rgb.push_back(s.rgb(u, v));
      cloud_camera.pixel_index.push_back(static_cast<std::uint32_t>(v * K.width + u));
      if (s.labels(u, v) == 1) {
        target_camera.push_back(p);
        target_world.push_back((s.cam.T_world_camera * p.cast<double>()).cast<float>());
      }
    }
  REQUIRE(target_camera.size() > 300);

  const auto range = object_range(target_camera, 0.01f);
  REQUIRE(range.has_value());
  const auto want = brute_crop(cloud_camera.xyz, *range);
  const auto got = crop_indices(cloud_camera, *range);
  CHECK(got == want);
  const point_cloud obj = crop(cloud_camera, *range);
  CHECK(obj.size() == want.size());
  // Every target pixel is in the crop, and the crop keeps the source pixels.
  std::size_t target_in = 0;
  for (std::size_t j = 0; j < obj.size(); ++j) {
    const std::uint32_t px = obj.pixel_index[j];
    CHECK(obj.rgb[j] == s.rgb.storage()[px]);
    target_in += s.labels.storage()[px] == 1 ? 1u : 0u;
  }
  CHECK(target_in == target_camera.size());

  // In the world frame, the up-axis range recovers the target's yaw (0.35 rad, modulo the
  // box's quarter-turn symmetry) and contains all target points.
  const auto ob = object_oriented_range(target_world, 0.0f, Eigen::Vector3f::UnitZ());
  REQUIRE(ob.has_value());
  const Eigen::Matrix3f R = ob->T_frame_box.linear();
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  CHECK(angle_mod(yaw - 0.35, std::numbers::pi / 2) < 0.05);
  CHECK(ob->half_extents.x() < 0.15f);
  CHECK(ob->half_extents.z() < 0.08f);
  CHECK(crop_indices(target_world, *ob).size() == target_world.size());
}

namespace {

// Every crop kernel this CPU runs, each checked against the portable one; returns the
// portable kernel's indices.
std::vector<std::uint32_t> crop_every_path(const std::vector<Eigen::Vector3f>& pts, const float* lo, const float* hi) {
  const float* xyz = pts.empty() ? nullptr : pts.front().data();
  const std::size_t n = pts.size();
  std::vector<std::uint32_t> a(n);
  a.resize(detail::crop_packed_scalar(xyz, 0, n, lo, hi, a.data(), 0));
  const auto check = [&](const char* path, auto&& kernel) {
    std::vector<std::uint32_t> c(n);
    c.resize(kernel(c.data()));
    INFO(path);
    CHECK(c == a);
  };
  check("dispatched", [&](std::uint32_t* out) { return detail::crop_packed(xyz, n, lo, hi, out); });
#if defined(__SSE2__)
  check("sse2", [&](std::uint32_t* out) { return detail::crop_packed_sse2(xyz, n, lo, hi, out); });
#endif
#ifdef GVLA_CROP_HAS_AVX2_PATH
  if (detail::crop_cpu_path() >= 1)
    check("avx2", [&](std::uint32_t* out) { return detail::crop_packed_avx2<false>(xyz, n, lo, hi, out); });
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi2") && __builtin_cpu_supports("popcnt"))
    check("avx2 pext", [&](std::uint32_t* out) { return detail::crop_packed_avx2<true>(xyz, n, lo, hi, out); });
#if GVLA_DETAIL_AVX512
  if (detail::crop_cpu_path() == 3)
    check("avx512", [&](std::uint32_t* out) { return detail::crop_packed_avx512(xyz, n, lo, hi, out); });
#endif
#endif
  return a;
}

}  // namespace

TEST_CASE("crop kernels: the portable and the vectorised paths agree") {
  std::mt19937 rng{42};
  const auto pts = random_cloud(1237, rng);
  const float lo[3] = {-0.5f, -0.6f, -0.7f}, hi[3] = {0.5f, 0.4f, 0.3f};
  const Eigen::AlignedBox3f box(Eigen::Vector3f(lo[0], lo[1], lo[2]), Eigen::Vector3f(hi[0], hi[1], hi[2]));
  CHECK(crop_every_path(pts, lo, hi) == brute_crop(pts, box));
}

// A cloud in pixel order keeps runs of points between long stretches with none inside, so
// most 8- and 16-point steps keep nothing (the kernels store nothing for them) and the
// others keep a run's start, end or middle, or a single point.
TEST_CASE("crop kernels: runs of inside points between empty steps, every path") {
  const float lo[3] = {-0.1f, -0.1f, -0.1f}, hi[3] = {0.1f, 0.1f, 0.1f};
  const Eigen::AlignedBox3f box(Eigen::Vector3f(lo[0], lo[1], lo[2]), Eigen::Vector3f(hi[0], hi[1], hi[2]));
  std::mt19937 rng{11};
  for (const std::size_t n : {std::size_t{1}, std::size_t{15}, std::size_t{16}, std::size_t{17}, std::size_t{64},
                              std::size_t{1000}, std::size_t{4099}}) {
    for (const int pattern : {0, 1, 2, 3, 4, 5}) {
      std::vector<Eigen::Vector3f> pts(n);
      std::size_t i = 0;
      // 0: nothing inside, 1: all inside, 2: runs and gaps of 1-40, 3: single points far
      // apart, 4 / 5: runs and gaps of 1-90 starting outside / inside
      bool in = pattern == 1 || pattern == 5;
      while (i < n) {
        const std::size_t len = pattern <= 1 ? n : pattern == 2 ? 1 + rng() % 40 : pattern == 3 ? 1 : 1 + rng() % 90;
        for (std::size_t j = 0; j < len && i < n; ++j, ++i) {
          Eigen::Vector3f p = Eigen::Vector3f::Zero();
          // outside on one axis only (each in turn), so each bound's test decides
          if (!in) p[static_cast<Eigen::Index>(i % 3)] = (i % 2) ? 0.5f : -0.5f;
          pts[i] = p;
        }
        if (pattern >= 2) in = pattern == 3 ? (rng() % 37 == 0) : !in;
      }
      if (pattern >= 2) pts.back() = Eigen::Vector3f::Zero();  // the cloud's last point inside
      INFO("n = " << n << ", pattern " << pattern);
      const auto want = brute_crop(pts, box);
      CHECK(crop_every_path(pts, lo, hi) == want);
      CHECK(crop_indices(pts, box) == want);
      point_cloud pc;
      pc.xyz = pts;
      const point_cloud out = crop(pc, box);
      REQUIRE(out.size() == want.size());
      for (std::size_t j = 0; j < want.size(); ++j) CHECK(out.xyz[j] == pts[want[j]]);
    }
  }
}

TEST_CASE("crop kernels: NaN, infinite and on-the-bound coordinates, every path") {
  std::mt19937 rng{9};
  auto pts = random_cloud(1000, rng);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  const float lo[3] = {-0.5f, -0.6f, -0.7f}, hi[3] = {0.5f, 0.4f, 0.3f};
  for (std::size_t i = 0; i < pts.size(); i += 7) pts[i][static_cast<Eigen::Index>(i % 3)] = (i % 2) ? nan : inf;
  for (std::size_t i = 3; i < pts.size(); i += 11) pts[i] = Eigen::Vector3f(lo[0], hi[1], lo[2]);  // closed box: inside
  const auto a = crop_every_path(pts, lo, hi);
  const Eigen::AlignedBox3f box(Eigen::Vector3f(lo[0], lo[1], lo[2]), Eigen::Vector3f(hi[0], hi[1], hi[2]));
  CHECK(a == brute_crop(pts, box));
  point_cloud pc;
  pc.xyz = pts;
  const point_cloud out = crop(pc, box);  // xyz only
  REQUIRE(out.size() == a.size());
  for (std::size_t j = 0; j < a.size(); ++j) CHECK(out.xyz[j] == pts[a[j]]);
}

TEST_CASE("crop / crop_indices (AABB): the owning calls equal brute force at every size") {
  std::mt19937 rng{5};
  for (const std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{2047}, std::size_t{2048}, std::size_t{2049},
                              std::size_t{6000}}) {
    point_cloud pc;
    pc.xyz = random_cloud(n, rng);
    for (std::size_t i = 0; i < n; ++i) pc.pixel_index.push_back(static_cast<std::uint32_t>(7 * i));
    const Eigen::AlignedBox3f box(Eigen::Vector3f(-0.5f, -0.4f, -0.6f), Eigen::Vector3f(0.3f, 0.5f, 0.2f));
    const auto want = brute_crop(pc.xyz, box);
    CHECK(crop_indices(pc.xyz, box) == want);
    Eigen::Matrix3Xf m(3, static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) m.col(static_cast<Eigen::Index>(i)) = pc.xyz[i];
    CHECK(crop_indices(m, box) == want);  // the traits path
    const point_cloud out = crop(pc, box);
    REQUIRE(out.size() == want.size());
    REQUIRE(out.pixel_index.size() == want.size());
    CHECK_FALSE(out.has_rgb());
    for (std::size_t j = 0; j < want.size(); ++j) {
      CHECK(out.xyz[j] == pc.xyz[want[j]]);
      CHECK(out.pixel_index[j] == 7 * want[j]);
    }
    point_cloud bare;  // xyz only
    bare.xyz = pc.xyz;
    const point_cloud out_bare = crop(bare, box);
    REQUIRE(out_bare.size() == want.size());
    CHECK_FALSE(out_bare.has_pixel_index());
    for (std::size_t j = 0; j < want.size(); ++j) CHECK(out_bare.xyz[j] == pc.xyz[want[j]]);
  }
}
