// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/lift_stage.hpp"

#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

namespace {

/// Segments from the synthetic scene's labels: object i (label i + 1), roles as given.
std::vector<gvla::object_mask> label_segments(const gvla::sim::scene& s, std::vector<gvla::object_role> roles) {
  std::vector<gvla::object_mask> out;
  for (std::size_t i = 0; i < roles.size(); ++i) {
    gvla::object_mask m;
    m.label = s.config.objects[i].label;
    m.role = roles[i];
    m.mask = gvla::image<std::uint8_t>(s.labels.width(), s.labels.height(), 0);
    for (int y = 0; y < s.labels.height(); ++y)
      for (int x = 0; x < s.labels.width(); ++x) m.mask(x, y) = s.labels(x, y) == i + 1 ? 255 : 0;
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace

TEST_CASE("lift_stage: objects in segment order, each with its mask's scene points, and the target") {
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(256, 192, 11));
  const auto scene = gvla::scene_cloud::create(s.depth_view_m(), s.cam).value();
  const auto segs = label_segments(s, {gvla::object_role::other, gvla::object_role::target});
  const auto l = gvla::lift_stage(s.depth_view_m(), s.cam, scene, segs);
  INFO((l.failure ? l.failure->what() : std::string()));
  REQUIRE(l.ok());
  REQUIRE(l.report.objects.size() == 2);
  REQUIRE(l.report.clouds_world.size() == 2);
  CHECK(l.report.objects[0].label == segs[0].label);
  CHECK(l.report.target == std::optional<std::size_t>(1));
  CHECK(l.report.target_object() == &l.report.objects[1]);
  for (std::size_t i = 0; i < 2; ++i) {
    const gvla::label_mask<std::uint8_t> m{s.labels.view(), static_cast<std::uint8_t>(i + 1)};
    const auto ref = gvla::backproject(s.depth_view_m(), m, s.cam,
                                       {.min_depth = 0.05f, .max_depth = 5.0f, .stride = 1, .roi = {}, .frame = gvla::cloud_frame::world});
    REQUIRE(ref.has_value());
    // The cloud is the masked back-projection's points inside the object's depth band.
    std::vector<Eigen::Vector3f> banded;
    for (std::size_t k = 0; k < ref->size(); ++k) {
      const int p = static_cast<int>(ref->pixel_index[k]);
      if (l.report.bands[i].contains(s.depth(p % 256, p / 256))) banded.push_back(ref->xyz[k]);
    }
    CHECK(l.report.clouds_world[i].xyz == banded);
    CHECK(banded.size() + 10 >= ref->size());  // a clean synthetic mask loses (almost) nothing
    // Every lifted point lies on the object's surface (the synthetic truth), within the noise.
    for (const auto& p : l.report.objects[i].points_world) CHECK(s.distance_to_object(i, p) < 0.01);
  }
}

TEST_CASE("lift_stage: failures name their step") {
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(128, 96, 2));
  const auto scene = gvla::scene_cloud::create(s.depth_view_m(), s.cam).value();
  SUBCASE("no target") {
    const auto segs = label_segments(s, {gvla::object_role::other});
    const auto l = gvla::lift_stage(s.depth_view_m(), s.cam, scene, segs);
    REQUIRE_FALSE(l.ok());
    CHECK(l.failure->step == "target");
    CHECK(l.failure->error.code == gvla::perception_errc::no_target);
    CHECK(l.report.objects.size() == 1);  // kept
  }
  SUBCASE("an empty mask") {
    auto segs = label_segments(s, {gvla::object_role::target});
    segs[0].mask = gvla::image<std::uint8_t>(128, 96, 0);
    const auto l = gvla::lift_stage(s.depth_view_m(), s.cam, scene, segs);
    REQUIRE_FALSE(l.ok());
    CHECK(l.failure->step == "lift");
    CHECK(l.failure->error.code == gvla::perception_errc::empty_mask);
    CHECK(l.failure->error.index == 0u);
  }
  SUBCASE("a score that is not finite") {
    auto segs = label_segments(s, {gvla::object_role::target});
    segs[0].score = std::numeric_limits<double>::quiet_NaN();
    const auto l = gvla::lift_stage(s.depth_view_m(), s.cam, scene, segs);
    REQUIRE_FALSE(l.ok());
    CHECK(l.failure->step == "lift");
    CHECK(l.failure->error.code == gvla::core_errc::invalid_argument);
    CHECK(l.failure->error.index == 0u);
  }
  SUBCASE("a mask of another size") {
    auto segs = label_segments(s, {gvla::object_role::target});
    segs[0].mask = gvla::image<std::uint8_t>(64, 96, 255);
    const auto l = gvla::lift_stage(s.depth_view_m(), s.cam, scene, segs);
    REQUIRE_FALSE(l.ok());
    CHECK(l.failure->error.code == gvla::core_errc::shape_mismatch);
  }
}

TEST_CASE("lift_stage: flying pixels at the mask's border do not reach the points or the centre") {
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(320, 240, 4));
  auto segs = label_segments(s, {gvla::object_role::target});
  const gvla::image<std::uint8_t>& m = segs[0].mask;
  const int W = m.width(), H = m.height();
  // Every other border pixel of the block's mask reads 30 cm too far (mixed depth at an edge).
  gvla::image<float> depth = s.depth;
  std::size_t corrupted = 0, border = 0;
  for (int y = 1; y + 1 < H; ++y)
    for (int x = 1; x + 1 < W; ++x) {
      if (!m(x, y)) continue;
      const bool edge = !m(x - 1, y) || !m(x + 1, y) || !m(x, y - 1) || !m(x, y + 1);
      if (edge && depth(x, y) > 0.0f && (border++ % 2) == 0) {
        depth(x, y) += 0.30f;
        ++corrupted;
      }
    }
  REQUIRE(corrupted > 20);
  const gvla::depth_view<float> dv(depth.view());
  const auto scene = gvla::scene_cloud::create(dv, s.cam).value();
  // The truth: the centroid of the mask's valid points in the clean depth.
  const auto clean = gvla::backproject(s.depth_view_m(), gvla::binary_mask{m.view()}, s.cam,
                                       {.min_depth = 0.05f, .max_depth = 5.0f, .stride = 1, .roi = {}, .frame = gvla::cloud_frame::world});
  REQUIRE(clean.has_value());
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : clean->xyz) c += p.cast<double>();
  c /= static_cast<double>(clean->size());

  gvla::lift_options opt;
  opt.sampling.prefer_interior = false;  // the sampler may pick border pixels: the band must keep them out
  const auto l = gvla::lift_stage(dv, s.cam, scene, segs, opt);
  INFO((l.failure ? l.failure->what() : std::string()));
  REQUIRE(l.ok());
  const auto& o = l.report.objects[0];
  for (const auto& p : o.points_world) CHECK(s.distance_to_object(0, p) < 0.01);
  REQUIRE(o.cloud_centre_world.has_value());
  CHECK((o.centre_world() - c).norm() < 0.005);
  CHECK(l.report.clouds_world[0].size() + corrupted <= clean->size() + 1);

  // Without the band, the flying pixels pull the centre away.
  const auto off = gvla::lift_stage(dv, s.cam, scene, segs, opt, {.enabled = false});
  REQUIRE(off.ok());
  CHECK((off.report.objects[0].centre_world() - c).norm() > 0.005);
}

TEST_CASE("depth_band_options: every field is validated") {
  CHECK(gvla::depth_band_options{}.validate().has_value());
  for (const auto& bad : {gvla::depth_band_options{true, 0.0}, gvla::depth_band_options{true, 4.0, 0.0f},
                          gvla::depth_band_options{true, 4.0, 0.05f, 0.01f},
                          gvla::depth_band_options{true, std::nan(""), 0.02f, 0.25f},
                          gvla::depth_band_options{true, 6.0, 0.02f, 0.25f, 0.0f},
                          gvla::depth_band_options{true, 6.0, 0.02f, 0.25f, -0.01f},
                          gvla::depth_band_options{true, 6.0, 0.02f, 0.25f, std::nanf("")}}) {
    const auto r = bad.validate();
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == gvla::perception_errc::invalid_settings);
    CHECK(r.error().message.find("depth_band_options::") != std::string::npos);
  }
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(64, 48, 1));
  const auto scene = gvla::scene_cloud::create(s.depth_view_m(), s.cam).value();
  const auto l = gvla::lift_stage(s.depth_view_m(), s.cam, scene, label_segments(s, {gvla::object_role::target}), {},
                                  gvla::depth_band_options{true, -1.0});
  REQUIRE_FALSE(l.ok());
  CHECK(l.failure->step == "settings");
}

TEST_CASE("robust_depth_band: the median and MAD of nth_element, for continuous, quantised and odd values") {
  std::mt19937 rng{23};
  auto reference = [](std::vector<float> v, const gvla::depth_band_options& opt) {
    const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
    std::nth_element(v.begin(), mid, v.end());
    const float median = *mid;
    for (float& d : v) d = std::abs(d - median);
    std::nth_element(v.begin(), mid, v.end());
    const double mad = *mid;
    const float half = static_cast<float>(std::clamp(opt.mad_scale * 1.4826 * mad, static_cast<double>(opt.min_half_width_m),
                                                     static_cast<double>(opt.max_half_width_m)));
    return gvla::depth_band{median - half, median + half};
  };
  const gvla::depth_band_options opt{
      .min_half_width_m = 1e-6f, .max_half_width_m = 10.0f, .max_gap_m = std::numeric_limits<float>::infinity()};
  for (int trial = 0; trial < 300; ++trial) {
    CAPTURE(trial);
    const std::size_t n = 1 + rng() % 5000;
    std::vector<float> v(n);
    std::uniform_real_distribution<float> d(0.3f, 2.5f);
    for (float& x : v) {
      switch (trial % 4) {
        case 0: x = d(rng); break;                                                      // continuous
        case 1: x = static_cast<float>(static_cast<int>(d(rng) * 1000.0f)) / 1000.0f; break;  // millimetres
        case 2: x = trial % 8 == 2 ? 0.75f : (rng() % 2 ? 0.75f : 0.751f); break;         // two values (or one)
        default: x = rng() % 3 ? d(rng) * 1e-30f : d(rng) * 1e30f; break;                // a wide range
      }
    }
    std::vector<float> k = v;
    const auto mid = k.begin() + static_cast<std::ptrdiff_t>(n / 2);
    std::vector<float> s = v;
    std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(n / 2), s.end());
    CHECK(gvla::detail::kth_smallest(k, n / 2) == s[n / 2]);
    CHECK(std::is_permutation(k.begin(), k.end(), v.begin()));
    (void)mid;
    const gvla::depth_band got = gvla::robust_depth_band(v, opt), ref = reference(v, opt);
    CHECK(got.lo == ref.lo);
    CHECK(got.hi == ref.hi);
  }
  // Values outside the fast path (a negative zero, an infinity): nth_element's answer too.
  for (const std::vector<float>& v : {std::vector<float>{0.5f, -0.0f, 0.25f, 0.0f, 1.0f},
                                      std::vector<float>{std::numeric_limits<float>::infinity(), 0.5f, 0.7f},
                                      std::vector<float>{2.0f}}) {
    std::vector<float> k = v, s = v;
    for (std::size_t i = 0; i < v.size(); ++i) {
      std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(i), s.end());
      CHECK(gvla::detail::kth_smallest(k, i) == s[i]);
    }
  }
}

TEST_CASE("robust_depth_band: the gap cut keeps the depth-connected run about the median (sorted oracle)") {
  // The oracle: the MAD band by nth_element, then the sorted depths inside it walked from
  // the median until two consecutive ones are more than max_gap_m apart.
  auto reference = [](std::vector<float> v, const gvla::depth_band_options& opt) {
    std::vector<float> s = v;
    std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(s.size() / 2), s.end());
    const float median = s[s.size() / 2];
    for (float& d : s) d = std::abs(d - median);
    std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(s.size() / 2), s.end());
    const double mad = s[s.size() / 2];
    const float half = static_cast<float>(std::clamp(opt.mad_scale * 1.4826 * mad, static_cast<double>(opt.min_half_width_m),
                                                     static_cast<double>(opt.max_half_width_m)));
    std::vector<float> z;
    for (const float d : v)
      if (d >= median - half && d <= median + half) z.push_back(d);
    std::sort(z.begin(), z.end());
    std::size_t a = static_cast<std::size_t>(std::find(z.begin(), z.end(), median) - z.begin()), b = a;
    const float gap = opt.max_gap_m + gvla::detail::gap_slack_m;
    while (b + 1 < z.size() && z[b + 1] - z[b] <= gap) ++b;
    while (a > 0 && z[a] - z[a - 1] <= gap) --a;
    return gvla::depth_band{z[a], z[b]};
  };
  std::mt19937 rng{29};
  for (int trial = 0; trial < 400; ++trial) {
    CAPTURE(trial);
    gvla::depth_band_options opt;
    if (trial % 5 == 1) opt.max_gap_m = 0.004f;
    if (trial % 5 == 2) opt.max_gap_m = 1e-6f;  // more than 1 << 16 bins: the sorting path
    if (trial % 5 == 3) opt.max_half_width_m = 10.0f;
    // An object (one or two depth slabs), background clusters behind and in front, a few
    // flying pixels between them; millimetre quantisation on every other trial.
    const std::size_t n = 1 + rng() % 4000;
    std::vector<float> v(n);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const float z0 = 0.4f + u(rng), depth = 0.01f + 0.1f * u(rng), back = 0.01f + 0.1f * u(rng);
    for (float& x : v) {
      const float r = u(rng);
      if (r < 0.8f) x = z0 + depth * u(rng);
      else if (r < 0.93f) x = z0 + depth + back + 0.03f * u(rng);
      else if (r < 0.97f) x = z0 - back - 0.02f * u(rng);
      else x = z0 - 0.1f + 0.4f * u(rng);
      if (trial % 2) x = std::round(x * 1000.0f) / 1000.0f;
    }
    const gvla::depth_band got = gvla::robust_depth_band(v, opt), ref = reference(v, opt);
    CHECK(got.lo == ref.lo);
    CHECK(got.hi == ref.hi);
  }
}

TEST_CASE("robust_depth_band: a background behind a gap is cut inside the MAD band, a continuous surface is kept whole") {
  // 1,000 depths over 0.58-0.62 m (the object's front), 100 continuous over 0.62-0.66 m (its
  // side, seen at a grazing angle), 60 at 0.69-0.70 m (the table through the mask's edge).
  std::vector<float> v;
  for (int i = 0; i < 1000; ++i) v.push_back(0.58f + 0.04f * static_cast<float>(i) / 1000.0f);
  for (int i = 0; i < 100; ++i) v.push_back(0.62f + 0.04f * static_cast<float>(i) / 100.0f);
  for (int i = 0; i < 60; ++i) v.push_back(0.69f + 0.01f * static_cast<float>(i) / 60.0f);
  const gvla::depth_band b = gvla::robust_depth_band(v, {});
  CHECK(b.lo == doctest::Approx(0.58f));
  CHECK(b.hi == doctest::Approx(0.6596f).epsilon(1e-4));
  for (const float z : v) CHECK(b.contains(z) == (z < 0.665f));
  // The MAD cut alone keeps the table (6 x 1.4826 x 1.1 cm reaches past 0.70 m).
  const gvla::depth_band wide = gvla::robust_depth_band(v, {.max_gap_m = std::numeric_limits<float>::infinity()});
  CHECK(wide.contains(0.695f));
  // Millimetre depths 2 cm apart, converted to metres two ways (the float products differ in
  // the last bit): the same band, the gap of exactly 2 cm kept either way.
  std::vector<float> mul, div;
  for (int mm : {600, 600, 601, 602, 603, 603, 604, 624, 625, 650}) {
    mul.push_back(static_cast<float>(mm) * (1.0f / 1000.0f));
    div.push_back(static_cast<float>(mm) / 1000.0f);
  }
  const gvla::depth_band ba = gvla::robust_depth_band(mul, {}), bb = gvla::robust_depth_band(div, {});
  CHECK(ba.hi == doctest::Approx(0.625f));
  CHECK(bb.hi == doctest::Approx(0.625f));
}

TEST_CASE("lift_stage: millimetre depth gives the same objects whether read as uint16 or converted to metres") {
  // The band's ends are depths of the mask; the sampler and the lookup must read those depths
  // the same way (`value * (1 / scale)`), or the pixels at the band's ends drop out on one
  // side only.
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(320, 240, 4));
  const auto mm = s.depth_view_mm();
  gvla::image<float> div(mm.width(), mm.height(), 0.0f);
  for (int y = 0; y < mm.height(); ++y)
    for (int x = 0; x < mm.width(); ++x) div(x, y) = static_cast<float>(mm.pixels()(x, y)) / 1000.0f;
  const gvla::depth_view<float> dv(div.view());
  const auto segs = label_segments(s, {gvla::object_role::target, gvla::object_role::other, gvla::object_role::other});
  const auto scene_mm = gvla::scene_cloud::create(mm, s.cam).value();
  const auto scene_m = gvla::scene_cloud::create(dv, s.cam).value();
  const auto a = gvla::lift_stage(mm, s.cam, scene_mm, segs), b = gvla::lift_stage(dv, s.cam, scene_m, segs);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  for (std::size_t i = 0; i < segs.size(); ++i) {
    CAPTURE(i);
    CHECK(a.report.clouds_world[i].size() == b.report.clouds_world[i].size());
    REQUIRE(a.report.objects[i].points_world.size() == b.report.objects[i].points_world.size());
    for (std::size_t k = 0; k < a.report.objects[i].points_world.size(); ++k)
      CHECK((a.report.objects[i].points_world[k] - b.report.objects[i].points_world[k]).norm() < 1e-5);
  }
}

TEST_CASE("robust_depth_band: depths outside the contract (NaN, infinity) give the MAD cut's band, no crash") {
  // The lift stage passes only valid depths; a caller of the free function may not. A NaN
  // or infinite median has no band to bin: the answer is the MAD cut's band, as with the gap
  // cut off.
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const gvla::depth_band_options no_gap{.max_gap_m = inf};
  for (const std::vector<float>& v : {std::vector<float>{nan, nan, nan}, std::vector<float>{inf, inf, 0.5f},
                                      std::vector<float>{inf, inf, inf, 0.5f, 0.6f}, std::vector<float>{nan, 0.5f, 0.6f, nan, nan}}) {
    const gvla::depth_band got = gvla::robust_depth_band(v, {}), ref = gvla::robust_depth_band(v, no_gap);
    CHECK(std::bit_cast<std::uint32_t>(got.lo) == std::bit_cast<std::uint32_t>(ref.lo));
    CHECK(std::bit_cast<std::uint32_t>(got.hi) == std::bit_cast<std::uint32_t>(ref.hi));
  }
  // A finite median with an infinity among the depths: the infinity is outside the band.
  const gvla::depth_band b = gvla::robust_depth_band({0.50f, 0.51f, 0.52f, inf, 0.53f}, {});
  CHECK(b.lo == 0.50f);
  CHECK(b.hi == 0.53f);
}

TEST_CASE("lift_stage: the scene's stride does not change the objects (the mask clouds are every pixel under the mask)") {
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(320, 240, 5));
  const auto segs = label_segments(s, {gvla::object_role::target, gvla::object_role::other, gvla::object_role::other});
  for (const bool u16 : {false, true}) {
    CAPTURE(u16);
    auto run = [&](int stride) {
      if (u16) {
        const auto scene = gvla::scene_cloud::create(s.depth_view_mm(), s.cam, {}, stride).value();
        return gvla::lift_stage(s.depth_view_mm(), s.cam, scene, segs);
      }
      const auto scene = gvla::scene_cloud::create(s.depth_view_m(), s.cam, {}, stride).value();
      return gvla::lift_stage(s.depth_view_m(), s.cam, scene, segs);
    };
    const auto a = run(1), b = run(2), c = run(5);
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    REQUIRE(c.ok());
    for (const auto* other : {&b, &c})
      for (std::size_t i = 0; i < segs.size(); ++i) {
        CAPTURE(i);
        CHECK(a.report.clouds_world[i].xyz == other->report.clouds_world[i].xyz);
        CHECK(a.report.clouds_world[i].pixel_index == other->report.clouds_world[i].pixel_index);
        CHECK(a.report.bands[i].lo == other->report.bands[i].lo);
        CHECK(a.report.bands[i].hi == other->report.bands[i].hi);
        CHECK(a.report.objects[i].points_world == other->report.objects[i].points_world);
        CHECK(a.report.objects[i].cloud_centre_world == other->report.objects[i].cloud_centre_world);
      }
  }
}

TEST_CASE("banded_mask_cloud: the cloud is the scene's points under the mask, whatever the scene's stride; bad bounds") {
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(200, 150, 3));
  const auto one = gvla::scene_cloud::create(s.depth_view_m(), s.cam).value();
  const auto two = gvla::scene_cloud::create(s.depth_view_m(), s.cam, {}, 2).value();
  const gvla::label_mask<std::uint8_t> m{s.labels.view(), 1};
  const auto ref = one.under(m).value();
  const auto a = gvla::banded_mask_cloud(one, s.depth_view_m(), m, gvla::depth_band_options{.enabled = false});
  const auto b = gvla::banded_mask_cloud(two, s.depth_view_m(), m, gvla::depth_band_options{.enabled = false});
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  CHECK(a->cloud_world.xyz == ref.xyz);
  CHECK(a->cloud_world.pixel_index == ref.pixel_index);
  CHECK(b->cloud_world.xyz == ref.xyz);
  CHECK(b->cloud_world.pixel_index == ref.pixel_index);
  // Bounds: outside the frame is out_of_range; an empty rectangle holds no point.
  const auto out = gvla::banded_mask_cloud(two, s.depth_view_m(), m, gvla::pixel_roi{190, 0, 20, 10});
  REQUIRE_FALSE(out.has_value());
  CHECK(out.error().code == gvla::core_errc::out_of_range);
  const auto none = gvla::banded_mask_cloud(two, s.depth_view_m(), m, gvla::pixel_roi{10, 10, 0, 5});
  REQUIRE(none.has_value());
  CHECK(none->cloud_world.empty());
  // A mask of another size.
  const gvla::image<std::uint8_t> small(100, 150, 1);
  const auto bad = gvla::banded_mask_cloud(two, s.depth_view_m(), gvla::binary_mask{small.view()});
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().code == gvla::core_errc::shape_mismatch);
}
