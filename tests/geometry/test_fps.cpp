// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/fps.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <random>
#include <set>
#include <span>
#include <vector>

using namespace gvla;

namespace {

/// Textbook FPS: squared float distances, ties -> lowest index, picked points excluded.
std::vector<std::uint32_t> naive_fps(const std::vector<Eigen::Vector3f>& p, std::size_t k, std::size_t start) {
  std::vector<std::uint32_t> out{static_cast<std::uint32_t>(start)};
  std::vector<bool> taken(p.size(), false);
  taken[start] = true;
  while (out.size() < k) {
    float best = -1.0f;
    std::size_t arg = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      if (taken[i]) continue;
      float d = std::numeric_limits<float>::infinity();
      for (const std::uint32_t j : out) {
        const Eigen::Vector3f e = p[i] - p[j];
        d = std::min(d, e.x() * e.x() + e.y() * e.y() + e.z() * e.z());
      }
      if (d > best) {
        best = d;
        arg = i;
      }
    }
    taken[arg] = true;
    out.push_back(static_cast<std::uint32_t>(arg));
  }
  return out;
}

}  // namespace

TEST_CASE("fps: equals the textbook algorithm, ties to the lowest index") {
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (const std::size_t n : {1u, 2u, 7u, 33u, 500u, 2001u}) {
    std::vector<Eigen::Vector3f> pts(n);
    for (auto& p : pts) p = Eigen::Vector3f(u(rng), u(rng), u(rng));
    // A grid part makes exact ties.
    for (std::size_t i = 0; i < n / 3; ++i) pts[i] = Eigen::Vector3f(float(i % 4), float((i / 4) % 4), 0.0f);
    for (const std::size_t k : {std::size_t{1}, std::size_t{3}, std::size_t{8}, n}) {
      if (k > n || k > 200) continue;
      const std::size_t start = (n * 7) / 11;
      auto got = farthest_point_sampling(pts, k, start);
      REQUIRE(got);
      CHECK(*got == naive_fps(pts, k, start));
    }
  }
}

TEST_CASE("fps: every cloud type gives the same picks") {
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Eigen::Vector3f> v(300);
  for (auto& p : v) p = Eigen::Vector3f(u(rng), u(rng), u(rng));
  const auto want = farthest_point_sampling(v, 10, 5).value();
  point_cloud pc;
  pc.xyz = v;
  CHECK(farthest_point_sampling(pc, 10, 5).value() == want);
  Eigen::Matrix3Xf m(3, 300);
  for (int i = 0; i < 300; ++i) m.col(i) = v[static_cast<std::size_t>(i)];
  CHECK(farthest_point_sampling(m, 10, 5).value() == want);
  std::vector<Eigen::Vector3d> vd;
  for (const auto& p : v) vd.push_back(p.cast<double>());
  CHECK(farthest_point_sampling(vd, 10, 5).value() == want);
  CHECK(farthest_point_sampling(std::span<const Eigen::Vector3f>(v), 10, 5).value() == want);
}

TEST_CASE("fps: duplicates still give distinct indices") {
  const std::vector<Eigen::Vector3f> same(6, Eigen::Vector3f(1, 2, 3));
  auto r = farthest_point_sampling(same, 6, 2);
  REQUIRE(r);
  CHECK(*r == std::vector<std::uint32_t>{2, 0, 1, 3, 4, 5});
  const std::set<std::uint32_t> uniq(r->begin(), r->end());
  CHECK(uniq.size() == 6);
}

TEST_CASE("fps: bad inputs") {
  std::vector<Eigen::Vector3f> pts(5, Eigen::Vector3f::Zero());
  for (int i = 0; i < 5; ++i) pts[static_cast<std::size_t>(i)].x() = float(i);
  CHECK(farthest_point_sampling(pts, 0).value().empty());
  CHECK(farthest_point_sampling(pts, 6).error().code == core_errc::too_few_points);
  CHECK(farthest_point_sampling(std::vector<Eigen::Vector3f>{}, 1).error().code == core_errc::too_few_points);
  CHECK(farthest_point_sampling(pts, 2, 5).error().code == core_errc::out_of_range);
  pts[3].y() = std::numeric_limits<float>::quiet_NaN();
  auto e = farthest_point_sampling(pts, 2);
  REQUIRE_FALSE(e);
  CHECK(e.error().code == core_errc::invalid_argument);
  CHECK(e.error().index == std::optional<std::size_t>{3});
  pts[3].y() = std::numeric_limits<float>::infinity();
  CHECK(farthest_point_sampling(pts, 2).error().code == core_errc::invalid_argument);
}

TEST_CASE("fps: the baseline pass equals the dispatched pass") {
  std::mt19937 rng(42);
  std::uniform_int_distribution<int> u(-3, 3);  // many exact ties
  detail::fps_state a;
  for (int i = 0; i < 1003; ++i) {
    a.x.push_back(float(u(rng)));
    a.y.push_back(float(u(rng)));
    a.z.push_back(float(u(rng)));
  }
  a.dist.assign(a.x.size(), std::numeric_limits<float>::infinity());
  detail::fps_state b = a;
  std::size_t qa = 17, qb = 17;
  for (int k = 0; k < 12; ++k) {
    a.dist[qa] = -1.0f;
    b.dist[qb] = -1.0f;
    qa = detail::fps_pass_default(a, qa);
#if GVLA_DETAIL_X86_DISPATCH
    qb = detail::fps_pass(b, qb, detail::cpu_has_avx2());
#else
    qb = detail::fps_pass(b, qb, false);
#endif
    CHECK(qa == qb);
    CHECK(a.dist == b.dist);
  }
}

TEST_CASE("fps: the fused first pass equals copy + one pass, in both builds") {
  // Returns the state and pick of the unfused reference: copy, dist = inf, dist[q] = -1, one pass.
  auto reference = [](const std::vector<Eigen::Vector3f>& pts, std::size_t q) {
    detail::fps_state s;
    for (const auto& p : pts) {
      s.x.push_back(p.x());
      s.y.push_back(p.y());
      s.z.push_back(p.z());
    }
    s.dist.assign(pts.size(), std::numeric_limits<float>::infinity());
    s.dist[q] = -1.0f;
    const std::size_t arg = detail::fps_pass_default(s, q);
    return std::make_pair(s, arg);
  };
  auto fused = [](const std::vector<Eigen::Vector3f>& pts, std::size_t q, bool avx2) {
    detail::fps_state s;
    s.x.resize(pts.size());
    s.y.resize(pts.size());
    s.z.resize(pts.size());
    s.dist.resize(pts.size());
    const auto r = detail::fps_first_pass(pts.front().data(), pts.size(), q, s, avx2);
    return std::make_pair(s, r);
  };
#if GVLA_DETAIL_X86_DISPATCH
  const bool have_avx2 = detail::cpu_has_avx2();
#else
  const bool have_avx2 = false;
#endif
  std::mt19937 rng(42);
  std::uniform_int_distribution<int> u(-2, 2);  // many exact ties
  for (const std::size_t n : {std::size_t{2}, std::size_t{7}, std::size_t{8}, std::size_t{29}, std::size_t{1003}}) {
    std::vector<Eigen::Vector3f> pts(n);
    for (auto& p : pts) p = Eigen::Vector3f(float(u(rng)), float(u(rng)), float(u(rng)) * 0.5f);
    std::vector<Eigen::Vector3f> same(n, Eigen::Vector3f(0.25f, -1.0f, 2.0f));  // every distance 0
    for (const std::size_t q : {std::size_t{0}, std::size_t{1}, n - 1}) {
      for (const auto* cloud : {&pts, &same}) {
        const auto want = reference(*cloud, q);
        for (const bool avx2 : {false, have_avx2}) {
          const auto got = fused(*cloud, q, avx2);
          CHECK(got.second.bad == n);
          CHECK(got.second.arg == want.second);
          CHECK(got.first.x == want.first.x);
          CHECK(got.first.y == want.first.y);
          CHECK(got.first.z == want.first.z);
          CHECK(got.first.dist == want.first.dist);
        }
      }
    }
    CHECK(reference(same, 0).second == 1);
    CHECK(reference(same, 1).second == 0);
    // The first non-finite point is reported, in the vector part and in the tail alike.
    for (const std::size_t bad : {n - 1, n / 2, std::size_t{0}}) {
      for (const float v : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                            -std::numeric_limits<float>::infinity()}) {
        std::vector<Eigen::Vector3f> b = pts;
        b[bad][static_cast<int>(bad % 3)] = v;
        if (bad + 1 < n) b[n - 1].x() = std::numeric_limits<float>::infinity();  // a later bad point
        for (const bool avx2 : {false, have_avx2}) CHECK(fused(b, 0, avx2).second.bad == bad);
        auto e = farthest_point_sampling(b, 1);
        REQUIRE_FALSE(e);
        CHECK(e.error().code == core_errc::invalid_argument);
        CHECK(e.error().index == std::optional<std::size_t>{bad});
      }
    }
  }
}
