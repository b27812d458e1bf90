// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/colour_cut.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cstdint>
#include <limits>
#include <random>
#include <vector>

namespace {

using gvla::cut_label;
using gvla::cut_label_value;

struct test_arc {
  std::uint32_t i, j;
  float c_ij, c_ji;
};

/// The minimum cut by enumerating every labelling (source side = bit set).
double brute_min_cut(std::size_t n, const std::vector<float>& src, const std::vector<float>& snk,
                     const std::vector<test_arc>& arcs, std::uint32_t* best_set = nullptr) {
  double best = std::numeric_limits<double>::infinity();
  for (std::uint32_t s = 0; s < (1u << n); ++s) {
    double c = 0.0;
    for (std::size_t i = 0; i < n; ++i) c += ((s >> i) & 1u) ? snk[i] : src[i];
    for (const auto& a : arcs) {
      const bool si = (s >> a.i) & 1u, sj = (s >> a.j) & 1u;
      if (si && !sj) c += a.c_ij;
      if (sj && !si) c += a.c_ji;
    }
    if (c < best) {
      best = c;
      if (best_set) *best_set = s;
    }
  }
  return best;
}

double cut_of(std::size_t n, const std::vector<float>& src, const std::vector<float>& snk,
              const std::vector<test_arc>& arcs, const gvla::detail::max_flow& g) {
  double c = 0.0;
  for (std::size_t i = 0; i < n; ++i) c += g.source_side(static_cast<std::uint32_t>(i)) ? snk[i] : src[i];
  for (const auto& a : arcs) {
    const bool si = g.source_side(a.i), sj = g.source_side(a.j);
    if (si && !sj) c += a.c_ij;
    if (sj && !si) c += a.c_ji;
  }
  return c;
}

/// A W x H image of colour `a` with a `b` rectangle [x0, x1) x [y0, y1), plus noise.
gvla::image<gvla::rgb8> two_tone(int W, int H, int x0, int y0, int x1, int y1, gvla::rgb8 a, gvla::rgb8 b,
                                 std::uint32_t seed) {
  gvla::image<gvla::rgb8> img(W, H);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> noise(-6, 6);
  const auto jitter = [&](std::uint8_t v) { return static_cast<std::uint8_t>(std::clamp(int(v) + noise(rng), 0, 255)); };
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const gvla::rgb8 c = (x >= x0 && x < x1 && y >= y0 && y < y1) ? b : a;
      img(x, y) = gvla::rgb8{jitter(c.r), jitter(c.g), jitter(c.b)};
    }
  return img;
}

}  // namespace

TEST_CASE("max_flow: the flow equals the brute-force minimum cut, and the labelling is a minimum cut") {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 400; ++trial) {
    CAPTURE(trial);
    const std::size_t n = 1 + rng() % 10;
    std::vector<float> src(n), snk(n);
    std::vector<test_arc> arcs;
    std::uniform_real_distribution<float> cap(0.0f, 10.0f);
    for (std::size_t i = 0; i < n; ++i) {
      src[i] = (rng() % 3 == 0) ? 0.0f : cap(rng);
      snk[i] = (rng() % 3 == 0) ? 0.0f : cap(rng);
      if (trial % 4 == 0) src[i] = std::round(src[i]), snk[i] = std::round(snk[i]);  // ties
    }
    const std::size_t m = n < 2 ? 0 : rng() % (2 * n * n);
    for (std::size_t e = 0; e < m; ++e) {
      const auto i = static_cast<std::uint32_t>(rng() % n);
      auto j = static_cast<std::uint32_t>(rng() % n);
      if (i == j) j = static_cast<std::uint32_t>((j + 1) % n);
      arcs.push_back({i, j, (rng() % 4 == 0) ? 0.0f : cap(rng), (rng() % 4 == 0) ? 0.0f : cap(rng)});
    }
    gvla::detail::max_flow g(n, arcs.size());
    for (std::size_t i = 0; i < n; ++i) g.add_terminal(static_cast<std::uint32_t>(i), src[i], snk[i]);
    for (const auto& a : arcs) g.add_edge(a.i, a.j, a.c_ij, a.c_ji);
    const double flow = g.solve();
    const double best = brute_min_cut(n, src, snk, arcs);
    CHECK(flow == doctest::Approx(best).epsilon(1e-4));
    CHECK(cut_of(n, src, snk, arcs, g) == doctest::Approx(best).epsilon(1e-4));
    // Solved again after a reset with other terminal capacities: the same as a fresh graph.
    g.reset();
    for (std::size_t i = 0; i < n; ++i) g.add_terminal(static_cast<std::uint32_t>(i), snk[i], src[i]);
    const double again = g.solve();
    CHECK(again == doctest::Approx(brute_min_cut(n, snk, src, arcs)).epsilon(1e-4));
    CHECK(cut_of(n, snk, src, arcs, g) == doctest::Approx(again).epsilon(1e-4));
  }
}

TEST_CASE("max_flow: a grid with a cheap seam is cut along the seam") {
  // 20 x 10 grid, column 12 | 13 is a seam of weight 0.1, other neighbours 5; the first
  // column is tied to the source, the last to the sink.
  const int W = 20, H = 10;
  gvla::detail::max_flow g(W * H);
  for (int y = 0; y < H; ++y) {
    g.add_terminal(static_cast<std::uint32_t>(y * W), 100.0f, 0.0f);
    g.add_terminal(static_cast<std::uint32_t>(y * W + W - 1), 0.0f, 100.0f);
    for (int x = 0; x < W; ++x) {
      const auto i = static_cast<std::uint32_t>(y * W + x);
      if (x + 1 < W) g.add_edge(i, i + 1, x == 12 ? 0.1f : 5.0f, x == 12 ? 0.1f : 5.0f);
      if (y + 1 < H) g.add_edge(i, i + W, 5.0f, 5.0f);
    }
  }
  CHECK(g.solve() == doctest::Approx(1.0));
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) CHECK(g.source_side(static_cast<std::uint32_t>(y * W + x)) == (x <= 12));
}

TEST_CASE("colour_cut: a rough trimap around a rectangle is cut at the rectangle's edges") {
  const int W = 64, H = 48;
  const auto img = two_tone(W, H, 20, 12, 44, 36, {40, 150, 60}, {200, 60, 50}, 7);
  // The probable foreground is 6 px too large on every side; the probable band reaches 4 px
  // beyond it; the core (8 px inside the rectangle) is certain.
  gvla::image<std::uint8_t> tri(W, H, cut_label_value(cut_label::background));
  for (int y = 2; y < 46; ++y)
    for (int x = 10; x < 54; ++x) tri(x, y) = cut_label_value(cut_label::probably_background);
  for (int y = 6; y < 42; ++y)
    for (int x = 14; x < 50; ++x) tri(x, y) = cut_label_value(cut_label::probably_foreground);
  for (int y = 20; y < 28; ++y)
    for (int x = 28; x < 36; ++x) tri(x, y) = cut_label_value(cut_label::foreground);
  const auto m = gvla::colour_cut(img.view(), tri.view());
  REQUIRE(m.has_value());
  int wrong = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) wrong += ((*m)(x, y) != 0) != (x >= 20 && x < 44 && y >= 12 && y < 36);
  CHECK(wrong == 0);
  // Deterministic: the same answer again.
  const auto again = gvla::colour_cut(img.view(), tri.view());
  REQUIRE(again.has_value());
  CHECK(again->storage() == m->storage());
  // Certain labels never change, whatever the colours say: a certain-foreground pixel on
  // the green background stays set, a certain-background one in the rectangle stays clear.
  tri(12, 4) = cut_label_value(cut_label::foreground);
  tri(30, 14) = cut_label_value(cut_label::background);
  const auto pinned = gvla::colour_cut(img.view(), tri.view());
  REQUIRE(pinned.has_value());
  CHECK((*pinned)(12, 4) == 1);
  CHECK((*pinned)(30, 14) == 0);
}

TEST_CASE("colour_cut: a trimap without probable pixels is returned as it is") {
  const auto img = two_tone(8, 6, 2, 2, 5, 5, {10, 10, 10}, {250, 250, 250}, 1);
  gvla::image<std::uint8_t> tri(8, 6, 0);
  tri(3, 3) = 1;
  const auto m = gvla::colour_cut(img.view(), tri.view());
  REQUIRE(m.has_value());
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 8; ++x) CHECK((*m)(x, y) == ((x == 3 && y == 3) ? 1 : 0));
}

TEST_CASE("colour_cut: flat colours (singular covariances) and one component still cut") {
  gvla::image<gvla::rgb8> img(16, 16, gvla::rgb8{0, 0, 255});
  for (int y = 4; y < 12; ++y)
    for (int x = 4; x < 12; ++x) img(x, y) = gvla::rgb8{255, 0, 0};
  gvla::image<std::uint8_t> tri(16, 16, 2);
  tri(8, 8) = 1;
  tri(0, 0) = 0;
  for (int k : {1, 5}) {
    gvla::colour_cut_options o;
    o.components = k;
    const auto m = gvla::colour_cut(img.view(), tri.view(), o);
    REQUIRE(m.has_value());
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 16; ++x) CHECK(((*m)(x, y) != 0) == (x >= 4 && x < 12 && y >= 4 && y < 12));
  }
}

TEST_CASE("colour_cut: bad input and settings are refused with their codes") {
  using gvla::core_errc;
  const auto img = two_tone(8, 6, 2, 2, 5, 5, {10, 10, 10}, {250, 250, 250}, 1);
  gvla::image<std::uint8_t> tri(8, 6, 2);
  tri(3, 3) = 1;
  tri(0, 0) = 0;
  CHECK(gvla::colour_cut(gvla::image_view<gvla::rgb8>{}, tri.view()).error().code == core_errc::empty_input);
  gvla::image<std::uint8_t> small(7, 6, 2);
  CHECK(gvla::colour_cut(img.view(), small.view()).error().code == core_errc::shape_mismatch);
  gvla::image<std::uint8_t> bad = tri;
  bad(5, 4) = 4;
  const auto r = gvla::colour_cut(img.view(), bad.view());
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == core_errc::invalid_argument);
  CHECK(r.error().message.find("(5, 4)") != std::string::npos);
  gvla::image<std::uint8_t> no_fg(8, 6, 2);
  CHECK(gvla::colour_cut(img.view(), no_fg.view()).error().code == core_errc::empty_input);
  gvla::image<std::uint8_t> no_bg(8, 6, 3);
  CHECK(gvla::colour_cut(img.view(), no_bg.view()).error().code == core_errc::empty_input);
  gvla::colour_cut_options tiny;
  tiny.max_pixels = 47;
  CHECK(gvla::colour_cut(img.view(), tri.view(), tiny).error().code == core_errc::too_large);
  gvla::colour_cut_options few;
  few.max_nodes = 45;  // the trimap has 46 probable pixels
  const auto nodes = gvla::colour_cut(img.view(), tri.view(), few);
  REQUIRE_FALSE(nodes.has_value());
  CHECK(nodes.error().code == core_errc::too_large);
  CHECK(nodes.error().message.find("46 probable pixels") != std::string::npos);
  few.max_nodes = 46;
  CHECK(gvla::colour_cut(img.view(), tri.view(), few).has_value());

  const auto bad_setting = [&](auto edit, const char* field) {
    gvla::colour_cut_options o;
    edit(o);
    gvla::test::check_setting_error(gvla::colour_cut(img.view(), tri.view(), o), gvla::perception_errc::invalid_settings,
                                    field);
  };
  bad_setting([](auto& o) { o.iterations = 0; }, "colour_cut_options::iterations");
  bad_setting([](auto& o) { o.iterations = 65; }, "colour_cut_options::iterations");
  bad_setting([](auto& o) { o.components = 0; }, "colour_cut_options::components");
  bad_setting([](auto& o) { o.components = 17; }, "colour_cut_options::components");
  bad_setting([](auto& o) { o.smoothness = 0.0; }, "colour_cut_options::smoothness");
  bad_setting([](auto& o) { o.smoothness = gvla::test::nan_d; }, "colour_cut_options::smoothness");
  bad_setting([](auto& o) { o.kmeans_samples = 15; }, "colour_cut_options::kmeans_samples");
  bad_setting([](auto& o) { o.kmeans_iterations = 0; }, "colour_cut_options::kmeans_iterations");
  bad_setting([](auto& o) { o.max_pixels = 0; }, "colour_cut_options::max_pixels");
  bad_setting([](auto& o) { o.max_nodes = 0; }, "colour_cut_options::max_nodes");
  bad_setting([](auto& o) { o.max_nodes = (std::size_t{1} << 28) + 1; }, "colour_cut_options::max_nodes");
}
