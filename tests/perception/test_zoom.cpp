// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/zoom.hpp"
#include "test_util.hpp"

#include <ostream>

#include <doctest/doctest.h>

#include <stdexcept>
#include <vector>

namespace {

using gvla::crop_rect;
using V2 = Eigen::Vector2d;

/// Pixels encode their own coordinates (r = x, g = y), so the locator can tell which crop it got.
struct coded_image {
  int w, h;
  std::vector<gvla::rgb8> px;
  coded_image(int w_, int h_) : w(w_), h(h_), px(static_cast<std::size_t>(w_ * h_)) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        px[static_cast<std::size_t>(y * w + x)] = {static_cast<std::uint8_t>(x), static_cast<std::uint8_t>(y), 0};
  }
  [[nodiscard]] gvla::image_view<gvla::rgb8> view() const { return {px.data(), w, h}; }
};

struct scripted_locator {
  std::vector<gvla::result<std::vector<V2>>> answers;
  mutable std::size_t calls{0};
  mutable std::vector<crop_rect> seen;

  gvla::result<std::vector<V2>> locate(gvla::image_view<gvla::rgb8> view, std::string_view) const {
    seen.push_back(crop_rect{view(0, 0).r, view(0, 0).g, view.width(), view.height()});
    if (calls >= answers.size()) return gvla::make_error(gvla::perception_errc::no_points, "script ended");
    return answers[calls++];
  }
};
static_assert(gvla::point_locator<scripted_locator>);

}  // namespace

TEST_CASE("zoom_crop: exact arithmetic in the middle and at the borders") {
  CHECK(gvla::zoom_crop(V2(320, 240), 640, 480) == crop_rect{160, 120, 320, 240});
  CHECK(gvla::zoom_crop(V2(-0.5, -0.5), 640, 480) == crop_rect{0, 0, 320, 240});
  CHECK(gvla::zoom_crop(V2(639.4, 479.4), 640, 480) == crop_rect{320, 240, 320, 240});
  CHECK(gvla::zoom_crop(V2(159.4, 119.4), 640, 480) == crop_rect{0, 0, 320, 240});   // 159 - 160 clamps to 0
  CHECK(gvla::zoom_crop(V2(160.5, 120.5), 640, 480) == crop_rect{1, 1, 320, 240});   // rounds to 161, 121
  CHECK(gvla::zoom_crop(V2(1000, -50), 640, 480) == crop_rect{320, 0, 320, 240});    // off-image clamps
  // Odd sizes: 5 x 7 gives 2 x 3 crops.
  CHECK(gvla::zoom_crop(V2(2, 3), 5, 7) == crop_rect{1, 2, 2, 3});
  CHECK(gvla::zoom_crop(V2(4, 6), 5, 7) == crop_rect{3, 4, 2, 3});
  CHECK(gvla::zoom_crop(V2(0, 0), 5, 7) == crop_rect{0, 0, 2, 3});
  CHECK(gvla::zoom_crop(V2(3, 3), 7, 7) == crop_rect{2, 2, 3, 3});  // odd crop exactly centred
  // Tiny images keep at least one pixel.
  CHECK(gvla::zoom_crop(V2(0, 0), 1, 1) == crop_rect{0, 0, 1, 1});
  CHECK(gvla::zoom_crop(V2(2, 0), 3, 1) == crop_rect{2, 0, 1, 1});
  // Other fractions.
  CHECK(gvla::zoom_crop(V2(50, 50), 100, 100, 1.0) == crop_rect{0, 0, 100, 100});
  CHECK(gvla::zoom_crop(V2(50, 50), 100, 100, 0.25) == crop_rect{38, 38, 25, 25});
  CHECK_THROWS_AS((void)gvla::zoom_crop(V2(0, 0), 0, 5), std::invalid_argument);
  CHECK_THROWS_AS((void)gvla::zoom_crop(V2(0, 0), 5, 5, 0.0), std::invalid_argument);
  CHECK_THROWS_AS((void)gvla::zoom_crop(V2(std::nan(""), 0), 5, 5), std::invalid_argument);
}

TEST_CASE("crop_to_image: crop corners and centre map back exactly, and invert") {
  const crop_rect c{160, 120, 320, 240};
  CHECK(gvla::crop_to_image(V2(0.5, 0.5), c) == V2(319.5, 239.5));
  CHECK(gvla::crop_to_image(V2(0.0, 0.0), c) == V2(159.5, 359.5));  // bottom-left corner of the crop
  CHECK(gvla::crop_to_image(V2(1.0, 1.0), c) == V2(479.5, 119.5));  // top-right corner of the crop
  CHECK(gvla::crop_to_image(V2(0.0, 1.0), c) == V2(159.5, 119.5));
  const crop_rect odd{3, 4, 2, 3};
  CHECK((gvla::crop_to_image(V2(0.25, 1.0 - 0.5 / 3.0), odd) - V2(3.0, 4.0)).norm() < 1e-12);  // centre of the crop's first pixel
  CHECK(gvla::crop_to_image(V2(1.0, 0.0), odd) == V2(4.5, 6.5));               // bottom-right corner of the image
  for (const V2& uv : {V2(200.25, 130.5), V2(159.5, 359.5), V2(400, 300)}) {
    CHECK((gvla::crop_to_image(gvla::image_to_crop(uv, c), c) - uv).norm() < 1e-12);
  }
}

TEST_CASE("locate_and_zoom: three recognitions, crops centred on the last estimate") {
  const coded_image img(64, 48);
  scripted_locator loc;
  loc.answers = {std::vector<V2>{V2(0.5, 0.5)}, std::vector<V2>{V2(0.25, 0.75)},
                 std::vector<V2>{V2(0.0, 0.0), V2(0.5, 0.5)}};
  auto r = gvla::locate_and_zoom(loc, img.view(), "the handle");
  REQUIRE(r);
  REQUIRE(r->size() == 1);
  const auto& t = (*r)[0];
  CHECK_FALSE(t.stop_error.has_value());
  REQUIRE(t.steps.size() == 3);
  CHECK(t.steps[0].crop == crop_rect{0, 0, 64, 48});
  CHECK(t.steps[0].px == V2(31.5, 23.5));
  CHECK(t.steps[1].crop == crop_rect{16, 12, 32, 24});
  CHECK(t.steps[1].px == V2(23.5, 17.5));
  CHECK(t.steps[2].crop == crop_rect{8, 6, 32, 24});
  CHECK(t.steps[2].px == V2(23.5, 17.5));  // of two answers, the one nearest the last estimate
  CHECK(t.px == V2(23.5, 17.5));
  // The locator really saw those views.
  REQUIRE(loc.seen.size() == 3);
  CHECK(loc.seen[0] == crop_rect{0, 0, 64, 48});
  CHECK(loc.seen[1] == crop_rect{16, 12, 32, 24});
  CHECK(loc.seen[2] == crop_rect{8, 6, 32, 24});
}

TEST_CASE("zoom_relocalise: model failures stop the zoom and keep the last estimate") {
  const coded_image img(64, 48);
  {
    scripted_locator loc;
    loc.answers = {std::vector<V2>{V2(0.5, 0.5)},
                   gvla::result<std::vector<V2>>(gvla::make_error(gvla::perception_errc::bad_feedback, "down"))};
    auto t = gvla::zoom_relocalise(loc, img.view(), "q", V2(10, 10));
    REQUIRE(t);
    REQUIRE(t->steps.size() == 2);
    CHECK(t->px == t->steps[1].px);
    REQUIRE(t->stop_error);
    CHECK(t->stop_error->message == "down");
  }
  {
    scripted_locator loc;
    loc.answers = {std::vector<V2>{}};
    auto t = gvla::zoom_relocalise(loc, img.view(), "q", V2(10, 10));
    REQUIRE(t);
    CHECK(t->px == V2(10, 10));
    REQUIRE(t->stop_error);
    CHECK(t->stop_error->code == gvla::perception_errc::no_points);
  }
  {
    scripted_locator loc;
    loc.answers = {std::vector<V2>{V2(0.5, 1.01)}};
    auto t = gvla::zoom_relocalise(loc, img.view(), "q", V2(10, 10));
    REQUIRE(t);
    CHECK(t->px == V2(10, 10));
    REQUIRE(t->stop_error);
    CHECK(t->stop_error->code == gvla::perception_errc::bad_feedback);
  }
  {
    scripted_locator loc;
    gvla::zoom_options one;
    one.rounds = 1;
    auto t = gvla::zoom_relocalise(loc, img.view(), "q", V2(10, 10), one);
    REQUIRE(t);
    CHECK(t->steps.size() == 1);
    CHECK(loc.calls == 0);
    one.rounds = 0;
    auto none = gvla::zoom_relocalise(loc, img.view(), "q", V2(10, 10), one);
    REQUIRE_FALSE(none);
    CHECK(none.error().code == gvla::perception_errc::invalid_settings);
  }
  {
    scripted_locator loc;
    auto t = gvla::zoom_relocalise(loc, img.view(), "q", V2(std::nan(""), 0));
    REQUIRE_FALSE(t);
    CHECK(t.error().code == gvla::core_errc::out_of_range);
    auto e = gvla::zoom_relocalise(loc, gvla::image_view<gvla::rgb8>(), "q", V2(0, 0));
    REQUIRE_FALSE(e);
    CHECK(e.error().code == gvla::core_errc::empty_input);
  }
}

TEST_CASE("locate_and_zoom: errors of the first recognition") {
  const coded_image img(16, 16);
  scripted_locator none;
  none.answers = {std::vector<V2>{}};
  auto a = gvla::locate_and_zoom(none, img.view(), "q");
  REQUIRE_FALSE(a);
  CHECK(a.error().code == gvla::perception_errc::no_points);
  scripted_locator bad;
  bad.answers = {std::vector<V2>{V2(0.5, 0.5), V2(-0.1, 0.5)}};
  auto b = gvla::locate_and_zoom(bad, img.view(), "q");
  REQUIRE_FALSE(b);
  CHECK(b.error().code == gvla::perception_errc::bad_feedback);
  CHECK(b.error().index == 1u);
  scripted_locator fails;
  auto c = gvla::locate_and_zoom(fails, img.view(), "q");
  REQUIRE_FALSE(c);
  CHECK(c.error().message == "script ended");
}

TEST_CASE("zoom_options::validate: every field, and both zoom functions return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::perception_errc::invalid_settings;
  CHECK(gvla::zoom_options{}.validate());
  CHECK(gvla::zoom_options{1, 1.0}.validate());
  gvla::zoom_options o;
  std::string field;
  SUBCASE("rounds") {
    field = "zoom_options::rounds";
    o.rounds = 0;
  }
  SUBCASE("side_fraction") {
    field = "zoom_options::side_fraction";
    for (double f : {0.0, 1.5, std::nan("")}) {
      o.side_fraction = f;
      check_setting_error(o.validate(), bad, field);
    }
    o.side_fraction = -0.5;
  }
  check_setting_error(o.validate(), bad, field);
  const coded_image img(64, 48);
  scripted_locator loc;
  loc.answers = {std::vector<V2>{V2(0.5, 0.5)}};
  check_setting_error(gvla::zoom_relocalise(loc, img.view(), "q", V2(10, 10), o), bad, field);
  check_setting_error(gvla::locate_and_zoom(loc, img.view(), "q", o), bad, field);
  CHECK(loc.calls == 0);
}
