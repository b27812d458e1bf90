// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/point_grid.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <span>
#include <vector>

using namespace gvla;

namespace {

using cloud = std::vector<Eigen::Vector3f>;

Eigen::Matrix3d grid_test_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

// Closed oriented box membership, by the formula of `visit_box`'s contract.
bool in_box(const Eigen::Matrix3d& R, const Eigen::Vector3d& c, const Eigen::Vector3d& h, const Eigen::Vector3f& p) {
  const Eigen::Vector3d q = R.transpose() * (p.cast<double>() - c);
  return std::abs(q.x()) <= h.x() && std::abs(q.y()) <= h.y() && std::abs(q.z()) <= h.z();
}

}  // namespace

TEST_CASE("point_grid: build keeps every finite point once, counts the rest") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<float> u(-0.3f, 0.3f);
  cloud pts;
  for (int i = 0; i < 5000; ++i) pts.emplace_back(u(rng), u(rng), u(rng));
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  pts.emplace_back(nan, 0.0f, 0.0f);
  pts.emplace_back(0.0f, inf, 0.0f);
  const point_grid g = point_grid::build(pts, 0.02);
  CHECK(g.size() == 5000);
  CHECK(g.skipped() == 2);
  CHECK(g.clipped() == 0);
  CHECK(g.cell_m() == doctest::Approx(0.02));
  auto key = [](const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
    return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
  };
  cloud stored(g.points().begin(), g.points().end()), finite(pts.begin(), pts.begin() + 5000);
  std::sort(stored.begin(), stored.end(), key);
  std::sort(finite.begin(), finite.end(), key);
  CHECK(stored == finite);
}

TEST_CASE("point_grid: the keep box clips points outside it") {
  const cloud pts{{0.0f, 0.0f, 0.0f}, {0.5f, 0.0f, 0.0f}, {0.125f, 0.125f, 0.125f}, {-0.25f, 0.0f, 0.0f}};
  const Eigen::AlignedBox3d keep(Eigen::Vector3d::Constant(-0.125), Eigen::Vector3d::Constant(0.125));
  const point_grid g = point_grid::build(pts, 0.05, keep);
  CHECK(g.size() == 2);  // the box is closed: (0.125, 0.125, 0.125) stays
  CHECK(g.clipped() == 2);
  CHECK(g.skipped() == 0);
}

TEST_CASE("point_grid: the keep box keeps exactly the points a double comparison keeps") {
  // Box faces at doubles between floats, on floats, at +-inf, past the float range and the
  // empty box; points at every face's float neighbours, infinities and NaN.
  const double faces[] = {0.1, -0.1, 0.25, 1.0 / 3.0, -2.0 / 3.0, 1e-300, 0.0};
  std::mt19937 rng{7};
  std::vector<Eigen::AlignedBox3d> boxes;
  const double inf = std::numeric_limits<double>::infinity(), dmax = std::numeric_limits<double>::max();
  for (int t = 0; t < 40; ++t) {
    Eigen::Vector3d lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[a] = faces[rng() % 7];
      hi[a] = lo[a] + 0.25 * static_cast<double>(rng() % 3);
    }
    boxes.emplace_back(lo, hi);
  }
  boxes.emplace_back(Eigen::Vector3d::Constant(-inf), Eigen::Vector3d::Constant(inf));
  boxes.emplace_back(Eigen::Vector3d::Constant(-dmax), Eigen::Vector3d::Constant(dmax));
  boxes.emplace_back(Eigen::Vector3d::Constant(1e300), Eigen::Vector3d::Constant(2e300));
  boxes.emplace_back();  // empty: min > max
  std::vector<float> values{std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                            std::numeric_limits<float>::max(), -std::numeric_limits<float>::max()};
  for (const double f : faces)
    for (const double g : {f, f + 0.25, f + 0.5}) {
      const float c = static_cast<float>(g);
      values.insert(values.end(), {c, std::nextafter(c, 1.0f), std::nextafter(c, -1.0f)});
    }
  cloud pts;
  for (int i = 0; i < 4000; ++i)
    pts.emplace_back(values[rng() % values.size()], values[rng() % values.size()], values[rng() % values.size()]);
  pts.emplace_back(std::numeric_limits<float>::quiet_NaN(), 0.1f, 0.1f);
  for (const auto& box : boxes) {
    std::size_t expect = 0, non_finite = 0;
    for (const auto& p : pts) {
      if (!p.allFinite()) {
        ++non_finite;
        continue;
      }
      const Eigen::Vector3d q = p.cast<double>();
      expect += (q.array() >= box.min().array()).all() && (q.array() <= box.max().array()).all() ? 1 : 0;
    }
    const point_grid g = point_grid::build(pts, 0.05, box);
    CHECK(g.size() == expect);
    CHECK(g.skipped() == non_finite);
    CHECK(g.clipped() == pts.size() - non_finite - expect);
  }
}

TEST_CASE("point_grid: empty and all-non-finite clouds give an empty grid that visits nothing") {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (const cloud& pts : {cloud{}, cloud{{nan, nan, nan}}}) {
    const point_grid g = point_grid::build(pts, 0.01);
    CHECK(g.empty());
    CHECK(g.skipped() == pts.size());
    int visited = 0;
    CHECK_FALSE(g.visit_box(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(1.0),
                            [&](const Eigen::Vector3f&) { return ++visited, false; }));
    CHECK(visited == 0);
  }
}

TEST_CASE("point_grid: far outliers coarsen the grid instead of exploding it") {
  const cloud pts{{0.025f, 0.0f, -0.03f}, {1e6f, -1e6f, 1e6f}, {-1e6f, 1e6f, -1e6f}};
  const point_grid g = point_grid::build(pts, 0.01);
  CHECK(g.size() == 3);
  CHECK(g.cell_m() > 1000.0);
  int hits = 0;
  g.visit_box(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.025, 0.0, -0.03), Eigen::Vector3d::Constant(0.001),
              [&](const Eigen::Vector3f& p) { return hits += in_box(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.025, 0.0, -0.03), Eigen::Vector3d::Constant(0.001), p), false; });
  CHECK(hits == 1);
}

TEST_CASE("point_grid: visit_box visits every point of the box (brute-force oracle), each once") {
  std::mt19937 rng{7};
  std::uniform_real_distribution<double> u(-0.2, 0.2), uh(0.0, 0.05);
  cloud pts;
  for (int i = 0; i < 20000; ++i) pts.emplace_back(float(u(rng)), float(u(rng)), float(u(rng)));
  // Points exactly on cell borders and on box faces too.
  for (int i = -10; i <= 10; ++i) pts.emplace_back(0.01f * float(i), 0.0f, 0.0f);
  for (const double cell : {0.005, 0.02, 0.1}) {
    const point_grid g = point_grid::build(pts, cell);
    for (int k = 0; k < 300; ++k) {
      Eigen::Matrix3d R = k % 3 == 0 ? Eigen::Matrix3d::Identity() : grid_test_rotation(rng);
      if (k % 7 == 0) R = Eigen::AngleAxisd(0.5 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix();  // vertical axis
      const Eigen::Vector3d c(u(rng), u(rng), u(rng));
      const Eigen::Vector3d h(uh(rng), uh(rng), k % 5 == 0 ? 0.0 : uh(rng));
      std::size_t want = 0;
      for (const auto& p : pts) want += in_box(R, c, h, p) ? 1 : 0;
      std::size_t got = 0, visited = 0;
      const bool stopped = g.visit_box(R, c, h, [&](const Eigen::Vector3f& p) {
        ++visited;
        got += in_box(R, c, h, p) ? 1 : 0;
        return false;
      });
      CHECK_FALSE(stopped);
      CHECK(got == want);
      CHECK(visited <= g.size());
    }
  }
}

TEST_CASE("point_grid: visit_box stops when the callback says so") {
  cloud pts;
  for (int i = 0; i < 100; ++i) pts.emplace_back(0.001f * float(i), 0.0f, 0.0f);
  const point_grid g = point_grid::build(pts, 0.01);
  int visited = 0;
  CHECK(g.visit_box(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(1.0),
                    [&](const Eigen::Vector3f&) { return ++visited == 5; }));
  CHECK(visited == 5);
}

TEST_CASE("point_grid: visit_box_runs hands over the points of visit_box, in order, as runs") {
  std::mt19937 rng{9};
  std::uniform_real_distribution<float> u(-0.2f, 0.2f);
  cloud pts;
  for (int i = 0; i < 4000; ++i) pts.emplace_back(u(rng), u(rng), u(rng));
  const point_grid g = point_grid::build(pts, 0.03);
  std::uniform_real_distribution<double> c(-0.2, 0.2), h(0.0, 0.08);
  for (int t = 0; t < 50; ++t) {
    const Eigen::Matrix3d R = grid_test_rotation(rng);
    const Eigen::Vector3d centre(c(rng), c(rng), c(rng)), half(h(rng), h(rng), h(rng));
    cloud one, runs;
    std::size_t nruns = 0;
    g.visit_box(R, centre, half, [&](const Eigen::Vector3f& p) { return one.push_back(p), false; });
    g.visit_box_runs(R, centre, half, [&](std::span<const Eigen::Vector3f> run) {
      CHECK_FALSE(run.empty());
      ++nruns;
      runs.insert(runs.end(), run.begin(), run.end());
      return false;
    });
    CHECK(one == runs);
    // Stopping in the first run stops the visit.
    std::size_t calls = 0;
    const bool stopped = g.visit_box_runs(R, centre, half, [&](std::span<const Eigen::Vector3f>) { return ++calls, true; });
    CHECK(stopped == (nruns > 0));
    CHECK(calls == (nruns > 0 ? 1u : 0u));
  }
}
