// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/backproject.hpp"
#include "gvla/sim/synthetic_scene.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
using gvla::test::nan_f;

bool close(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float tol = 2e-6f) {
  return ((a - b).array().abs() <= tol * (1.0f + b.array().abs())).all();
}

/// The brute-force oracle: every sampled pixel in row-major order, the documented
/// validity test, the point in double (then float).
struct oracle_point {
  Eigen::Vector3f p;
  std::uint32_t pixel;
};

template <class DepthT, class Pred>
std::vector<oracle_point> brute_force(const depth_view<DepthT>& depth, const camera& cam,
                                      const backproject_options& opt, Pred in_mask) {
  std::vector<oracle_point> out;
  const pinhole& K = cam.intrinsics;
  const pixel_roi roi = opt.roi.value_or(pixel_roi{0, 0, depth.width(), depth.height()});
  for (int y = roi.y; y < roi.y + roi.height; y += opt.stride)
    for (int x = roi.x; x < roi.x + roi.width; x += opt.stride) {
      if (!in_mask(x, y)) continue;
      const float z = static_cast<float>(depth.pixels()(x, y)) * (1.0f / depth.depth_scale());
      if (!(std::isfinite(z) && z > 0.0f && z >= opt.min_depth && z <= opt.max_depth)) continue;
      Eigen::Vector3d p = K.unproject(Eigen::Vector2d(x, y), z);
      if (opt.frame == cloud_frame::world) p = cam.T_world_camera * p;
      out.push_back({p.cast<float>(), static_cast<std::uint32_t>(y * depth.width() + x)});
    }
  return out;
}

template <class DepthT>
std::vector<oracle_point> brute_force(const depth_view<DepthT>& depth, const camera& cam,
                                      const backproject_options& opt) {
  return brute_force(depth, cam, opt, [](int, int) { return true; });
}

void check_same(const point_cloud& pc, const std::vector<oracle_point>& want, float tol = 2e-6f) {
  REQUIRE(pc.size() == want.size());
  REQUIRE(pc.pixel_index.size() == want.size());
  std::size_t bad = 0;
  for (std::size_t i = 0; i < want.size(); ++i)
    if (pc.pixel_index[i] != want[i].pixel || !close(pc.xyz[i], want[i].p, tol)) ++bad;
  CHECK(bad == 0);
}

/// A depth image with every kind of invalid value, and valid values in [0.2, 3] m.
image<float> nasty_depth(int W, int H, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.2f, 3.0f);
  image<float> d(W, H);
  for (auto& v : d.storage()) {
    switch (rng() % 10) {
      case 0: v = 0.0f; break;
      case 1: v = nan_f; break;
      case 2: v = kInf; break;
      case 3: v = -u(rng); break;
      case 4: v = -kInf; break;
      default: v = u(rng);
    }
  }
  return d;
}

/// `d` in whole millimetres (0 where it is not a positive finite depth).
image<std::uint16_t> to_millimetres(const image<float>& d) {
  image<std::uint16_t> u(d.width(), d.height());
  for (std::size_t i = 0; i < u.storage().size(); ++i) {
    const float v = d.storage()[i];
    u.storage()[i] = (std::isfinite(v) && v > 0.0f) ? static_cast<std::uint16_t>(v * 1000.0f) : std::uint16_t{0};
  }
  return u;
}

camera camera_for(int W, int H) {
  camera cam;
  cam.intrinsics = pinhole::create(0.9 * W + 1.0, 0.9 * W + 3.0, (W - 1) / 2.0 + 0.25, (H - 1) / 2.0 - 0.5, W, H).value();
  cam.T_world_camera = Eigen::Translation3d(0.1, -0.2, 1.3) * Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized());
  return cam;
}

struct every_third {  // a user mask model
  int w, h;
  [[nodiscard]] bool operator()(int x, int y) const { return (x + 2 * y) % 3 == 0; }
  [[nodiscard]] int width() const { return w; }
  [[nodiscard]] int height() const { return h; }
};
static_assert(mask_like<every_third>);
static_assert(mask_like<binary_mask>);
static_assert(mask_like<label_mask<std::uint16_t>>);

}  // namespace

TEST_CASE("backproject: points lie on the true surfaces of the synthetic scene") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(160, 120));
  auto pc = backproject(s.depth_view_m(), s.cam, {.frame = cloud_frame::world});
  REQUIRE(pc);
  CHECK(pc->size() == 160u * 120u - s.invalid_count);
  CHECK(pc->consistent());
  double worst = 0.0;
  for (std::size_t i = 0; i < pc->size(); ++i) {
    const Eigen::Vector3d p = pc->xyz[i].cast<double>();
    worst = std::max(worst, s.distance_to_surface(p));
  }
  // 1 mm depth noise (Box-Muller tails stay below ~6 sigma at this pixel count).
  CHECK(worst < 0.007);
  // Camera frame: z is the noisy depth, close to depth_true.
  auto pcam = backproject(s.depth_view_m(), s.cam);
  REQUIRE(pcam);
  std::size_t far = 0;
  for (std::size_t i = 0; i < pcam->size(); ++i) {
    const std::uint32_t idx = pcam->pixel_index[i];
    const float zt = s.depth_true.storage()[idx];
    CHECK(pcam->xyz[i].z() == s.depth.storage()[idx]);
    if (std::abs(pcam->xyz[i].z() - zt) > 0.006f) ++far;
  }
  CHECK(far == 0);
}

TEST_CASE("backproject: counts and points equal the brute-force loop (f32 and u16)") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(203, 151, 5));  // odd sizes: tails
  for (const cloud_frame f : {cloud_frame::camera, cloud_frame::world}) {
    const backproject_options opt{.frame = f};
    auto a = backproject(s.depth_view_m(), s.cam, opt);
    REQUIRE(a);
    check_same(*a, brute_force(s.depth_view_m(), s.cam, opt));
    auto b = backproject(s.depth_view_mm(), s.cam, opt);
    REQUIRE(b);
    check_same(*b, brute_force(s.depth_view_mm(), s.cam, opt));
    // Same pixels; points within the millimetre quantisation.
    REQUIRE(a->size() == b->size());
    CHECK(a->pixel_index == b->pixel_index);
    float worst = 0.0f;
    for (std::size_t i = 0; i < a->size(); ++i) worst = std::max(worst, (a->xyz[i] - b->xyz[i]).norm());
    CHECK(worst < 0.0006f);  // 0.5 mm along a ray of slope < 0.6
  }
}

TEST_CASE("backproject: invalid depth values never become points") {
  for (const int W : {1, 3, 7, 8, 9, 15, 16, 17, 31, 33, 64, 100}) {
    const int H = 5;
    const image<float> d = nasty_depth(W, H, static_cast<std::uint32_t>(W));
    const camera cam = camera_for(W, H);
    const depth_view<float> dv(d.view());
    for (const backproject_options& opt :
         {backproject_options{}, backproject_options{.min_depth = 0.5f, .max_depth = 2.0f},
          backproject_options{.min_depth = 1.0f, .max_depth = 1.0f}, backproject_options{.frame = cloud_frame::world},
          backproject_options{.min_depth = -5.0f}}) {
      auto pc = backproject(dv, cam, opt);
      REQUIRE(pc);
      check_same(*pc, brute_force(dv, cam, opt));
      for (const auto& p : pc->xyz) CHECK(p.allFinite());
      // Also into an exactly sized buffer (the end of the buffer takes the checked path).
      std::vector<Eigen::Vector3f> buf(pc->size());
      index_vector pix(pc->size());
      auto n = backproject_into(dv, cam, opt, std::span<Eigen::Vector3f>(buf), std::span<std::uint32_t>(pix));
      REQUIRE(n);
      CHECK(*n == pc->size());
      CHECK(buf == pc->xyz);
      CHECK(pix == pc->pixel_index);
    }
  }
}

TEST_CASE("backproject: min/max depth bounds are inclusive") {
  image<float> d(4, 1);
  d.storage() = {0.5f, 1.0f, 1.5f, 2.0f};
  const camera cam = camera_for(4, 1);
  auto pc = backproject(depth_view<float>(d.view()), cam, {.min_depth = 1.0f, .max_depth = 1.5f});
  REQUIRE(pc);
  CHECK(pc->pixel_index == index_vector{1, 2});
  auto one = backproject(depth_view<float>(d.view()), cam, {.min_depth = 2.0f, .max_depth = 2.0f});
  REQUIRE(one);
  CHECK(one->pixel_index == index_vector{3});
  // uint16 with its scale: 1500 units at scale 1000 is 1.5 m.
  image<std::uint16_t> u(3, 1);
  u.storage() = {0, 1500, 65535};
  auto pu = backproject(depth_view<std::uint16_t>(u.view(), 1000.0f), camera_for(3, 1), {.max_depth = 2.0f});
  REQUIRE(pu);
  REQUIRE(pu->size() == 1);
  CHECK(pu->pixel_index[0] == 1);
  CHECK(pu->xyz[0].z() == doctest::Approx(1.5).epsilon(1e-6));
}

TEST_CASE("backproject: roi and stride equal the brute-force loop") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(120, 90, 9));
  std::mt19937 rng(42);
  for (int t = 0; t < 60; ++t) {
    const int w = 1 + static_cast<int>(rng() % 120), h = 1 + static_cast<int>(rng() % 90);
    const int x = static_cast<int>(rng() % static_cast<unsigned>(120 - w + 1));
    const int y = static_cast<int>(rng() % static_cast<unsigned>(90 - h + 1));
    const int stride = 1 + static_cast<int>(rng() % 5);
    const backproject_options opt{.stride = stride, .roi = pixel_roi{x, y, w, h},
                                  .frame = t % 2 ? cloud_frame::world : cloud_frame::camera};
    auto pc = backproject(s.depth_view_m(), s.cam, opt);
    REQUIRE(pc);
    check_same(*pc, brute_force(s.depth_view_m(), s.cam, opt));
    auto pu = backproject(s.depth_view_mm(), s.cam, opt);
    REQUIRE(pu);
    check_same(*pu, brute_force(s.depth_view_mm(), s.cam, opt));
    // Organised output has the sampled grid's shape and NaN where invalid.
    auto org = backproject_organized(s.depth_view_m(), s.cam, opt);
    REQUIRE(org);
    CHECK(org->width() == (w - 1) / stride + 1);
    CHECK(org->height() == (h - 1) / stride + 1);
    std::size_t k = 0, bad = 0;
    for (int j = 0; j < org->height(); ++j)
      for (int i = 0; i < org->width(); ++i) {
        const std::uint32_t idx = static_cast<std::uint32_t>((y + j * stride) * 120 + x + i * stride);
        const Eigen::Vector3f& p = (*org)(i, j);
        if (k < pc->size() && pc->pixel_index[k] == idx) {
          if (!(p == pc->xyz[k])) ++bad;
          ++k;
        } else if (!std::isnan(p.x()) || !std::isnan(p.y()) || !std::isnan(p.z())) {
          ++bad;
        }
      }
    CHECK(k == pc->size());
    CHECK(bad == 0);
  }
}

TEST_CASE("backproject: world frame is T_world_camera times the camera frame") {
  const sim::scene s = sim::render(sim::scene_config::tabletop(96, 72));
  auto c = backproject(s.depth_view_m(), s.cam);
  auto w = backproject(s.depth_view_m(), s.cam, {.frame = cloud_frame::world});
  REQUIRE(c);
  REQUIRE(w);
  REQUIRE(c->size() == w->size());
  double worst = 0;
  for (std::size_t i = 0; i < c->size(); ++i)
    worst = std::max(worst, (s.cam.T_world_camera * c->xyz[i].cast<double>() - w->xyz[i].cast<double>()).norm());
  CHECK(worst < 1e-5);
  // Table points are at world z = 0 within the noise.
  for (std::size_t i = 0; i < w->size(); ++i)
    if (s.labels.storage()[w->pixel_index[i]] == 0) CHECK(std::abs(w->xyz[i].z()) < 0.006f);
}

TEST_CASE("backproject: masks (binary, uint8 and uint16 labels, a user model) equal brute force") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(150, 110, 3));
  const int W = 150, H = 110;
  image<std::uint16_t> labels16(W, H);
  for (std::size_t i = 0; i < labels16.storage().size(); ++i) labels16.storage()[i] = static_cast<std::uint16_t>(s.labels.storage()[i] * 300);
  // A binary mask with ragged edges, single pixels and values other than 1.
  image<std::uint8_t> bin(W, H);
  std::mt19937 rng(42);
  for (auto& b : bin.storage()) b = (rng() % 3 == 0) ? static_cast<std::uint8_t>(1 + rng() % 255) : 0;
  for (int y = 20; y < 80; ++y)
    for (int x = 30; x < 120; ++x) bin(x, y) = 255;
  for (const backproject_options& opt :
       {backproject_options{}, backproject_options{.stride = 2}, backproject_options{.roi = pixel_roi{17, 9, 101, 77}},
        backproject_options{.stride = 3, .roi = pixel_roi{5, 5, 140, 100}, .frame = cloud_frame::world},
        backproject_options{.min_depth = 0.9f, .max_depth = 1.1f}}) {
    {
      const binary_mask m{bin.view()};
      auto pc = backproject(s.depth_view_m(), m, s.cam, opt);
      REQUIRE(pc);
      check_same(*pc, brute_force(s.depth_view_m(), s.cam, opt, [&](int x, int y) { return m(x, y); }));
      auto pu = backproject(s.depth_view_mm(), m, s.cam, opt);
      REQUIRE(pu);
      check_same(*pu, brute_force(s.depth_view_mm(), s.cam, opt, [&](int x, int y) { return m(x, y); }));
    }
    for (std::uint8_t label = 0; label <= 4; ++label) {
      const label_mask<std::uint8_t> m{s.labels.view(), label};
      auto pc = backproject(s.depth_view_m(), m, s.cam, opt);
      REQUIRE(pc);
      check_same(*pc, brute_force(s.depth_view_m(), s.cam, opt, [&](int x, int y) { return m(x, y); }));
      const label_mask<std::uint16_t> m16{labels16.view(), static_cast<std::uint16_t>(label * 300)};
      auto p16 = backproject(s.depth_view_m(), m16, s.cam, opt);
      REQUIRE(p16);
      CHECK(p16->pixel_index == pc->pixel_index);
    }
    const every_third m{W, H};
    auto pc = backproject(s.depth_view_m(), m, s.cam, opt);
    REQUIRE(pc);
    check_same(*pc, brute_force(s.depth_view_m(), s.cam, opt, [&](int x, int y) { return m(x, y); }));
  }
  // The labels partition the image: the per-label clouds add up to the full cloud.
  std::size_t total = 0;
  for (std::uint8_t label = 0; label <= 4; ++label)
    total += backproject(s.depth_view_m(), label_mask<std::uint8_t>{s.labels.view(), label}, s.cam)->size();
  CHECK(total == backproject(s.depth_view_m(), s.cam)->size());
  // An empty mask gives no points, not an error.
  const image<std::uint8_t> none(W, H, 0);
  auto e = backproject(s.depth_view_m(), binary_mask{none.view()}, s.cam);
  REQUIRE(e);
  CHECK(e->empty());
}

TEST_CASE("backproject (owning): mostly invalid depth and masks of single pixels equal the caller-buffer calls") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(131, 97, 9));
  image<float> sparse = s.depth;
  for (std::size_t i = 0; i < sparse.storage().size(); ++i)
    if (i % 4 != 0) sparse.storage()[i] = 0.0f;  // 75 % invalid: the owning call shrinks its storage
  const depth_view<float> dv{sparse.view(), 1.0f};
  image<std::uint8_t> dots(131, 97, 0);
  for (int y = 0; y < 97; y += 3)
    for (int x = y % 5; x < 131; x += 7) dots(x, y) = 1;
  for (int x = 0; x < 131; ++x) dots(x, 50) = 1;  // a full row
  for (const backproject_options& opt :
       {backproject_options{}, backproject_options{.roi = pixel_roi{3, 4, 120, 80}, .frame = cloud_frame::world}}) {
    auto pc = backproject(dv, s.cam, opt);
    REQUIRE(pc);
    check_same(*pc, brute_force(dv, s.cam, opt));
    std::vector<Eigen::Vector3f> buf(sparse.storage().size());
    std::vector<std::uint32_t> pix(sparse.storage().size());
    auto n = backproject_into(dv, s.cam, opt, std::span<Eigen::Vector3f>(buf), std::span<std::uint32_t>(pix));
    REQUIRE(n);
    REQUIRE(*n == pc->size());
    for (std::size_t i = 0; i < *n; ++i) {
      CHECK(buf[i] == pc->xyz[i]);
      CHECK(pix[i] == pc->pixel_index[i]);
    }
    const binary_mask m{dots.view()};
    auto pm = backproject(s.depth_view_m(), m, s.cam, opt);
    REQUIRE(pm);
    check_same(*pm, brute_force(s.depth_view_m(), s.cam, opt, [&](int x, int y) { return m(x, y); }));
    auto ps = backproject(dv, m, s.cam, opt);
    REQUIRE(ps);
    check_same(*ps, brute_force(dv, s.cam, opt, [&](int x, int y) { return m(x, y); }));
  }
}

TEST_CASE("backproject: strided (padded) image rows") {
  const int W = 37, H = 11, pitch = 45;
  const image<float> d = nasty_depth(W, H, 7);
  std::vector<float> padded(static_cast<std::size_t>(pitch * H), 9.0f);  // padding is valid depth: must not leak
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) padded[static_cast<std::size_t>(y * pitch + x)] = d(x, y);
  const depth_view<float> dv(image_view<float>(padded.data(), W, H, pitch * 4));
  const camera cam = camera_for(W, H);
  auto pc = backproject(dv, cam);
  REQUIRE(pc);
  check_same(*pc, brute_force(depth_view<float>(d.view()), cam, {}));
}

TEST_CASE("backproject: rgb fusion takes the colour of each point's pixel") {
  const sim::scene s = sim::render(sim::scene_config::tabletop(80, 60));
  auto pc = backproject(s.depth_view_mm(), s.rgb.view(), s.cam, {.stride = 2});
  REQUIRE(pc);
  REQUIRE(pc->has_rgb());
  REQUIRE(pc->rgb.size() == pc->size());
  auto plain = backproject(s.depth_view_mm(), s.cam, {.stride = 2});
  REQUIRE(plain);
  CHECK(plain->xyz == pc->xyz);
  for (std::size_t i = 0; i < pc->size(); ++i) CHECK(pc->rgb[i] == s.rgb.storage()[pc->pixel_index[i]]);
}

TEST_CASE("backproject_into: writes pixel indices, reports the needed size") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(64, 48));
  const std::size_t n = 64u * 48u - s.invalid_count;
  std::vector<Eigen::Vector3f> xyz(64 * 48);
  std::vector<std::uint32_t> pix(64 * 48);
  auto r = backproject_into(s.depth_view_m(), s.cam, {}, std::span<Eigen::Vector3f>(xyz), std::span<std::uint32_t>(pix));
  REQUIRE(r);
  CHECK(*r == n);
  for (std::size_t i = 0; i < n; ++i) {
    CHECK(s.depth.storage()[pix[i]] > 0.0f);
    if (i) CHECK(pix[i] > pix[i - 1]);
  }
  // Too small by one: an error that says how many are needed.
  std::vector<Eigen::Vector3f> small(n - 1);
  auto e = backproject_into(s.depth_view_m(), s.cam, {}, std::span<Eigen::Vector3f>(small));
  REQUIRE_FALSE(e);
  CHECK(e.error().code == core_errc::buffer_too_small);
  CHECK(e.error().message.find(std::to_string(n)) != std::string::npos);
  // The pixel buffer too small is the same error.
  std::vector<std::uint32_t> pix_small(10);
  auto e2 = backproject_into(s.depth_view_m(), s.cam, {}, std::span<Eigen::Vector3f>(xyz), std::span<std::uint32_t>(pix_small));
  REQUIRE_FALSE(e2);
  CHECK(e2.error().code == core_errc::buffer_too_small);
  // Masked, too small.
  const label_mask<std::uint8_t> m{s.labels.view(), 1};
  const std::size_t nm = backproject(s.depth_view_m(), m, s.cam)->size();
  REQUIRE(nm > 2);
  std::vector<Eigen::Vector3f> msmall(nm - 2);
  auto e3 = backproject_into(s.depth_view_m(), m, s.cam, {}, std::span<Eigen::Vector3f>(msmall));
  REQUIRE_FALSE(e3);
  CHECK(e3.error().code == core_errc::buffer_too_small);
  CHECK(e3.error().message.find(std::to_string(nm)) != std::string::npos);
  // An empty output is fine when nothing is valid.
  const image<float> zeros(8, 8, 0.0f);
  auto z = backproject_into(depth_view<float>(zeros.view()), camera_for(8, 8), {}, std::span<Eigen::Vector3f>{});
  REQUIRE(z);
  CHECK(*z == 0);
}

TEST_CASE("backproject: every bad input is an error with its code") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(64, 48));
  const auto d = s.depth_view_m();
  auto code = [](const auto& r) { return r.error().code; };

  camera wrong = s.cam;
  wrong.intrinsics.width = 65;
  CHECK(code(backproject(d, wrong)) == core_errc::shape_mismatch);
  CHECK(code(backproject_organized(d, wrong)) == core_errc::shape_mismatch);
  const image<std::uint8_t> m_small(63, 48, 1);
  CHECK(code(backproject(d, binary_mask{m_small.view()}, s.cam)) == core_errc::shape_mismatch);
  const image<rgb8> rgb_small(64, 47);
  CHECK(code(backproject(d, rgb_small.view(), s.cam)) == core_errc::shape_mismatch);

  CHECK(code(backproject(d, s.cam, {.stride = 0})) == core_errc::invalid_settings);
  CHECK(code(backproject(d, s.cam, {.stride = -3})) == core_errc::invalid_settings);
  CHECK(code(backproject(d, s.cam, {.min_depth = 2.0f, .max_depth = 1.0f})) == core_errc::invalid_settings);
  CHECK(code(backproject(d, s.cam, {.min_depth = nan_f})) == core_errc::invalid_settings);
  CHECK(code(backproject(d, s.cam, {.max_depth = nan_f})) == core_errc::invalid_settings);
  CHECK(code(backproject(d, s.cam, {.roi = pixel_roi{-1, 0, 10, 10}})) == core_errc::out_of_range);
  CHECK(code(backproject(d, s.cam, {.roi = pixel_roi{60, 0, 5, 10}})) == core_errc::out_of_range);
  CHECK(code(backproject(d, s.cam, {.roi = pixel_roi{0, 40, 5, 9}})) == core_errc::out_of_range);
  CHECK(code(backproject(d, s.cam, {.roi = pixel_roi{0, 0, 0, 10}})) == core_errc::invalid_settings);
  CHECK(code(backproject(d, s.cam, {.roi = pixel_roi{0, 0, 4, -1}})) == core_errc::invalid_settings);
  CHECK(code(backproject(d, s.cam, {.roi = pixel_roi{std::numeric_limits<int>::max(), 0, 4, 4}})) ==
        core_errc::out_of_range);
  CHECK(code(backproject(d, s.cam, {.roi = pixel_roi{2, 2, std::numeric_limits<int>::max(), 4}})) ==
        core_errc::out_of_range);
  CHECK(backproject(d, s.cam, {.roi = pixel_roi{0, 0, 64, 48}}));  // the whole image is fine

  camera bad_k = s.cam;
  bad_k.intrinsics.fx = 0.0;
  CHECK(code(backproject(d, bad_k)) == core_errc::invalid_argument);
  bad_k.intrinsics.fx = nan_f;
  CHECK(code(backproject(d, bad_k)) == core_errc::invalid_argument);
  camera bad_pose = s.cam;
  bad_pose.T_world_camera.matrix()(0, 3) = nan_f;
  CHECK(code(backproject(d, bad_pose, {.frame = cloud_frame::world})) == core_errc::invalid_argument);
  CHECK(backproject(d, bad_pose));  // the pose is unused in the camera frame

  // Absurd size: rejected before any pixel is read.
  const float one = 1.0f;
  const depth_view<float> huge(image_view<float>(&one, 40000, 1, 40000 * 4));
  camera huge_cam;
  huge_cam.intrinsics = pinhole{100, 100, 0, 0, 40000, 1};
  CHECK(code(backproject(huge, huge_cam)) == core_errc::too_large);
  std::vector<Eigen::Vector3f> buf(4);
  CHECK(code(backproject_into(huge, huge_cam, {}, std::span<Eigen::Vector3f>(buf))) == core_errc::too_large);

  // Empty depth with matching (invalid) intrinsics.
  const depth_view<float> empty{};
  CHECK(code(backproject(empty, camera{})) == core_errc::invalid_argument);
}

TEST_CASE("backproject: the baseline, AVX2 and AVX-512 kernels give identical output") {
  for (const int stride : {1, 2, 3})
  for (const int W : {5, 8, 23, 31, 33, 34, 35, 64, 129}) {
    CAPTURE(stride);
    CAPTURE(W);
    const int H = 9;
    const image<float> d = nasty_depth(W, H, static_cast<std::uint32_t>(100 + W));
    const image<std::uint16_t> u = to_millimetres(d);
    const camera cam = camera_for(W, H);
    for (const cloud_frame f : {cloud_frame::camera, cloud_frame::world}) {
      const backproject_options opt{.min_depth = 0.3f, .stride = stride, .frame = f};
      auto run = [&](auto depth, int isa) {  // 0 baseline, 1 AVX2, 2 / 3 AVX-512 (when the CPU has it)
        auto plan = detail::make_lift_plan(depth, cam, opt).value();
        plan.compress_store = isa == 3;  // AVX-512 pixel indices: 3 memory-form compress store, 2 register form
        std::vector<Eigen::Vector3f> xyz(depth.pixels().size());
        std::vector<std::uint32_t> pix(depth.pixels().size());
        detail::lift_outcome r;
        using T = typename decltype(depth)::value_type;
#if GVLA_DETAIL_X86_DISPATCH
#if GVLA_DETAIL_AVX512
        if (isa >= 2 && detail::cpu_has_avx512()) {
          r = plan.world ? detail::lift_dense_avx512<T, true, true>(plan, depth.pixels(), xyz.front().data(), pix.data(), xyz.size())
                         : detail::lift_dense_avx512<T, false, true>(plan, depth.pixels(), xyz.front().data(), pix.data(), xyz.size());
        } else
#endif
        if (isa >= 1 && detail::cpu_has_avx2()) {
          r = plan.world ? detail::lift_dense_avx2<T, true, true>(plan, depth.pixels(), xyz.front().data(), pix.data(), xyz.size())
                         : detail::lift_dense_avx2<T, false, true>(plan, depth.pixels(), xyz.front().data(), pix.data(), xyz.size());
        } else
#endif
        {
          (void)isa;
          r = plan.world ? detail::lift_dense_default<T, true, true>(plan, depth.pixels(), xyz.front().data(), pix.data(), xyz.size())
                         : detail::lift_dense_default<T, false, true>(plan, depth.pixels(), xyz.front().data(), pix.data(), xyz.size());
        }
        REQUIRE_FALSE(r.overflow);
        xyz.resize(r.written);
        pix.resize(r.written);
        // Without pixel indices (a separate kernel instantiation): the same points.
        std::vector<Eigen::Vector3f> xyz_only(depth.pixels().size());
        detail::lift_outcome r2;
#if GVLA_DETAIL_X86_DISPATCH
#if GVLA_DETAIL_AVX512
        if (isa >= 2 && detail::cpu_has_avx512()) {
          r2 = plan.world ? detail::lift_dense_avx512<T, true, false>(plan, depth.pixels(), xyz_only.front().data(), nullptr, xyz_only.size())
                          : detail::lift_dense_avx512<T, false, false>(plan, depth.pixels(), xyz_only.front().data(), nullptr, xyz_only.size());
        } else
#endif
        if (isa >= 1 && detail::cpu_has_avx2()) {
          r2 = plan.world ? detail::lift_dense_avx2<T, true, false>(plan, depth.pixels(), xyz_only.front().data(), nullptr, xyz_only.size())
                          : detail::lift_dense_avx2<T, false, false>(plan, depth.pixels(), xyz_only.front().data(), nullptr, xyz_only.size());
        } else
#endif
        {
          r2 = plan.world ? detail::lift_dense_default<T, true, false>(plan, depth.pixels(), xyz_only.front().data(), nullptr, xyz_only.size())
                          : detail::lift_dense_default<T, false, false>(plan, depth.pixels(), xyz_only.front().data(), nullptr, xyz_only.size());
        }
        REQUIRE_FALSE(r2.overflow);
        xyz_only.resize(r2.written);
        CHECK(xyz_only == xyz);
        return std::make_pair(xyz, pix);
      };
      const auto a = run(depth_view<float>(d.view()), 0);
      const auto c = run(depth_view<std::uint16_t>(u.view(), 1000.0f), 0);
      CHECK(c.second.size() > 0);
      for (const int isa : {1, 2, 3}) {
        const auto b = run(depth_view<float>(d.view()), isa);
        CHECK(a.first == b.first);
        CHECK(a.second == b.second);
        const auto e = run(depth_view<std::uint16_t>(u.view(), 1000.0f), isa);
        CHECK(c.first == e.first);
        CHECK(c.second == e.second);
      }
    }
  }
}

TEST_CASE("backproject: the baseline masked kernel equals the dispatched one") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(133, 97, 4));
  image<std::uint8_t> bin(133, 97);
  std::mt19937 rng(42);
  for (auto& b : bin.storage()) b = (rng() % 4 == 0) ? 0 : static_cast<std::uint8_t>(rng() % 3);
  const auto plan = detail::make_lift_plan(s.depth_view_m(), s.cam, {}).value();
  auto run = [&](const auto& m) {
    using M = std::decay_t<decltype(m)>;
    std::vector<Eigen::Vector3f> xyz(133 * 97);
    index_vector pix(133 * 97);
    const auto r = detail::lift_masked_default<float, M, false, true>(plan, s.depth.view(), m, xyz.front().data(), pix.data(), xyz.size());
    pix.resize(r.written);
    xyz.resize(r.written);
    auto want = backproject(s.depth_view_m(), m, s.cam).value();
    CHECK(pix == want.pixel_index);
    CHECK(xyz == want.xyz);
  };
  run(binary_mask{bin.view()});
  for (std::uint8_t l = 0; l <= 4; ++l) run(label_mask<std::uint8_t>{s.labels.view(), l});
}

TEST_CASE("backproject: the masked scanners and lifts of every instruction set equal brute force") {
  // Widths around the 32- and 64-byte scan steps; masks of runs of every length (1..80),
  // far-apart parts on one row, set pixels at both row ends and in the last pixel of the
  // image, empty rows, and float / uint16 depth with invalid pixels inside the runs.
  for (const int W : {7, 31, 63, 64, 65, 129, 200}) {
    CAPTURE(W);
    const int H = 23;
    const image<float> d = nasty_depth(W, H, static_cast<std::uint32_t>(7 + W));
    const image<std::uint16_t> u = to_millimetres(d);
    image<std::uint8_t> labels(W, H, 0);
    std::mt19937 rng(static_cast<std::uint32_t>(W));
    for (int y = 0; y < H; ++y) {
      if (y % 5 == 4) continue;  // empty rows
      int x = static_cast<int>(rng() % 3);
      while (x < W) {
        const int len = 1 + static_cast<int>(rng() % 80);
        for (int k = x; k < std::min(W, x + len); ++k) labels(k, y) = 2;
        x += len + 1 + static_cast<int>(rng() % 90);
      }
      if (y % 3 == 0) labels(0, y) = 2;
      if (y % 3 == 1) labels(W - 1, y) = 2;
    }
    labels(W - 1, H - 1) = 2;
    const camera cam = camera_for(W, H);
    const label_mask<std::uint8_t> lm{labels.view(), 2};
    const binary_mask bm{labels.view()};
    for (const cloud_frame f : {cloud_frame::camera, cloud_frame::world}) {
      const backproject_options opt{.min_depth = 0.3f, .frame = f};
      auto check_all = [&](auto depth, const auto& m) {
        using M = std::decay_t<decltype(m)>;
        using T = typename decltype(depth)::value_type;
        auto plan = detail::make_lift_plan(depth, cam, opt).value();
        // The baseline kernel against the oracle; every other version must equal it exactly.
        point_cloud want;
        want.xyz.resize(static_cast<std::size_t>(W * H));
        want.pixel_index.resize(static_cast<std::size_t>(W * H));
        const auto rb = plan.world ? detail::lift_masked_default<T, M, true, true>(plan, depth.pixels(), m, want.xyz.front().data(), want.pixel_index.data(), want.xyz.size())
                                   : detail::lift_masked_default<T, M, false, true>(plan, depth.pixels(), m, want.xyz.front().data(), want.pixel_index.data(), want.xyz.size());
        REQUIRE_FALSE(rb.overflow);
        want.xyz.resize(rb.written);
        want.pixel_index.resize(rb.written);
        check_same(want, brute_force(depth, cam, opt, [&](int x, int y) { return m(x, y); }));
        CHECK(want.size() > 0);
        // The row extents: first to last set pixel of every row that has one.
        std::vector<detail::mask_extent> ext_default, ext;
        const std::size_t total = detail::collect_extents_default(plan, m, ext_default);
        std::size_t brute_total = 0;
        for (int y = 0; y < H; ++y) {
          int first = -1, last = -1;
          for (int x = 0; x < W; ++x)
            if (m(x, y)) {
              if (first < 0) first = x;
              last = x;
            }
          if (first >= 0) brute_total += static_cast<std::size_t>(last - first + 1);
        }
        CHECK(total == brute_total);
        CHECK(detail::collect_extents(plan, m, ext) == total);
        REQUIRE(ext.size() == ext_default.size());
        for (std::size_t i = 0; i < ext.size(); ++i) {
          CHECK(ext[i].y == ext_default[i].y);
          CHECK(ext[i].begin == ext_default[i].begin);
          CHECK(ext[i].end == ext_default[i].end);
        }
        for (const bool compress_store : {false, true}) {
          plan.compress_store = compress_store;
          std::vector<Eigen::Vector3f> xyz(total);
          index_vector pix(total);
          const auto re = plan.world ? detail::lift_masked<T, M, true, true>(plan, depth.pixels(), m, xyz.front().data(), pix.data(), total, ext)
                                     : detail::lift_masked<T, M, false, true>(plan, depth.pixels(), m, xyz.front().data(), pix.data(), total, ext);
          REQUIRE_FALSE(re.overflow);
          xyz.resize(re.written);
          pix.resize(re.written);
          CHECK(xyz == want.xyz);
          CHECK(pix == want.pixel_index);
          // The baseline kernel inside the extents.
          std::vector<Eigen::Vector3f> xyz_b(total);
          index_vector pix_b(total);
          const auto rd = plan.world ? detail::lift_masked_default<T, M, true, true>(plan, depth.pixels(), m, xyz_b.front().data(), pix_b.data(), total, ext)
                                     : detail::lift_masked_default<T, M, false, true>(plan, depth.pixels(), m, xyz_b.front().data(), pix_b.data(), total, ext);
          REQUIRE_FALSE(rd.overflow);
          xyz_b.resize(rd.written);
          pix_b.resize(rd.written);
          CHECK(xyz_b == want.xyz);
          CHECK(pix_b == want.pixel_index);
          std::vector<Eigen::Vector3f> xyz2(W * H);
          index_vector pix2(W * H);
          const auto r = plan.world ? detail::lift_masked<T, M, true, true>(plan, depth.pixels(), m, xyz2.front().data(), pix2.data(), xyz2.size())
                                    : detail::lift_masked<T, M, false, true>(plan, depth.pixels(), m, xyz2.front().data(), pix2.data(), xyz2.size());
          REQUIRE_FALSE(r.overflow);
          xyz2.resize(r.written);
          pix2.resize(r.written);
          CHECK(xyz2 == want.xyz);
          CHECK(pix2 == want.pixel_index);
        }
        // The public calls: owning, and into a buffer of exactly the needed size (the
        // kernels never write past it) and of one point less (buffer_too_small).
        const point_cloud owned = backproject(depth, m, cam, opt).value();
        CHECK(owned.xyz == want.xyz);
        CHECK(owned.pixel_index == want.pixel_index);
        std::vector<Eigen::Vector3f> exact(want.size());
        CHECK(backproject_into(depth, m, cam, opt, std::span<Eigen::Vector3f>(exact)).value() == want.size());
        CHECK(exact == want.xyz);
        if (!want.xyz.empty()) {
          std::vector<Eigen::Vector3f> small(want.size() - 1);
          const auto r_small = backproject_into(depth, m, cam, opt, std::span<Eigen::Vector3f>(small));
          REQUIRE_FALSE(r_small);
          CHECK(r_small.error().code == core_errc::buffer_too_small);
        }
      };
      check_all(depth_view<float>(d.view()), lm);
      check_all(depth_view<float>(d.view()), bm);
      check_all(depth_view<std::uint16_t>(u.view(), 1000.0f), lm);
      check_all(depth_view<std::uint16_t>(u.view(), 1000.0f), bm);
    }
  }
}

TEST_CASE("backproject: the reverse byte-mask search of every instruction set finds the last set pixel") {
  for (const int W : {1, 5, 31, 32, 33, 63, 64, 65, 100, 130, 257}) {
    std::vector<std::uint8_t> row(static_cast<std::size_t>(W), 0);
    std::mt19937 rng(static_cast<std::uint32_t>(W));
    for (int trial = 0; trial < 40; ++trial) {
      std::fill(row.begin(), row.end(), std::uint8_t{0});
      const int from = static_cast<int>(rng() % static_cast<unsigned>(W));
      row[static_cast<std::size_t>(from)] = 3;
      const int extra = static_cast<int>(rng() % 3);
      for (int k = 0; k < extra; ++k) row[from + rng() % static_cast<unsigned>(W - from)] = (k % 2) ? 3 : 1;
      int want_label = from, want_bin = from;
      for (int x = from; x < W; ++x) {
        if (row[static_cast<std::size_t>(x)] == 3) want_label = x;
        if (row[static_cast<std::size_t>(x)] != 0) want_bin = x;
      }
      const std::uint64_t pat = 0x0303030303030303ull;
      CHECK(detail::last_set_in_row<label_mask<std::uint8_t>>(row.data(), W, from, pat) == want_label);
      CHECK(detail::last_set_in_row<binary_mask>(row.data(), W, from, 0) == want_bin);
#if GVLA_DETAIL_X86_DISPATCH
      if (detail::cpu_has_avx2()) {
        CHECK(detail::last_set_in_row_avx2<label_mask<std::uint8_t>>(row.data(), W, from, pat) == want_label);
        CHECK(detail::last_set_in_row_avx2<binary_mask>(row.data(), W, from, 0) == want_bin);
      }
#endif
#if GVLA_DETAIL_AVX512
      if (detail::cpu_has_avx512()) {
        CHECK(detail::last_set_in_row_avx512<label_mask<std::uint8_t>>(row.data(), W, from, pat) == want_label);
        CHECK(detail::last_set_in_row_avx512<binary_mask>(row.data(), W, from, 0) == want_bin);
        CHECK(detail::next_state_avx512<label_mask<std::uint8_t>>(row.data(), 0, W, true, pat) ==
              detail::next_state<label_mask<std::uint8_t>>(row.data(), 0, W, true, pat));
        CHECK(detail::next_state_avx512<binary_mask>(row.data(), from, W, false, 0) ==
              detail::next_state<binary_mask>(row.data(), from, W, false, 0));
      }
#endif
    }
  }
}

TEST_CASE("backproject_options::validate: every field, and every entry point returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = core_errc::invalid_settings;
  CHECK(backproject_options{}.validate());
  backproject_options o;
  std::string field;
  SUBCASE("min_depth") {
    field = "backproject_options::min_depth";
    o.min_depth = nan_f;
  }
  SUBCASE("max_depth") {
    field = "backproject_options::max_depth";
    o.max_depth = nan_f;
    check_setting_error(o.validate(), bad, field);
    o.min_depth = 1.0f;
    o.max_depth = 0.5f;
  }
  SUBCASE("stride") {
    field = "backproject_options::stride";
    o.stride = 0;
  }
  SUBCASE("roi.width") {
    field = "backproject_options::roi.width";
    o.roi = pixel_roi{0, 0, 0, 4};
  }
  SUBCASE("roi.height") {
    field = "backproject_options::roi.height";
    o.roi = pixel_roi{0, 0, 4, -2};
  }
  SUBCASE("frame") {
    field = "backproject_options::frame";
    o.frame = static_cast<cloud_frame>(5);
  }
  if (!field.empty()) {
    check_setting_error(o.validate(), bad, field);
    const image<float> img(8, 6, 1.0f);
    const depth_view<float> d(img.view());
    camera cam;
    cam.intrinsics = pinhole::create(10, 10, 4, 3, 8, 6).value();
    const image<std::uint8_t> m(8, 6, 1);
    const image<rgb8> rgb(8, 6);
    std::vector<Eigen::Vector3f> out(48);
    check_setting_error(backproject(d, cam, o), bad, field);
    check_setting_error(backproject(d, binary_mask{m.view()}, cam, o), bad, field);
    check_setting_error(backproject(d, rgb.view(), cam, o), bad, field);
    check_setting_error(backproject_organized(d, cam, o), bad, field);
    check_setting_error(backproject_into(d, cam, o, std::span<Eigen::Vector3f>(out)), bad, field);
  }
}
