// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/kdtree.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <thread>
#include <vector>

using namespace gvla;

namespace {

using gvla::test::inf_f;
using gvla::test::nan_f;

// The facade's documented distance: float, summed x, y, z in order.
float d2_of(const Eigen::Vector3f& q, const Eigen::Vector3f& p) {
  float s = 0.0f;
  for (int d = 0; d < 3; ++d) {
    const float t = q[d] - p[d];
    s += t * t;
  }
  return s;
}

bool finite(const Eigen::Vector3f& p) { return p.allFinite(); }

// Brute force: every finite point sorted by (d2, index).
std::vector<neighbor> brute_all(const std::vector<Eigen::Vector3f>& pts, const Eigen::Vector3f& q) {
  std::vector<std::pair<float, std::uint32_t>> v;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (finite(pts[i])) v.emplace_back(d2_of(q, pts[i]), static_cast<std::uint32_t>(i));
  std::sort(v.begin(), v.end());
  std::vector<neighbor> out;
  for (const auto& [d2, i] : v) out.push_back({i, std::sqrt(d2)});
  return out;
}

std::vector<neighbor> brute_knn(const std::vector<Eigen::Vector3f>& pts, const Eigen::Vector3f& q, std::size_t k) {
  auto all = brute_all(pts, q);
  all.resize(std::min(k, all.size()));
  return all;
}

std::vector<neighbor> brute_radius(const std::vector<Eigen::Vector3f>& pts, const Eigen::Vector3f& q, float r) {
  std::vector<std::pair<float, std::uint32_t>> v;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (finite(pts[i]) && d2_of(q, pts[i]) <= r * r) v.emplace_back(d2_of(q, pts[i]), static_cast<std::uint32_t>(i));
  std::sort(v.begin(), v.end());
  std::vector<neighbor> out;
  for (const auto& [d2, i] : v) out.push_back({i, std::sqrt(d2)});
  return out;
}

std::vector<Eigen::Vector3f> uniform_cloud(std::size_t n, std::mt19937& rng, float lo = 0.0f, float hi = 1.0f) {
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<Eigen::Vector3f> pts(n);
  for (auto& p : pts) p = Eigen::Vector3f(u(rng), u(rng), u(rng));
  return pts;
}

// Points on a 0.25 m grid (exactly representable), with duplicates: many exact ties.
std::vector<Eigen::Vector3f> grid_cloud() {
  std::vector<Eigen::Vector3f> pts;
  for (int x = 0; x < 6; ++x)
    for (int y = 0; y < 5; ++y)
      for (int z = 0; z < 4; ++z) pts.emplace_back(0.25f * x, 0.25f * y, 0.25f * z);
  const std::size_t n = pts.size();
  for (std::size_t i = 0; i < n; i += 7) pts.push_back(pts[i]);  // duplicates at higher indices
  return pts;
}

}  // namespace

TEST_CASE("kdtree: knn equals brute force on random clouds (several leaf sizes, k > size)") {
  std::mt19937 rng{42};
  const auto pts = uniform_cloud(3000, rng);
  const auto queries = uniform_cloud(60, rng, -0.2f, 1.2f);
  for (const std::size_t leaf : {std::size_t{1}, std::size_t{3}, std::size_t{10}, std::size_t{64}}) {
    const kdtree tree(pts, leaf);
    REQUIRE(tree.size() == pts.size());
    CHECK(tree.skipped() == 0);
    for (const auto& q : queries)
      for (const std::size_t k : {std::size_t{1}, std::size_t{2}, std::size_t{16}, std::size_t{100}}) {
        const auto got = tree.knn(q, k);
        const auto want = brute_knn(pts, q, k);
        REQUIRE(got.size() == want.size());
        CHECK(got == want);
      }
  }
  // k larger than the cloud: every point, sorted.
  std::vector<Eigen::Vector3f> small(pts.begin(), pts.begin() + 37);
  const kdtree t2(small);
  const auto got = t2.knn(queries[0], 100);
  CHECK(got.size() == 37);
  CHECK(got == brute_knn(small, queries[0], 100));
}

TEST_CASE("kdtree: knn ties (equal distances, duplicate points) resolve to the lower index") {
  const auto pts = grid_cloud();
  const kdtree tree(pts, 2);
  const std::vector<Eigen::Vector3f> queries = {
      {0.25f, 0.25f, 0.25f}, {0.125f, 0.125f, 0.125f}, {0.0f, 0.0f, 0.0f}, {0.5f, 0.375f, 0.25f}, {1.25f, 1.0f, 0.75f}};
  for (const auto& q : queries)
    for (std::size_t k = 1; k <= 30; ++k) CHECK(tree.knn(q, k) == brute_knn(pts, q, k));
  // The cube centre is equidistant from 8 grid points: the 8 lowest-index ones come first.
  const auto eight = tree.knn({0.125f, 0.125f, 0.125f}, 8);
  REQUIRE(eight.size() == 8);
  for (const auto& n : eight) CHECK(n.distance == doctest::Approx(std::sqrt(3.0f) * 0.125f));
  CHECK(std::is_sorted(eight.begin(), eight.end(), [](const neighbor& a, const neighbor& b) { return a.index < b.index; }));
  // A duplicated point: the original (lower index) first, then its duplicate, both at 0.
  const auto two = tree.knn(pts[0], 2);
  REQUIRE(two.size() == 2);
  CHECK(two[0] == neighbor{0, 0.0f});
  CHECK(two[1] == neighbor{120, 0.0f});
}

TEST_CASE("kdtree: identical points and tiny leaves do not hang; ties by index") {
  std::vector<Eigen::Vector3f> same(200, Eigen::Vector3f(0.1f, 0.2f, 0.3f));
  const kdtree tree(same, 1);
  const auto nn = tree.knn({0.0f, 0.0f, 0.0f}, 5);
  REQUIRE(nn.size() == 5);
  for (std::uint32_t i = 0; i < 5; ++i) CHECK(nn[i].index == i);
  std::vector<neighbor> hits;
  CHECK(tree.radius({0.1f, 0.2f, 0.3f}, 0.0f, hits) == 200);
  CHECK(hits.front().index == 0);
  CHECK(hits.back().index == 199);
}

TEST_CASE("kdtree: radius equals brute force; points exactly at r are included") {
  std::mt19937 rng{42};
  const auto pts = uniform_cloud(4000, rng);
  const auto queries = uniform_cloud(50, rng);
  const kdtree tree(pts);
  std::vector<neighbor> hits;
  for (const auto& q : queries)
    for (const float r : {0.0f, 0.01f, 0.05f, 0.2f}) {
      const std::size_t n = tree.radius(q, r, hits);
      const auto want = brute_radius(pts, q, r);
      CHECK(n == want.size());
      CHECK(hits == want);
      // Unsorted: the same set.
      tree.radius(q, r, hits, false);
      std::sort(hits.begin(), hits.end(), [](const neighbor& a, const neighbor& b) {
        return a.distance < b.distance || (a.distance == b.distance && a.index < b.index);
      });
      CHECK(hits == want);
    }

  const auto grid = grid_cloud();
  const kdtree gt(grid, 3);
  const Eigen::Vector3f q(0.5f, 0.5f, 0.25f);  // a grid point
  for (const float r : {0.25f, 0.5f, 0.75f}) {
    gt.radius(q, r, hits);
    CHECK(hits == brute_radius(grid, q, r));
  }
  // r = 0.25: the point itself and its 6 axis neighbours (exactly at r), plus duplicates.
  gt.radius(q, 0.25f, hits);
  std::size_t at_r = 0;
  for (const auto& h : hits) at_r += h.distance == 0.25f ? 1u : 0u;
  CHECK(at_r >= 6);
  // Just below r the axis neighbours drop out.
  gt.radius(q, std::nextafter(0.25f, 0.0f), hits);
  for (const auto& h : hits) CHECK(h.distance == 0.0f);
}

TEST_CASE("kdtree: nearest and any_within equal brute force") {
  std::mt19937 rng{42};
  const auto pts = uniform_cloud(2500, rng);
  const auto queries = uniform_cloud(200, rng, -0.5f, 1.5f);
  const kdtree tree(pts);
  for (const auto& q : queries) {
    const auto nn = tree.nearest(q);
    REQUIRE(nn.has_value());
    CHECK(*nn == brute_knn(pts, q, 1).front());
    for (const float r : {0.0f, 0.01f, 0.03f, 0.1f, 0.5f}) CHECK(tree.any_within(q, r) == !brute_radius(pts, q, r).empty());
  }
  // Exactly at r counts.
  const auto grid = grid_cloud();
  const kdtree gt(grid);
  CHECK(gt.any_within({0.25f, 0.25f, 0.375f}, 0.125f));
  CHECK_FALSE(gt.any_within({0.25f, 0.25f, 0.375f}, std::nextafter(0.125f, 0.0f)));
}

TEST_CASE("kdtree: non-finite points are skipped and never returned; indices stay original") {
  std::mt19937 rng{42};
  auto pts = uniform_cloud(1500, rng);
  for (std::size_t i = 0; i < pts.size(); i += 11) pts[i].x() = nan_f;
  for (std::size_t i = 5; i < pts.size(); i += 17) pts[i].z() = -inf_f;
  pts[1].y() = inf_f;
  std::size_t bad = 0;
  for (const auto& p : pts) bad += p.allFinite() ? 0u : 1u;

  const auto queries = uniform_cloud(40, rng);
  auto check_tree = [&](const auto& tree) {
    CHECK(tree.size() == pts.size() - bad);
    CHECK(tree.skipped() == bad);
    std::vector<neighbor> hits;
    for (const auto& q : queries) {
      CHECK(tree.knn(q, 10) == brute_knn(pts, q, 10));
      tree.radius(q, 0.1f, hits);
      CHECK(hits == brute_radius(pts, q, 0.1f));
      for (const auto& h : hits) CHECK(pts[h.index].allFinite());
    }
    // Every finite point is reachable with r = inf.
    tree.radius(queries[0], inf_f, hits);
    CHECK(hits.size() == pts.size() - bad);
  };
  check_tree(kdtree(pts));  // packed path (copies the finite points)

  std::vector<Eigen::Vector3d> pd;
  for (const auto& p : pts) pd.push_back(p.cast<double>());
  check_tree(kdtree(pd));  // traits path

  point_cloud pc;
  pc.xyz = pts;
  check_tree(kdtree(pc));

  Eigen::Matrix3Xf m(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) m.col(static_cast<Eigen::Index>(i)) = pts[i];
  check_tree(kdtree(m));
}

TEST_CASE("kdtree: empty and all-invalid clouds answer nothing") {
  const std::vector<Eigen::Vector3f> empty;
  const std::vector<Eigen::Vector3f> all_nan(50, Eigen::Vector3f(nan_f, 0.0f, 0.0f));
  for (const auto* c : {&empty, &all_nan}) {
    const kdtree tree(*c);
    CHECK(tree.size() == 0);
    CHECK(tree.empty());
    CHECK(tree.knn({0, 0, 0}, 5).empty());
    std::vector<neighbor> hits(3);
    CHECK(tree.radius({0, 0, 0}, 1.0f, hits) == 0);
    CHECK(hits.empty());
    CHECK_FALSE(tree.nearest({0, 0, 0}).has_value());
    CHECK_FALSE(tree.any_within({0, 0, 0}, inf_f));
  }
  CHECK(kdtree(all_nan).skipped() == 50);
}

TEST_CASE("kdtree: degenerate queries give no results, never UB") {
  std::mt19937 rng{42};
  const auto pts = uniform_cloud(500, rng);
  const kdtree tree(pts);
  const Eigen::Vector3f q(0.5f, 0.5f, 0.5f);
  std::vector<neighbor> hits{{1, 1.0f}};
  // k = 0
  CHECK(tree.knn(q, 0).empty());
  std::vector<neighbor> buf(4, neighbor{7, 7.0f});
  CHECK(tree.knn(q, 0, std::span<neighbor>(buf)) == 0);
  CHECK(buf[0] == neighbor{7, 7.0f});  // untouched
  // negative / NaN radius
  CHECK(tree.radius(q, -0.1f, hits) == 0);
  CHECK(hits.empty());
  CHECK(tree.radius(q, nan_f, hits) == 0);
  CHECK(tree.radius(q, -inf_f, hits) == 0);
  CHECK_FALSE(tree.any_within(q, -1.0f));
  CHECK_FALSE(tree.any_within(q, nan_f));
  // non-finite query
  for (const Eigen::Vector3f& bad : {Eigen::Vector3f(nan_f, 0, 0), Eigen::Vector3f(0, inf_f, 0), Eigen::Vector3f(0, 0, -inf_f)}) {
    CHECK(tree.knn(bad, 3).empty());
    CHECK(tree.radius(bad, 1.0f, hits) == 0);
    CHECK_FALSE(tree.nearest(bad).has_value());
    CHECK_FALSE(tree.any_within(bad, inf_f));
  }
  // r = +inf (or r * r overflowing float): everything, sorted.
  CHECK(tree.radius(q, inf_f, hits) == pts.size());
  CHECK(hits == brute_all(pts, q));
  CHECK(tree.radius(q, 1e20f, hits) == pts.size());
  CHECK(tree.any_within(q, 1e20f));
}

TEST_CASE("kdtree: programmer errors throw std::invalid_argument") {
  std::mt19937 rng{42};
  const auto pts = uniform_cloud(100, rng);
  CHECK_THROWS_AS(kdtree(pts, 0), std::invalid_argument);
  const kdtree tree(pts);
  std::vector<neighbor> small(3);
  CHECK_THROWS_AS(static_cast<void>(tree.knn({0, 0, 0}, 4, std::span<neighbor>(small))), std::invalid_argument);
  // A span of exactly min(k, size) is enough; k beyond size needs only size entries.
  CHECK(tree.knn({0, 0, 0}, 3, std::span<neighbor>(small)) == 3);
  std::vector<neighbor> all(100);
  CHECK(tree.knn({0, 0, 0}, 1000, std::span<neighbor>(all)) == 100);
}

TEST_CASE("kdtree: movable, queries follow the move; moved-from is empty") {
  std::mt19937 rng{42};
  const auto pts = uniform_cloud(300, rng);
  kdtree a(pts);
  const auto before = a.knn({0.3f, 0.3f, 0.3f}, 5);
  kdtree b(std::move(a));
  CHECK(b.knn({0.3f, 0.3f, 0.3f}, 5) == before);
  CHECK(a.size() == 0);  // NOLINT(bugprone-use-after-move): documented moved-from state
  CHECK(a.knn({0.3f, 0.3f, 0.3f}, 5).empty());
  std::vector<neighbor> hits;
  CHECK(a.radius({0.3f, 0.3f, 0.3f}, 1.0f, hits) == 0);
  CHECK_FALSE(a.any_within({0.3f, 0.3f, 0.3f}, 1.0f));
  static_assert(!std::is_copy_constructible_v<kdtree<std::vector<Eigen::Vector3f>>>);
  static_assert(std::is_nothrow_move_constructible_v<kdtree<std::vector<Eigen::Vector3f>>>);
}

TEST_CASE("kdtree: every point of a packed cloud finds itself at distance 0") {
  std::mt19937 rng{42};
  auto pts = uniform_cloud(200, rng);
  const kdtree tree(pts);
  const auto nn0 = tree.nearest(pts[17]);
  REQUIRE(nn0.has_value());
  CHECK(nn0->index == 17);
  CHECK(nn0->distance == 0.0f);
}

TEST_CASE("kdtree: spans of points, and concurrent const queries agree with serial ones") {
  std::mt19937 rng{42};
  const auto pts = uniform_cloud(5000, rng);
  const auto queries = uniform_cloud(400, rng);
  const std::span<const Eigen::Vector3f> view(pts);
  const kdtree tree(view);
  std::vector<std::vector<neighbor>> serial;
  for (const auto& q : queries) serial.push_back(tree.knn(q, 8));
  CHECK(serial[3] == brute_knn(pts, queries[3], 8));
  std::vector<std::vector<neighbor>> par(queries.size());
  auto work = [&](std::size_t begin) {
    std::vector<neighbor> hits;
    for (std::size_t i = begin; i < queries.size(); i += 2) {
      par[i] = tree.knn(queries[i], 8);
      tree.radius(queries[i], 0.05f, hits);
    }
  };
  std::thread t0(work, 0), t1(work, 1);
  t0.join();
  t1.join();
  CHECK(par == serial);
}
