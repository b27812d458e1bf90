// SPDX-License-Identifier: Apache-2.0
#include "gvla/backends/region_predictor.hpp"

#include "gvla/sim/synthetic_scene.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

using namespace gvla;

namespace {

static_assert(mask_predictor<region_grow_predictor>);
static_assert(mask_predictor<const region_grow_predictor>);

/// IoU of a predicted mask against the pixels of `labels` equal to `label`.
double region_iou(const image<std::uint8_t>& mask, const image<std::uint8_t>& labels, std::uint8_t label) {
  std::size_t inter = 0, uni = 0;
  for (std::size_t i = 0; i < mask.storage().size(); ++i) {
    const bool a = mask.storage()[i] != 0, b = labels.storage()[i] == label;
    inter += (a && b) ? 1u : 0u;
    uni += (a || b) ? 1u : 0u;
  }
  return uni == 0 ? 0.0 : static_cast<double>(inter) / static_cast<double>(uni);
}

/// Share of the mask's pixels whose label is `label`.
double share_of(const image<std::uint8_t>& mask, const image<std::uint8_t>& labels, std::uint8_t label) {
  std::size_t in = 0, n = 0;
  for (std::size_t i = 0; i < mask.storage().size(); ++i) {
    if (!mask.storage()[i]) continue;
    ++n;
    in += labels.storage()[i] == label ? 1u : 0u;
  }
  return n == 0 ? 0.0 : static_cast<double>(in) / static_cast<double>(n);
}

/// The pixel of `label` farthest from the other labels (brute force over the label's border pixels).
Eigen::Vector2d interior_click(const image<std::uint8_t>& labels, std::uint8_t label) {
  const int W = labels.width(), H = labels.height();
  std::vector<Eigen::Vector2i> border;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (labels(x, y) == label) continue;
      bool next_to = false;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          if (labels.view().contains(x + dx, y + dy) && labels(x + dx, y + dy) == label) next_to = true;
      if (next_to) border.emplace_back(x, y);
    }
  double best = -1;
  Eigen::Vector2d at(0, 0);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (labels(x, y) != label) continue;
      double d = std::numeric_limits<double>::infinity();
      for (const auto& b : border) d = std::min(d, std::hypot(double(b.x() - x), double(b.y() - y)));
      if (d > best) {
        best = d;
        at = Eigen::Vector2d(x, y);
      }
    }
  return at;
}

sim::scene rp_render(std::vector<sim::object_spec> objects, int W = 320, int H = 240) {
  sim::scene_config c;
  c.width = W;
  c.height = H;
  c.seed = 7;
  c.objects = std::move(objects);
  return sim::render(c);
}

result<std::vector<scored_mask>> rp_predict(const region_grow_predictor& p, const sim::scene& s,
                                            const std::vector<click>& clicks) {
  mask_prompt q;
  q.clicks = clicks;
  return p.predict(mask_frame{s.rgb.view(), s.depth.view(), s.cam}, q);
}

/// Objects 1 and 2 of `s`, each clicked once inside: its own label's mask, almost none of the other's.
void check_two_apart(const sim::scene& s, const region_grow_predictor& p = {}) {
  for (std::uint8_t label = 1; label <= 2; ++label) {
    CAPTURE(int(label));
    const auto masks = rp_predict(p, s, {click{interior_click(s.labels, label), true}});
    REQUIRE(masks.has_value());
    CHECK(region_iou(masks->front().mask, s.labels, label) > 0.8);
    CHECK(share_of(masks->front().mask, s.labels, static_cast<std::uint8_t>(3 - label)) < 0.02);
  }
}

}  // namespace

TEST_CASE("region predictor: a box and a cylinder on a table match the generator's labels") {
  const sim::scene s = rp_render({
      {"box", sim::shape_kind::box, {0.10, 0.08, 0.09}, {-0.10, 0.02}, 0.4, {40, 170, 60}},
      {"can", sim::shape_kind::cylinder, {0.08, 0.08, 0.12}, {0.12, -0.04}, 0.0, {210, 60, 40}},
  });
  const region_grow_predictor p;
  for (std::uint8_t label = 1; label <= 2; ++label) {
    CAPTURE(int(label));
    const auto masks = rp_predict(p, s, {click{interior_click(s.labels, label), true}});
    REQUIRE(masks.has_value());
    REQUIRE(masks->size() == 1);
    const auto& m = masks->front();
    REQUIRE(m.mask.width() == s.rgb.width());
    REQUIRE(m.mask.height() == s.rgb.height());
    // The misses: the bottom plane_band_m of the sides (taken for the table), edge pixels.
    CHECK(region_iou(m.mask, s.labels, label) > 0.8);
    CHECK(share_of(m.mask, s.labels, 0) < 0.02);  // the table is not in the mask
    CHECK(m.score >= 0.0);
    CHECK(m.score <= 1.0);
  }
}

TEST_CASE("region predictor: the supporting plane is the table") {
  const sim::scene s = rp_render({{"box", sim::shape_kind::box, {0.10, 0.08, 0.09}, {0.0, 0.0}, 0.2, {40, 170, 60}}});
  const region_grow_predictor p;
  const auto plane = p.plane_of(mask_frame{s.rgb.view(), s.depth.view(), s.cam});
  REQUIRE(plane.has_value());
  REQUIRE(plane->has_value());
  const Eigen::Vector3d n_world = s.cam.T_world_camera.linear() * (*plane)->n.cast<double>();
  CHECK(n_world.z() > 0.999);  // facing the camera, which is above the table
  // The camera's height above the table is the plane's offset (n . 0 + d).
  CHECK(std::abs(static_cast<double>((*plane)->d) - s.cam.T_world_camera.translation().z()) < 0.005);
  region_grow_predictor off;
  off.options.remove_plane = false;
  const auto none = off.plane_of(mask_frame{s.rgb.view(), s.depth.view(), s.cam});
  REQUIRE(none.has_value());
  CHECK_FALSE(none->has_value());
}

TEST_CASE("region predictor: a click on the table segments the table, not the objects") {
  const sim::scene s = rp_render({{"box", sim::shape_kind::box, {0.10, 0.08, 0.09}, {0.0, 0.0}, 0.2, {40, 170, 60}}});
  const region_grow_predictor p;
  const auto masks = rp_predict(p, s, {click{{20.0, 220.0}, true}});
  REQUIRE(masks.has_value());
  const auto& m = masks->front();
  CHECK(share_of(m.mask, s.labels, 1) < 0.03);
  CHECK(count_set(m.mask) > s.labels.storage().size() / 4);
}

TEST_CASE("region predictor: touching objects are separated by depth and by colour") {
  SUBCASE("a low box in front of a tall one of the same colour, touching in the image (depth)") {
    // 3 cm apart on the table: in the image the low box's top edge runs along the tall box's
    // front face, with nothing but the depth jump between them.
    const sim::scene s = rp_render({
        {"tall", sim::shape_kind::box, {0.10, 0.08, 0.16}, {0.0, 0.05}, 0.0, {60, 120, 200}},
        {"low", sim::shape_kind::box, {0.10, 0.06, 0.04}, {0.0, -0.04}, 0.0, {60, 120, 200}},
    });
    check_two_apart(s);
  }
  SUBCASE("two boxes of the same size side by side, red and blue (colour)") {
    // Standing alone together they are one depth-connected part 20 cm across, which the
    // isolated-part rule takes whole; without that rule, or with a negative click on the
    // other box, the colour edge parts them.
    const sim::scene s = rp_render({
        {"red", sim::shape_kind::box, {0.08, 0.08, 0.08}, {-0.04, 0.0}, 0.0, {210, 40, 40}},
        {"blue", sim::shape_kind::box, {0.08, 0.08, 0.08}, {0.04, 0.0}, 0.0, {40, 60, 210}},
    });
    region_grow_predictor by_colour;
    by_colour.options.isolated_extent_m = 0.0;
    check_two_apart(s, by_colour);
    const region_grow_predictor p;
    const Eigen::Vector2d red = interior_click(s.labels, 1), blue = interior_click(s.labels, 2);
    const auto whole = rp_predict(p, s, {click{red, true}});
    REQUIRE(whole.has_value());
    CHECK(region_iou(whole->front().mask, s.labels, 1) < 0.6);
    CHECK(share_of(whole->front().mask, s.labels, 2) > 0.4);
    const auto parted = rp_predict(p, s, {click{red, true}, click{blue, false}});
    REQUIRE(parted.has_value());
    CHECK(region_iou(parted->front().mask, s.labels, 1) > 0.8);
    CHECK(share_of(parted->front().mask, s.labels, 2) < 0.02);
    // Below the rule's extent the part is the colour-bounded region again.
    region_grow_predictor small = p;
    small.options.isolated_extent_m = 0.15;
    check_two_apart(s, small);
  }
}

TEST_CASE("region predictor: an object standing apart is taken whole across its colour edges") {
  // A box alone on the table, then the same box with a printed band (a strong colour edge
  // across its faces): the colour cue alone stops at the band; the box's depth-connected
  // part is the same with or without the band.
  const sim::scene plain = rp_render({{"box", sim::shape_kind::box, {0.10, 0.08, 0.12}, {0.0, 0.0}, 0.3, {40, 170, 60}}});
  sim::scene s = plain;
  int y0 = s.rgb.height(), y1 = -1;
  for (int y = 0; y < s.rgb.height(); ++y)
    for (int x = 0; x < s.rgb.width(); ++x)
      if (s.labels(x, y) == 1) {
        y0 = std::min(y0, y);
        y1 = std::max(y1, y);
      }
  REQUIRE(y1 > y0);
  const int b0 = y0 + (y1 - y0) / 3, b1 = y0 + 2 * (y1 - y0) / 3;  // the middle third of its rows
  for (int y = b0; y <= b1; ++y)
    for (int x = 0; x < s.rgb.width(); ++x)
      if (s.labels(x, y) == 1) s.rgb(x, y) = rgb8{230, 30, 200};
  const Eigen::Vector2d at = interior_click(s.labels, 1);
  const bool on_band = static_cast<int>(at.y()) >= b0 && static_cast<int>(at.y()) <= b1;
  const Eigen::Vector2d click_at(at.x(), on_band ? (y0 + b0) / 2.0 : at.y());  // off the band
  const region_grow_predictor p;
  const auto unpainted = rp_predict(p, plain, {click{click_at, true}});
  const auto whole = rp_predict(p, s, {click{click_at, true}});
  REQUIRE(unpainted.has_value());
  REQUIRE(whole.has_value());
  const double iou_plain = region_iou(unpainted->front().mask, plain.labels, 1);
  CHECK(iou_plain > 0.7);
  CHECK(region_iou(whole->front().mask, s.labels, 1) == doctest::Approx(iou_plain).epsilon(0.02));
  CHECK(share_of(whole->front().mask, s.labels, 0) < 0.02);
  // A second positive click on the other side of the band: the same whole box.
  const Eigen::Vector2d below(click_at.x(), (b1 + y1) / 2.0);
  REQUIRE(s.labels(static_cast<int>(below.x()), static_cast<int>(below.y())) == 1);
  const auto two = rp_predict(p, s, {click{click_at, true}, click{below, true}});
  REQUIRE(two.has_value());
  CHECK(region_iou(two->front().mask, whole->front().mask, 1) > 0.98);
  region_grow_predictor by_colour = p;
  by_colour.options.isolated_extent_m = 0.0;
  const auto part = rp_predict(by_colour, s, {click{click_at, true}});
  REQUIRE(part.has_value());
  CHECK(region_iou(part->front().mask, s.labels, 1) < 0.5);  // stopped at the band
}

TEST_CASE("region predictor: a box bounds the region, the previous mask is ignored, results are deterministic") {
  const sim::scene s = rp_render({{"box", sim::shape_kind::box, {0.12, 0.10, 0.08}, {0.0, 0.0}, 0.3, {40, 170, 60}}});
  const region_grow_predictor p;
  const Eigen::Vector2d c = interior_click(s.labels, 1);
  const click ck{c, true};
  mask_prompt q;
  q.clicks = std::span<const click>(&ck, 1);
  const mask_frame f{s.rgb.view(), s.depth.view(), s.cam};
  const auto full = p.predict(f, q);
  REQUIRE(full.has_value());
  const auto again = p.predict(f, q);
  REQUIRE(again.has_value());
  CHECK(full->front().mask.storage() == again->front().mask.storage());
  CHECK(full->front().score == again->front().score);
  const int cx = static_cast<int>(c.x()), cy = static_cast<int>(c.y());
  q.box = pixel_box{cx - 5, cy - 5, cx + 6, cy + 6};
  const auto boxed = p.predict(f, q);
  REQUIRE(boxed.has_value());
  for (int y = 0; y < s.rgb.height(); ++y)
    for (int x = 0; x < s.rgb.width(); ++x)
      if (boxed->front().mask(x, y)) {
        CHECK(x >= cx - 5);
        CHECK(x < cx + 6);
        CHECK(y >= cy - 5);
        CHECK(y < cy + 6);
      }
  CHECK(count_set(boxed->front().mask) > 60);
  q.box.reset();
  const image<std::uint8_t> prev(s.rgb.width(), s.rgb.height(), 1);
  q.previous = prev.view();
  const auto with_prev = p.predict(f, q);
  REQUIRE(with_prev.has_value());
  CHECK(with_prev->front().mask.storage() == full->front().mask.storage());
}

TEST_CASE("region predictor: colour-only frames grow by colour, or are refused") {
  const sim::scene s = rp_render({{"box", sim::shape_kind::box, {0.12, 0.10, 0.003}, {0.0, 0.0}, 0.3, {210, 40, 40}}});
  const Eigen::Vector2d c = interior_click(s.labels, 1);
  const click ck{c, true};
  mask_prompt q;
  q.clicks = std::span<const click>(&ck, 1);
  const mask_frame colour_only{s.rgb.view(), {}, std::nullopt};
  region_grow_predictor p;
  auto r = p.predict(colour_only, q);
  REQUIRE(r.has_value());
  CHECK(region_iou(r->front().mask, s.labels, 1) > 0.85);
  auto detailed = p.predict_region(colour_only, q);
  REQUIRE(detailed.has_value());
  CHECK_FALSE(detailed->geometric);
  p.options.colour_fallback = false;
  CHECK(p.predict(colour_only, q).error().code == core_errc::no_valid_depth);
  // Depth without a camera is colour-only too.
  CHECK(p.predict(mask_frame{s.rgb.view(), s.depth.view(), std::nullopt}, q).error().code == core_errc::no_valid_depth);
}

TEST_CASE("region predictor: every bad input has its own error") {
  const sim::scene s = rp_render({{"box", sim::shape_kind::box, {0.10, 0.08, 0.09}, {0.0, 0.0}, 0.2, {40, 170, 60}}}, 64, 48);
  const region_grow_predictor p;
  const mask_frame f{s.rgb.view(), s.depth.view(), s.cam};
  const auto run = [&](std::vector<click> clicks) {
    mask_prompt q;
    q.clicks = clicks;
    return p.predict(f, q);
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  // Clicks off the image or not finite: bad_feedback with the click's index.
  for (const Eigen::Vector2d& bad : {Eigen::Vector2d(-0.6, 10), Eigen::Vector2d(63.5, 10), Eigen::Vector2d(10, 47.5),
                                    Eigen::Vector2d(nan, 10), Eigen::Vector2d(10, inf), Eigen::Vector2d(1e300, 1e300)}) {
    CAPTURE(bad.transpose());
    const auto r = run({click{{30, 20}, true}, click{bad, false}});
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == perception_errc::bad_feedback);
    CHECK(r.error().index == std::optional<std::size_t>(1));
  }
  CHECK(run({click{{63.49, 47.49}, true}}).has_value());  // the last pixel's far edge is still on the image
  // No positive click.
  CHECK(run({}).error().code == perception_errc::bad_feedback);
  CHECK(run({click{{30, 20}, false}}).error().code == perception_errc::bad_feedback);
  // A positive and a negative click on the same pixel contradict each other (index = the
  // later one); on neighbouring pixels, or two clicks of one kind on a pixel, they do not.
  {
    const auto r = run({click{{30, 20}, true}, click{{12, 12}, false}, click{{30.4, 19.6}, false}});
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == perception_errc::bad_feedback);
    CHECK(r.error().index == std::optional<std::size_t>(2));
    CHECK(r.error().message.find("(30, 20)") != std::string::npos);
    const auto first_negative = run({click{{30, 20}, false}, click{{29.6, 20.4}, true}});
    REQUIRE_FALSE(first_negative.has_value());
    CHECK(first_negative.error().index == std::optional<std::size_t>(1));
    CHECK(run({click{{30, 20}, true}, click{{30.5, 20}, false}}).has_value());  // 30.5 rounds up to the next pixel
    CHECK(run({click{{30, 20}, true}, click{{30, 20}, true}, click{{12, 12}, false}, click{{12, 12}, false}}).has_value());
  }
  // Empty colour image.
  {
    mask_prompt q;
    const click ck{{1, 1}, true};
    q.clicks = std::span<const click>(&ck, 1);
    CHECK(p.predict(mask_frame{}, q).error().code == core_errc::empty_input);
  }
  // Sizes: depth, camera and previous mask against the colour image.
  {
    const click ck{{30, 20}, true};
    mask_prompt q;
    q.clicks = std::span<const click>(&ck, 1);
    const image<float> small_depth(32, 48, 1.0f);
    CHECK(p.predict(mask_frame{s.rgb.view(), small_depth.view(), s.cam}, q).error().code == core_errc::shape_mismatch);
    camera other = s.cam;
    other.intrinsics.width = 32;
    CHECK(p.predict(mask_frame{s.rgb.view(), s.depth.view(), other}, q).error().code == core_errc::shape_mismatch);
    camera broken = s.cam;
    broken.intrinsics.fx = 0.0;
    CHECK(p.predict(mask_frame{s.rgb.view(), s.depth.view(), broken}, q).error().code == core_errc::invalid_argument);
    broken.intrinsics.fx = s.cam.intrinsics.fx;
    broken.intrinsics.cy = std::numeric_limits<double>::quiet_NaN();
    CHECK(p.predict(mask_frame{s.rgb.view(), s.depth.view(), broken}, q).error().code == core_errc::invalid_argument);
    const image<std::uint8_t> prev(64, 47, 0);
    q.previous = prev.view();
    CHECK(p.predict(f, q).error().code == core_errc::shape_mismatch);
  }
  // Boxes: empty, inverted, off the image; a positive click outside the box.
  {
    const click ck{{30, 20}, true};
    mask_prompt q;
    q.clicks = std::span<const click>(&ck, 1);
    for (const pixel_box b : {pixel_box{10, 10, 10, 20}, pixel_box{20, 10, 10, 20}, pixel_box{-1, 0, 10, 10},
                              pixel_box{0, 0, 65, 10}, pixel_box{0, 0, 10, 49}}) {
      q.box = b;
      CHECK(p.predict(f, q).error().code == core_errc::out_of_range);
    }
    q.box = pixel_box{0, 0, 10, 10};
    const auto r = p.predict(f, q);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == perception_errc::bad_feedback);
    CHECK(r.error().index == std::optional<std::size_t>(0));
  }
  // Absurd sizes: too many clicks, too many pixels.
  {
    std::vector<click> many(300, click{{30, 20}, true});
    CHECK(run(many).error().code == core_errc::too_large);
    region_grow_predictor tiny;
    tiny.options.max_pixels = 100;
    const click ck{{30, 20}, true};
    mask_prompt q;
    q.clicks = std::span<const click>(&ck, 1);
    CHECK(tiny.predict(f, q).error().code == core_errc::too_large);
  }
  // No valid depth: everywhere, or around a positive click.
  {
    const click ck{{30, 20}, true};
    mask_prompt q;
    q.clicks = std::span<const click>(&ck, 1);
    const image<float> none(64, 48, 0.0f);
    CHECK(p.predict(mask_frame{s.rgb.view(), none.view(), s.cam}, q).error().code == core_errc::no_valid_depth);
    image<float> holed = s.depth;
    for (int y = 5; y < 35; ++y)
      for (int x = 15; x < 45; ++x) holed(x, y) = std::numeric_limits<float>::quiet_NaN();
    const auto r = p.predict(mask_frame{s.rgb.view(), holed.view(), s.cam}, q);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == core_errc::no_valid_depth);
    CHECK(r.error().index == std::optional<std::size_t>(0));
    // A click on a small hole snaps to the nearest valid pixel.
    image<float> pin = s.depth;
    pin(30, 20) = 0.0f;
    pin(31, 20) = 0.0f;
    CHECK(p.predict(mask_frame{s.rgb.view(), pin.view(), s.cam}, q).has_value());
  }
  // Invalid settings are refused before anything else.
  {
    region_grow_predictor bad;
    bad.options.connectivity = 6;
    test::check_setting_error(bad.predict(f, mask_prompt{}), perception_errc::invalid_settings,
                              "region_grow_options::connectivity");
    test::check_setting_error(bad.plane_of(f), perception_errc::invalid_settings, "region_grow_options::connectivity");
  }
}

TEST_CASE("region predictor: 8-neighbour growing gives the same object") {
  const sim::scene s = rp_render({{"box", sim::shape_kind::box, {0.10, 0.08, 0.09}, {0.0, 0.0}, 0.2, {40, 170, 60}}});
  region_grow_predictor p;
  p.options.connectivity = 8;
  const auto masks = rp_predict(p, s, {click{interior_click(s.labels, 1), true}});
  REQUIRE(masks.has_value());
  CHECK(region_iou(masks->front().mask, s.labels, 1) > 0.8);
}

TEST_CASE("region predictor: the pixel grower (surface_patches off) and any patch size give the same objects") {
  const sim::scene s = rp_render({
      {"box", sim::shape_kind::box, {0.10, 0.08, 0.09}, {-0.06, 0.0}, 0.2, {40, 170, 60}},
      {"can", sim::shape_kind::cylinder, {0.07, 0.07, 0.12}, {0.07, 0.02}, 0.0, {200, 60, 40}},
  });
  for (const int mode : {0, 1, 2, 3}) {
    CAPTURE(mode);
    region_grow_predictor p;
    if (mode == 0) p.options.surface_patches = false;
    if (mode == 2) p.options.patch_px = 6;
    if (mode == 3) p.options.smooth_deg = 0.0;  // each patch's own plane
    for (std::uint8_t label = 1; label <= 2; ++label) {
      CAPTURE(int(label));
      const auto masks = rp_predict(p, s, {click{interior_click(s.labels, label), true}});
      REQUIRE(masks.has_value());
      CHECK(region_iou(masks->front().mask, s.labels, label) > 0.8);
      CHECK(share_of(masks->front().mask, s.labels, 0) < 0.02);
    }
  }
}

TEST_CASE("region_grow_options::validate names the field") {
  CHECK(region_grow_options{}.validate().has_value());
  const auto bad = [](auto&& set, std::string_view field) {
    region_grow_options o;
    set(o);
    test::check_setting_error(o.validate(), perception_errc::invalid_settings, field);
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  bad([](region_grow_options& o) { o.connectivity = 6; }, "region_grow_options::connectivity");
  bad([](region_grow_options& o) { o.depth_jump_rel = 0.0; }, "region_grow_options::depth_jump_rel");
  bad([&](region_grow_options& o) { o.depth_jump_rel = nan; }, "region_grow_options::depth_jump_rel");
  bad([](region_grow_options& o) { o.normal_radius_px = 0; }, "region_grow_options::normal_radius_px");
  bad([](region_grow_options& o) { o.normal_radius_px = 33; }, "region_grow_options::normal_radius_px");
  bad([](region_grow_options& o) { o.fold_deg = -1.0; }, "region_grow_options::fold_deg");
  bad([&](region_grow_options& o) { o.fold_deg = nan; }, "region_grow_options::fold_deg");
  bad([](region_grow_options& o) {
    o.fold_deg = 50.0;
    o.convex_deg = 40.0;
  }, "region_grow_options::convex_deg");
  bad([](region_grow_options& o) { o.colour_radius_px = -1; }, "region_grow_options::colour_radius_px");
  bad([](region_grow_options& o) { o.colour_step = 0.0; }, "region_grow_options::colour_step");
  bad([](region_grow_options& o) { o.colour_from_click = 500.0; }, "region_grow_options::colour_from_click");
  bad([](region_grow_options& o) { o.colour_only_from_click = 0.0; }, "region_grow_options::colour_only_from_click");
  bad([](region_grow_options& o) { o.invalid_hops = 65; }, "region_grow_options::invalid_hops");
  bad([](region_grow_options& o) { o.click_search_px = -1; }, "region_grow_options::click_search_px");
  bad([](region_grow_options& o) { o.plane_band_m = 0.0; }, "region_grow_options::plane_band_m");
  bad([](region_grow_options& o) { o.plane_normal_deg = 91.0; }, "region_grow_options::plane_normal_deg");
  bad([](region_grow_options& o) { o.plane_min_fraction = 0.0; }, "region_grow_options::plane_min_fraction");
  bad([](region_grow_options& o) { o.plane_iterations = 0; }, "region_grow_options::plane_iterations");
  bad([](region_grow_options& o) { o.plane_sample_stride_px = 0; }, "region_grow_options::plane_sample_stride_px");
  bad([](region_grow_options& o) { o.patch_px = 1; }, "region_grow_options::patch_px");
  bad([](region_grow_options& o) { o.patch_px = 65; }, "region_grow_options::patch_px");
  bad([](region_grow_options& o) { o.patch_min_points = 2; }, "region_grow_options::patch_min_points");
  bad([](region_grow_options& o) { o.patch_fold_deg = 181.0; }, "region_grow_options::patch_fold_deg");
  bad([&](region_grow_options& o) { o.patch_fold_deg = nan; }, "region_grow_options::patch_fold_deg");
  bad([](region_grow_options& o) { o.patch_colour_step = 0.0; }, "region_grow_options::patch_colour_step");
  bad([](region_grow_options& o) { o.smooth_deg = 91.0; }, "region_grow_options::smooth_deg");
  bad([](region_grow_options& o) { o.isolated_extent_m = -0.1; }, "region_grow_options::isolated_extent_m");
  bad([](region_grow_options& o) { o.isolated_extent_m = 11.0; }, "region_grow_options::isolated_extent_m");
  bad([&](region_grow_options& o) { o.isolated_extent_m = nan; }, "region_grow_options::isolated_extent_m");
  bad([&](region_grow_options& o) { o.smooth_deg = nan; }, "region_grow_options::smooth_deg");
  bad([](region_grow_options& o) { o.colour_cut_iterations = -1; }, "region_grow_options::colour_cut_iterations");
  bad([](region_grow_options& o) { o.colour_cut_iterations = 65; }, "region_grow_options::colour_cut_iterations");
  bad([&](region_grow_options& o) { o.colour_cut_margin = nan; }, "region_grow_options::colour_cut_margin");
  bad([](region_grow_options& o) { o.colour_cut_margin = 4.5; }, "region_grow_options::colour_cut_margin");
  bad([](region_grow_options& o) { o.colour_cut_core_px = -1; }, "region_grow_options::colour_cut_core_px");
  bad([](region_grow_options& o) { o.colour_cut_click_px = 65; }, "region_grow_options::colour_cut_click_px");
  bad([&](region_grow_options& o) { o.colour_cut_context = nan; }, "region_grow_options::colour_cut_context");
  bad([](region_grow_options& o) { o.colour_cut_context = -1.0; }, "region_grow_options::colour_cut_context");
  bad([](region_grow_options& o) { o.colour_cut_smoothness = 0.0; }, "region_grow_options::colour_cut_smoothness");
  bad([](region_grow_options& o) { o.roi_margin_px = -1; }, "region_grow_options::roi_margin_px");
  bad([](region_grow_options& o) { o.max_clicks = 0; }, "region_grow_options::max_clicks");
  bad([](region_grow_options& o) { o.max_pixels = 0; }, "region_grow_options::max_pixels");
}

TEST_CASE("region predictor: the colour cut takes the part of a box the grown region missed, and keeps out the table") {
  // A box alone on the table with the isolated-part rule off: the grown region misses some
  // of the box (1,528 of its 1,613 pixels, along its outline); the colour cut (step 5) takes
  // the rest, whose colour is the region's, and none of the differently coloured table.
  const sim::scene s = rp_render({
      {"box", sim::shape_kind::box, {0.12, 0.10, 0.10}, {0.0, 0.0}, 0.5, {200, 80, 40}},
  });
  region_grow_predictor grown;
  grown.options.isolated_extent_m = 0.0;
  grown.options.colour_cut_iterations = 0;
  region_grow_predictor cut = grown;
  cut.options.colour_cut_iterations = 3;
  const Eigen::Vector2d at = interior_click(s.labels, 1);
  const auto a = rp_predict(grown, s, {click{at, true}});
  const auto b = rp_predict(cut, s, {click{at, true}});
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  const double iou_grown = region_iou(a->front().mask, s.labels, 1), iou_cut = region_iou(b->front().mask, s.labels, 1);
  CAPTURE(iou_grown);
  CAPTURE(iou_cut);
  CHECK(iou_grown < 0.96);
  CHECK(iou_cut > 0.98);
  CHECK(share_of(b->front().mask, s.labels, 0) < 0.05);
  // A negative click's region is certain background for the cut: a click on the table
  // next to the box keeps the table out as before.
  std::vector<click> both{click{at, true}, click{Eigen::Vector2d(5, 5), false}};
  const auto c = rp_predict(cut, s, both);
  REQUIRE(c.has_value());
  CHECK(region_iou(c->front().mask, s.labels, 1) > 0.9);
  CHECK(c->front().mask(5, 5) == 0);
  // A negative click next to the positive one: the negative's disc does not swallow the
  // positive's (it stops at the midline), so the cut keeps about what the grown mask holds
  // (it was the click's pixel alone).
  std::vector<click> close{click{at, true}, click{at + Eigen::Vector2d(1, 0), false}};
  const auto g2 = rp_predict(grown, s, close);
  const auto c2 = rp_predict(cut, s, close);
  REQUIRE(g2.has_value());
  REQUIRE(c2.has_value());
  const auto count = [](const image<std::uint8_t>& m) {
    return std::count_if(m.storage().begin(), m.storage().end(), [](std::uint8_t v) { return v != 0; });
  };
  CAPTURE(count(g2->front().mask));
  CHECK(count(g2->front().mask) > 100);
  CHECK(count(c2->front().mask) * 2 >= count(g2->front().mask));
  // What step 5 did is reported.
  mask_prompt q;
  std::vector<click> one{click{at, true}};
  q.clicks = one;
  const mask_frame f{s.rgb.view(), s.depth.view(), s.cam};
  const auto applied = cut.predict_region(f, q);
  REQUIRE(applied.has_value());
  CHECK(applied->colour_cut == colour_cut_status::applied);
  const auto off = grown.predict_region(f, q);
  REQUIRE(off.has_value());
  CHECK(off->colour_cut == colour_cut_status::off);
  CHECK(to_string(colour_cut_status::too_large) == "too_large");
}

TEST_CASE("region predictor: a mask over the whole image is kept when the colour cut has no background") {
  // A uniform colour-only frame: the region grows over the whole image, so no pixel is left
  // for the background model; the grown mask stays and the status says so.
  image<rgb8> rgb(16, 12, rgb8{90, 90, 90});
  const region_grow_predictor p;
  std::vector<click> one{click{Eigen::Vector2d(8, 6), true}};
  mask_prompt q;
  q.clicks = one;
  const auto r = p.predict_region(mask_frame{rgb.view(), {}, std::nullopt}, q);
  REQUIRE(r.has_value());
  CHECK(r->colour_cut == colour_cut_status::no_background);
  for (const std::uint8_t v : r->mask.mask.storage()) CHECK(v != 0);
}
