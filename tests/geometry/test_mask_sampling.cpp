// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/sim/synthetic_scene.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <set>
#include <vector>

using namespace gvla;

namespace {

bool in_interior(const image<std::uint8_t>& m, int x, int y, int margin) {
  for (int dy = -margin; dy <= margin; ++dy)
    for (int dx = -margin; dx <= margin; ++dx) {
      const int X = x + dx, Y = y + dy;
      if (X < 0 || Y < 0 || X >= m.width() || Y >= m.height() || !m(X, Y)) return false;
    }
  return true;
}

/// Brute-force reference of the documented rule.
std::vector<pixel> reference(const image<float>& d, const image<std::uint8_t>& m, const pinhole& K,
                             const mask_sampling_options& opt) {
  std::vector<pixel> all, inner;
  double sx = 0, sy = 0;
  std::size_t nm = 0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      if (!m(x, y)) continue;
      ++nm;
      sx += x;
      sy += y;
      const float z = d(x, y);
      if (!(std::isfinite(z) && z > 0 && z >= opt.min_depth && z <= opt.max_depth)) continue;
      all.push_back({x, y});
      if (in_interior(m, x, y, opt.interior_margin)) inner.push_back({x, y});
    }
  const std::vector<pixel>& c = (opt.prefer_interior && inner.size() >= opt.k) ? inner : all;
  auto pt = [&](const pixel& p) -> Eigen::Vector3f {
    if (opt.spread == mask_sampling_options::space::pixel) return {float(p.x), float(p.y), 0.0f};
    return K.unproject(Eigen::Vector2d(p.x, p.y), d(p.x, p.y)).cast<float>();
  };
  std::size_t start = 0;
  double best = 1e300;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const double dx = c[i].x - sx / double(nm), dy = c[i].y - sy / double(nm);
    if (dx * dx + dy * dy < best) {
      best = dx * dx + dy * dy;
      start = i;
    }
  }
  std::vector<std::size_t> picks{start};
  while (picks.size() < opt.k) {
    float bd = -1;
    std::size_t arg = 0;
    for (std::size_t i = 0; i < c.size(); ++i) {
      if (std::find(picks.begin(), picks.end(), i) != picks.end()) continue;
      float dm = std::numeric_limits<float>::infinity();
      for (const std::size_t j : picks) {
        const Eigen::Vector3f e = pt(c[i]) - pt(c[j]);
        dm = std::min(dm, e.x() * e.x() + e.y() * e.y() + e.z() * e.z());
      }
      if (dm > bd) {
        bd = dm;
        arg = i;
      }
    }
    picks.push_back(arg);
  }
  std::vector<pixel> out;
  for (const std::size_t i : picks) out.push_back(c[i]);
  return out;
}

}  // namespace

TEST_CASE("mask sampling: equals the brute-force rule on the scene's objects, deterministic") {
  const sim::scene s = sim::render(sim::scene_config::tabletop(128, 96));
  image<std::uint8_t> m(128, 96);
  for (std::uint8_t label = 1; label <= 4; ++label) {
    for (std::size_t i = 0; i < m.storage().size(); ++i) m.storage()[i] = s.labels.storage()[i] == label;
    for (const auto spread : {mask_sampling_options::space::pixel, mask_sampling_options::space::camera})
      for (const bool interior : {true, false})
        for (const std::size_t k : {std::size_t{1}, std::size_t{3}, std::size_t{5}}) {
          const mask_sampling_options opt{.k = k, .prefer_interior = interior, .spread = spread};
          auto a = sample_mask_points(s.depth_view_m(), label_mask<std::uint8_t>{s.labels.view(), label}, s.cam.intrinsics, opt);
          REQUIRE(a);
          CHECK(*a == reference(s.depth, m, s.cam.intrinsics, opt));
          auto b = sample_mask_points(s.depth_view_m(), binary_mask{m.view()}, s.cam.intrinsics, opt);
          REQUIRE(b);
          CHECK(*a == *b);
          const std::set<std::pair<int, int>> uniq = [&] {
            std::set<std::pair<int, int>> u;
            for (const auto& p : *a) u.insert({p.x, p.y});
            return u;
          }();
          CHECK(uniq.size() == k);
          std::size_t inner_valid = 0;
          for (int y = 0; y < 96; ++y)
            for (int x = 0; x < 128; ++x) inner_valid += m(x, y) && s.depth(x, y) > 0.0f && in_interior(m, x, y, 2);
          for (const auto& p : *a) {
            CHECK(m(p.x, p.y));
            CHECK(s.depth(p.x, p.y) > 0.0f);
            if (interior && inner_valid >= k) CHECK(in_interior(m, p.x, p.y, 2));
          }
        }
  }
}

TEST_CASE("mask sampling: the spread is at least half the best possible (brute force over triples)") {
  std::mt19937 rng(42);
  for (int t = 0; t < 20; ++t) {
    const int W = 12, H = 10;
    image<float> d(W, H, 0.0f);
    image<std::uint8_t> m(W, H, 0);
    std::vector<pixel> valid;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        m(x, y) = (rng() % 3) != 0;
        d(x, y) = (rng() % 4) ? 1.0f + 0.01f * float(rng() % 50) : 0.0f;
        if (m(x, y) && d(x, y) > 0) valid.push_back({x, y});
      }
    if (valid.size() < 3) continue;
    const mask_sampling_options opt{.k = 3, .prefer_interior = false, .spread = mask_sampling_options::space::pixel};
    auto r = sample_mask_points(depth_view<float>(d.view()), binary_mask{m.view()}, pinhole::create(10, 10, 6, 5, W, H).value(), opt);
    REQUIRE(r);
    auto d2 = [](const pixel& a, const pixel& b) { return std::hypot(double(a.x - b.x), double(a.y - b.y)); };
    const double got = std::min({d2((*r)[0], (*r)[1]), d2((*r)[0], (*r)[2]), d2((*r)[1], (*r)[2])});
    double best = 0;
    for (std::size_t i = 0; i < valid.size(); ++i)
      for (std::size_t j = i + 1; j < valid.size(); ++j)
        for (std::size_t k = j + 1; k < valid.size(); ++k)
          best = std::max(best, std::min({d2(valid[i], valid[j]), d2(valid[i], valid[k]), d2(valid[j], valid[k])}));
    CHECK(got >= 0.5 * best - 1e-9);
  }
}

TEST_CASE("mask sampling: interior preference and its fallback") {
  image<float> d(20, 20, 1.0f);
  image<std::uint8_t> m(20, 20, 0);
  for (int y = 2; y < 18; ++y)
    for (int x = 2; x < 18; ++x) m(x, y) = 1;
  const pinhole K = pinhole::create(20, 20, 10, 10, 20, 20).value();
  auto r = sample_mask_points(depth_view<float>(d.view()), binary_mask{m.view()}, K, {.k = 4, .spread = mask_sampling_options::space::pixel});
  REQUIRE(r);
  for (const auto& p : *r) {
    CHECK(p.x >= 4);
    CHECK(p.x <= 15);
    CHECK(p.y >= 4);
    CHECK(p.y <= 15);
  }
  // Start (9, 9): the lowest of the four pixels nearest the centroid (9.5, 9.5); the
  // farthest interior pixel from it is the far interior corner.
  CHECK((*r)[0] == pixel{9, 9});
  CHECK((*r)[1] == pixel{15, 15});
  // Without the preference the mask corners are reachable.
  auto all = sample_mask_points(depth_view<float>(d.view()), binary_mask{m.view()}, K,
                                {.k = 4, .prefer_interior = false, .spread = mask_sampling_options::space::pixel});
  REQUIRE(all);
  CHECK((*all)[1] == pixel{17, 17});
  // Interior pixels without depth do not count: kill the interior's depth -> fallback to the edge ring.
  for (int y = 4; y < 16; ++y)
    for (int x = 4; x < 16; ++x) d(x, y) = 0.0f;
  auto fb = sample_mask_points(depth_view<float>(d.view()), binary_mask{m.view()}, K, {.k = 3});
  REQUIRE(fb);
  for (const auto& p : *fb) CHECK(d(p.x, p.y) > 0.0f);
  // A thin (3 px) mask has no interior at margin 2: falls back, still k points.
  image<std::uint8_t> thin(20, 20, 0);
  for (int x = 0; x < 20; ++x)
    for (int y = 9; y < 12; ++y) thin(x, y) = 1;
  const image<float> ones(20, 20, 1.0f);
  auto t = sample_mask_points(depth_view<float>(ones.view()), binary_mask{thin.view()}, K, {.k = 3, .spread = mask_sampling_options::space::pixel});
  REQUIRE(t);
  CHECK(t->size() == 3);
  CHECK((*t)[0] == pixel{9, 10});  // centroid (9.5, 10): ties (9, 10) / (10, 10) -> lowest index
  CHECK((*t)[1].x == 19);          // 10 px away beats x = 0 at 9 px
  CHECK((*t)[2].x == 0);
}

TEST_CASE("mask sampling: uint16 depth and a depth range") {
  image<std::uint16_t> d(10, 10, 1000);
  for (int x = 0; x < 5; ++x)
    for (int y = 0; y < 10; ++y) d(x, y) = 3000;
  const image<std::uint8_t> m(10, 10, 1);
  const pinhole K = pinhole::create(10, 10, 5, 5, 10, 10).value();
  auto r = sample_mask_points(depth_view<std::uint16_t>(d.view(), 1000.0f), binary_mask{m.view()}, K,
                              {.k = 5, .max_depth = 2.0f});
  REQUIRE(r);
  for (const auto& p : *r) CHECK(p.x >= 5);
}

TEST_CASE("mask sampling: errors") {
  const image<float> d(10, 8, 1.0f);
  const pinhole K = pinhole::create(10, 10, 5, 4, 10, 8).value();
  const image<std::uint8_t> m(10, 8, 1), wrong(10, 9, 1), none(10, 8, 0);
  auto code = [](const auto& r) { return r.error().code; };
  const depth_view<float> dv(d.view());
  CHECK(code(sample_mask_points(dv, binary_mask{wrong.view()}, K)) == core_errc::shape_mismatch);
  pinhole K2 = K;
  K2.width = 11;
  CHECK(code(sample_mask_points(dv, binary_mask{m.view()}, K2)) == core_errc::shape_mismatch);
  CHECK(code(sample_mask_points(dv, binary_mask{none.view()}, K)) == core_errc::empty_input);
  CHECK(code(sample_mask_points(dv, binary_mask{m.view()}, K, {.k = 0})) == core_errc::invalid_settings);
  CHECK(code(sample_mask_points(dv, binary_mask{m.view()}, K, {.interior_margin = -1})) == core_errc::invalid_settings);
  CHECK(code(sample_mask_points(dv, binary_mask{m.view()}, K, {.min_depth = 2, .max_depth = 1})) == core_errc::invalid_settings);
  CHECK(code(sample_mask_points(dv, binary_mask{m.view()}, K, {.k = 81})) == core_errc::too_few_points);
  CHECK(sample_mask_points(dv, binary_mask{m.view()}, K, {.k = 80}));
  // Mask over invalid depth only.
  image<float> holes(10, 8, 0.0f);
  holes(3, 3) = 1.0f;
  holes(4, 4) = std::numeric_limits<float>::quiet_NaN();
  holes(5, 5) = -1.0f;
  auto e = sample_mask_points(depth_view<float>(holes.view()), binary_mask{m.view()}, K, {.k = 3});
  REQUIRE_FALSE(e);
  CHECK(e.error().code == core_errc::too_few_points);
  CHECK(e.error().message.find("80 pixels, 1 with valid depth; 3 needed") != std::string::npos);
}

TEST_CASE("mask_sampling_options::validate: every field, and sample_mask_points returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = core_errc::invalid_settings;
  CHECK(mask_sampling_options{}.validate());
  mask_sampling_options o;
  std::string field;
  SUBCASE("k") {
    field = "mask_sampling_options::k";
    o.k = 0;
  }
  SUBCASE("interior_margin") {
    field = "mask_sampling_options::interior_margin";
    o.interior_margin = 1025;
    check_setting_error(o.validate(), bad, field);
    o.interior_margin = -1;
  }
  SUBCASE("min_depth") {
    field = "mask_sampling_options::min_depth";
    o.min_depth = std::numeric_limits<float>::quiet_NaN();
  }
  SUBCASE("max_depth") {
    field = "mask_sampling_options::max_depth";
    o.min_depth = 2.0f;
    o.max_depth = 1.0f;
  }
  SUBCASE("spread") {
    field = "mask_sampling_options::spread";
    o.spread = static_cast<mask_sampling_options::space>(3);
  }
  SUBCASE("prefer_interior: both values") {
    o.prefer_interior = false;
    CHECK(o.validate());
  }
  if (!field.empty()) {
    check_setting_error(o.validate(), bad, field);
    const image<float> d(10, 8, 1.0f);
    const image<std::uint8_t> m(10, 8, 1);
    const pinhole K = pinhole::create(10, 10, 5, 4, 10, 8).value();
    check_setting_error(sample_mask_points(depth_view<float>(d.view()), binary_mask{m.view()}, K, o), bad, field);
  }
}

namespace {
/// The bounding box of the set pixels, pixel by pixel.
template <class M>
std::optional<pixel_roi> bounds_by_pixel(const M& m) {
  int x0 = m.width(), x1 = -1, y0 = m.height(), y1 = -1;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      if (m(x, y)) {
        x0 = std::min(x0, x);
        x1 = std::max(x1, x);
        y0 = std::min(y0, y);
        y1 = std::max(y1, y);
      }
  if (x1 < 0) return std::nullopt;
  return pixel_roi{x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}
}  // namespace

TEST_CASE("mask_bounds: the word-at-a-time search equals the pixel-by-pixel box (binary and label masks, padded rows)") {
  std::mt19937 rng{17};
  for (const int W : {1, 7, 8, 9, 31, 32, 33, 63, 64, 65, 127, 128, 131, 200}) {
    for (int trial = 0; trial < 12; ++trial) {
      CAPTURE(W);
      CAPTURE(trial);
      const int H = 1 + static_cast<int>(rng() % 40), stride = W + static_cast<int>(rng() % 9);
      std::vector<std::uint8_t> buf(static_cast<std::size_t>(stride) * static_cast<std::size_t>(H), 0xCD);  // padding
      // Sparse set pixels (label 3, sometimes other labels), none in some trials.
      const int n = trial == 0 ? 0 : 1 + static_cast<int>(rng() % 6);
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) buf[static_cast<std::size_t>(y) * stride + x] = 0;
      for (int i = 0; i < n; ++i) {
        const int x = static_cast<int>(rng() % static_cast<unsigned>(W)), y = static_cast<int>(rng() % static_cast<unsigned>(H));
        buf[static_cast<std::size_t>(y) * stride + x] = i % 3 == 2 ? std::uint8_t{5} : std::uint8_t{3};
      }
      if (trial == 1) buf[0] = 3;                                                          // first pixel
      if (trial == 2) buf[static_cast<std::size_t>(H - 1) * stride + (W - 1)] = 3;        // last pixel
      const image_view<std::uint8_t> v(buf.data(), W, H, stride);
      const binary_mask b{v};
      const label_mask<std::uint8_t> l{v, 3};
      for (const bool simd : {false, true}) {  // the portable search and the AVX2 one
        CAPTURE(simd);
        CHECK(detail::mask_bounds(b, W, H, simd) == bounds_by_pixel(b));
        CHECK(detail::mask_bounds(l, W, H, simd) == bounds_by_pixel(l));
      }
    }
  }
}

TEST_CASE("mask sampling: with the mask's bounds, or any box inside the image that holds them, the same picks") {
  const sim::scene s = sim::render(sim::scene_config::tabletop(128, 96));
  for (std::uint8_t label = 1; label <= 4; ++label) {
    CAPTURE(int(label));
    const label_mask<std::uint8_t> m{s.labels.view(), label};
    const auto box = detail::mask_bounds(m, 128, 96);
    REQUIRE(box);
    for (const auto spread : {mask_sampling_options::space::pixel, mask_sampling_options::space::camera}) {
      const mask_sampling_options opt{.k = 4, .spread = spread};
      const auto ref = sample_mask_points(s.depth_view_m(), m, s.cam.intrinsics, opt);
      REQUIRE(ref);
      const pixel_roi loose{std::max(0, box->x - 3), std::max(0, box->y - 2), 0, 0};
      const pixel_roi grown{loose.x, loose.y, std::min(128 - loose.x, box->x + box->width + 5 - loose.x),
                            std::min(96 - loose.y, box->y + box->height + 4 - loose.y)};
      for (const pixel_roi& b : {*box, grown, pixel_roi{0, 0, 128, 96}}) {
        const auto got = sample_mask_points(s.depth_view_m(), m, s.cam.intrinsics, opt, b);
        REQUIRE(got);
        CHECK(*got == *ref);
        const auto got16 = sample_mask_points(s.depth_view_mm(), m, s.cam.intrinsics, opt, b);
        const auto ref16 = sample_mask_points(s.depth_view_mm(), m, s.cam.intrinsics, opt);
        REQUIRE(got16);
        REQUIRE(ref16);
        CHECK(*got16 == *ref16);
      }
    }
  }
  SUBCASE("a box not inside the image, and an empty box") {
    const label_mask<std::uint8_t> m{s.labels.view(), 1};
    for (const pixel_roi& b : {pixel_roi{-1, 0, 10, 10}, pixel_roi{120, 0, 9, 10}, pixel_roi{0, 90, 10, 7},
                               pixel_roi{0, 0, -1, 5}}) {
      const auto r = sample_mask_points(s.depth_view_m(), m, s.cam.intrinsics, {}, b);
      REQUIRE_FALSE(r);
      CHECK(r.error().code == core_errc::out_of_range);
    }
    const auto r = sample_mask_points(s.depth_view_m(), m, s.cam.intrinsics, {}, pixel_roi{3, 3, 0, 0});
    REQUIRE_FALSE(r);
    CHECK(r.error().code == core_errc::empty_input);
  }
}
