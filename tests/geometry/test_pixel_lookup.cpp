// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/pixel_lookup.hpp"
#include "gvla/sim/synthetic_scene.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;

namespace {

using gvla::test::nan_f;

/// Brute force: copy the valid window values, sort, middle (mean of the two middle).
template <class DepthT>
std::optional<double> brute_median(const depth_view<DepthT>& d, const Eigen::Vector2d& uv, const lookup_options& opt,
                                   std::size_t* count = nullptr) {
  const int px = static_cast<int>(std::floor(uv.x() + 0.5)), py = static_cast<int>(std::floor(uv.y() + 0.5));
  std::vector<float> v;
  for (int y = py - opt.radius; y <= py + opt.radius; ++y)
    for (int x = px - opt.radius; x <= px + opt.radius; ++x) {
      if (x < 0 || y < 0 || x >= d.width() || y >= d.height()) continue;
      const float z = static_cast<float>(d.pixels()(x, y)) * (1.0f / d.depth_scale());
      if (std::isfinite(z) && z > 0.0f && z >= opt.min_depth && z <= opt.max_depth) v.push_back(z);
    }
  if (count) *count = v.size();
  if (v.size() < static_cast<std::size_t>(opt.min_valid)) return std::nullopt;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? double(v[n / 2]) : 0.5 * (double(v[n / 2 - 1]) + double(v[n / 2]));
}

image<float> holey_depth(int W, int H, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.5f, 2.0f);
  image<float> d(W, H);
  for (auto& v : d.storage()) {
    const unsigned r = rng() % 8;
    v = r == 0 ? 0.0f : r == 1 ? nan_f : r == 2 ? -1.0f : r == 3 ? std::numeric_limits<float>::infinity() : u(rng);
  }
  // A few fully invalid blocks.
  for (int b = 0; b < 4; ++b) {
    const int x0 = static_cast<int>(rng() % static_cast<unsigned>(W - 6)), y0 = static_cast<int>(rng() % static_cast<unsigned>(H - 6));
    for (int y = y0; y < y0 + 6; ++y)
      for (int x = x0; x < x0 + 6; ++x) d(x, y) = 0.0f;
  }
  return d;
}

}  // namespace

TEST_CASE("lookup: median equals brute force over random windows, borders, holes, even counts") {
  const int W = 61, H = 47;
  const image<float> img = holey_depth(W, H, 42);
  const depth_view<float> d(img.view());
  const pinhole K = pinhole::create(50.0, 52.0, 30.0, 23.0, W, H).value();
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> uu(-0.5, W - 0.5 - 1e-9), vv(-0.5, H - 0.5 - 1e-9);
  std::vector<Eigen::Vector2d> q;
  for (int i = 0; i < 3000; ++i) q.emplace_back(uu(rng), vv(rng));
  for (const Eigen::Vector2d& c : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(W - 0.51, H - 0.51), Eigen::Vector2d(0, H - 1),
                                  Eigen::Vector2d(W - 1, 0), Eigen::Vector2d(1.49, 0.2)})
    q.push_back(c);
  std::size_t even = 0, odd = 0, failed = 0;
  for (const int r : {0, 1, 2, 3}) {
    for (const int min_valid : {1, 3, 5}) {
      const lookup_options opt{.radius = r, .min_valid = std::min(min_valid, (2 * r + 1) * (2 * r + 1))};
      std::vector<Eigen::Vector3f> out(q.size());
      std::vector<std::uint8_t> st(q.size(), 99);
      auto ok = lookup_points(d, K, q, out, opt, st);
      REQUIRE(ok);
      std::size_t want_ok = 0, mismatches = 0;
      for (std::size_t i = 0; i < q.size(); ++i) {
        std::size_t n = 0;
        const auto m = brute_median(d, q[i], opt, &n);
        auto one = lookup_point(d, K, q[i], opt);
        if (!m) {
          ++failed;
          if (one || one.error().code != core_errc::no_valid_depth || st[i] != static_cast<std::uint8_t>(core_errc::no_valid_depth) ||
              !std::isnan(out[i].x()))
            ++mismatches;
          if (!one && one.error().message.find(std::to_string(n) + " valid") == std::string::npos) ++mismatches;
          continue;
        }
        ++want_ok;
        (n % 2 ? odd : even) += 1;
        const Eigen::Vector3d want = K.unproject(q[i], *m);
        if (!one || one->z() != *m || (*one - want).norm() > 1e-12) ++mismatches;
        if (st[i] != 0 || !(out[i] == want.cast<float>())) ++mismatches;
      }
      CHECK(mismatches == 0);
      CHECK(*ok == want_ok);
    }
  }
  CHECK(even > 1000);  // even counts (holes, borders) are exercised
  CHECK(odd > 1000);
  CHECK(failed > 10);
}

TEST_CASE("lookup: even count takes the mean of the two middle values") {
  image<float> img(5, 5, 0.0f);
  img(2, 2) = 1.0f;
  img(3, 2) = 2.0f;
  img(2, 3) = 4.0f;
  img(1, 1) = 10.0f;
  const pinhole K = pinhole::create(10, 10, 2, 2, 5, 5).value();
  auto p = lookup_point(depth_view<float>(img.view()), K, {2.0, 2.0}, {.radius = 2, .min_valid = 3});
  REQUIRE(p);
  CHECK(p->z() == 3.0);  // (2 + 4) / 2
  // The ray is the given continuous (u, v), not the pixel centre.
  auto q = lookup_point(depth_view<float>(img.view()), K, {2.3, 1.7}, {.radius = 2, .min_valid = 3});
  REQUIRE(q);
  CHECK(q->x() == doctest::Approx((2.3 - 2.0) / 10.0 * 3.0));
  CHECK(q->y() == doctest::Approx((1.7 - 2.0) / 10.0 * 3.0));
  // Depth range filters before the median: only 1 and 2 remain -> 1.5.
  auto r = lookup_point(depth_view<float>(img.view()), K, {2.0, 2.0}, {.radius = 2, .min_valid = 2, .max_depth = 3.0f});
  REQUIRE(r);
  CHECK(r->z() == 1.5);
  std::vector<Eigen::Vector2d> uv{{2.0, 2.0}};
  std::vector<Eigen::Vector3f> out(1);
  REQUIRE(lookup_points(depth_view<float>(img.view()), K, uv, out, {.radius = 2, .min_valid = 2, .max_depth = 3.0f}));
  CHECK(out[0].z() == 1.5f);
}

TEST_CASE("lookup: the synthetic scene, f32 and u16, close to the true surface") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(160, 120));
  const auto& K = s.cam.intrinsics;
  std::mt19937 rng(42);
  std::size_t checked = 0;
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector2d uv(3 + (rng() % 154), 3 + (rng() % 114));
    auto a = lookup_point(s.depth_view_m(), K, uv);
    auto b = lookup_point(s.depth_view_mm(), K, uv);
    REQUIRE(a.has_value() == b.has_value());
    if (!a) continue;
    CHECK(std::abs(a->z() - b->z()) < 0.0011);
    const int x = static_cast<int>(uv.x()), y = static_cast<int>(uv.y());
    bool table = true;
    for (int dy = -2; dy <= 2; ++dy)
      for (int dx = -2; dx <= 2; ++dx) table = table && s.labels(x + dx, y + dy) == 0;
    if (table) {
      // Table plane z = 0; at 160 px the tilted table changes depth ~3.4 mm per pixel, and
      // holes can move the median up to two pixels away from the centre.
      CHECK(std::abs((s.cam.T_world_camera * *a).z()) < 0.008);
      ++checked;
    }
  }
  CHECK(checked > 200);
}

TEST_CASE("lookup: out of range and hole queries") {
  const image<float> img = holey_depth(20, 20, 1);
  const depth_view<float> d(img.view());
  const pinhole K = pinhole::create(20, 20, 10, 10, 20, 20).value();
  for (const Eigen::Vector2d& uv : {Eigen::Vector2d(-0.51, 3), Eigen::Vector2d(3, 19.5), Eigen::Vector2d(19.5, 0),
                                   Eigen::Vector2d(nan_f, 1), Eigen::Vector2d(1, std::numeric_limits<double>::infinity()),
                                   Eigen::Vector2d(-1e300, 0)}) {
    auto r = lookup_point(d, K, uv);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == core_errc::out_of_range);
  }
  image<float> zeros(20, 20, 0.0f);
  auto r = lookup_point(depth_view<float>(zeros.view()), K, {5, 5});
  REQUIRE_FALSE(r);
  CHECK(r.error().code == core_errc::no_valid_depth);
  CHECK(r.error().message.find("0 valid") != std::string::npos);
  // Batch: per-query status codes, NaN outputs, count of successes.
  std::vector<Eigen::Vector2d> uv{{5, 5}, {-3, 2}, {nan_f, 0}, {6, 6}};
  zeros(6, 6) = 1.0f;
  zeros(7, 6) = 1.0f;
  zeros(5, 7) = 1.0f;
  std::vector<Eigen::Vector3f> out(4);
  std::vector<std::uint8_t> st(4);
  auto n = lookup_points(depth_view<float>(zeros.view()), K, uv, out, {}, st);
  REQUIRE(n);
  CHECK(*n == 2);
  CHECK(st == std::vector<std::uint8_t>{0, static_cast<std::uint8_t>(core_errc::out_of_range),
                                        static_cast<std::uint8_t>(core_errc::out_of_range), 0});
  CHECK(std::isnan(out[1].x()));
  CHECK(std::isnan(out[2].z()));
  CHECK(out[0].z() == 1.0f);
}

TEST_CASE("lookup: bad options and shapes are errors") {
  const image<float> img(10, 8, 1.0f);
  const depth_view<float> d(img.view());
  const pinhole K = pinhole::create(10, 10, 5, 4, 10, 8).value();
  auto code = [](const auto& r) { return r.error().code; };
  CHECK(code(lookup_point(d, K, {1, 1}, {.radius = -1})) == core_errc::invalid_settings);
  CHECK(code(lookup_point(d, K, {1, 1}, {.radius = max_lookup_radius + 1})) == core_errc::invalid_settings);
  CHECK(code(lookup_point(d, K, {1, 1}, {.min_valid = 0})) == core_errc::invalid_settings);
  CHECK(code(lookup_point(d, K, {1, 1}, {.radius = 1, .min_valid = 10})) == core_errc::invalid_settings);
  CHECK(lookup_point(d, K, {1, 1}, {.radius = 1, .min_valid = 4}));  // 2x2 valid at the corner... plus more
  CHECK(code(lookup_point(d, K, {1, 1}, {.min_depth = 3.0f, .max_depth = 2.0f})) == core_errc::invalid_settings);
  CHECK(code(lookup_point(d, K, {1, 1}, {.max_depth = nan_f})) == core_errc::invalid_settings);
  pinhole K2 = K;
  K2.height = 9;
  CHECK(code(lookup_point(d, K2, {1, 1})) == core_errc::shape_mismatch);
  K2 = K;
  K2.fy = -1;
  CHECK(code(lookup_point(d, K2, {1, 1})) == core_errc::invalid_argument);
  std::vector<Eigen::Vector2d> uv(3, Eigen::Vector2d(2, 2));
  std::vector<Eigen::Vector3f> out2(2), out3(3);
  std::vector<std::uint8_t> st2(2);
  CHECK(code(lookup_points(d, K, uv, out2)) == core_errc::shape_mismatch);
  CHECK(code(lookup_points(d, K, uv, out3, {}, st2)) == core_errc::shape_mismatch);
  auto ok = lookup_points(d, K, uv, out3);
  REQUIRE(ok);
  CHECK(*ok == 3);
  std::vector<Eigen::Vector2d> none;
  std::vector<Eigen::Vector3f> none_out;
  CHECK(*lookup_points(d, K, none, none_out) == 0);
}

TEST_CASE("lookup: the median network sorts every 0-1 input (hence every input)") {
  auto check_network = [](const auto& net, std::size_t N) {
    // Bit-parallel 0-1 principle: wire w of test t is bit t of word[w]; 64 tests per step.
    const std::uint64_t total = std::uint64_t{1} << N;
    std::vector<std::uint64_t> wire(N);
    std::size_t bad = 0;
    for (std::uint64_t base = 0; base < total; base += 64) {
      const std::uint64_t valid = total - base >= 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << (total - base)) - 1;
      for (std::size_t w = 0; w < N; ++w) {
        std::uint64_t bits = 0;
        if (w < 6) {
          for (std::uint64_t t = 0; t < 64; ++t) bits |= ((t >> w) & 1u) << t;
        } else {
          bits = ((base >> w) & 1u) ? ~std::uint64_t{0} : 0;
        }
        wire[w] = bits & valid;
      }
      for (const auto& [a, b] : net) {
        const std::uint64_t lo = wire[a] & wire[b], hi = wire[a] | wire[b];
        wire[a] = lo;
        wire[b] = hi;
      }
      // Sorted ascending: once a wire is 1, every later wire is 1.
      for (std::size_t w = 0; w + 1 < N; ++w) bad += static_cast<std::size_t>(std::popcount(wire[w] & ~wire[w + 1] & valid));
    }
    return bad;
  };
  CHECK(check_network(detail::median_network<9>, 9) == 0);
  CHECK(check_network(detail::median_network<7>, 7) == 0);
  CHECK(check_network(detail::median_network<25>, 25) == 0);
  CHECK(detail::median_network<25>.size() < 191);  // pruned below the 32-input network
}

TEST_CASE("lookup_options::validate: every field, and both lookups return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = core_errc::invalid_settings;
  CHECK(lookup_options{}.validate());
  CHECK(lookup_options{.radius = max_lookup_radius, .min_valid = (2 * max_lookup_radius + 1) * (2 * max_lookup_radius + 1)}.validate());
  lookup_options o;
  std::string field;
  SUBCASE("radius") {
    field = "lookup_options::radius";
    o.radius = max_lookup_radius + 1;
    check_setting_error(o.validate(), bad, field);
    o.radius = -1;
  }
  SUBCASE("min_valid") {
    field = "lookup_options::min_valid";
    o.min_valid = 0;
    check_setting_error(o.validate(), bad, field);
    o.radius = 0;
    o.min_valid = 2;  // the window holds one pixel
  }
  SUBCASE("min_depth") {
    field = "lookup_options::min_depth";
    o.min_depth = nan_f;
  }
  SUBCASE("max_depth") {
    field = "lookup_options::max_depth";
    o.max_depth = -1.0f;
  }
  if (!field.empty()) {
    check_setting_error(o.validate(), bad, field);
    const image<float> img(10, 8, 1.0f);
    const depth_view<float> d(img.view());
    const pinhole K = pinhole::create(10, 10, 5, 4, 10, 8).value();
    check_setting_error(lookup_point(d, K, {2, 2}, o), bad, field);
    const std::vector<Eigen::Vector2d> uv(2, Eigen::Vector2d(2, 2));
    std::vector<Eigen::Vector3f> out(2);
    check_setting_error(lookup_points(d, K, uv, out, o), bad, field);
  }
}
