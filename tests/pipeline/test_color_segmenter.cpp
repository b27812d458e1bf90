// SPDX-License-Identifier: Apache-2.0
#include "gvla/backends/color_segmenter.hpp"

#include "gvla/sim/synthetic_scene.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

using namespace gvla;

TEST_CASE("color segmenter: phrases and roles from instructions") {
  const color_segmenter s;
  auto p = s.phrases("Pick up the green block and put it on the red mat.");
  REQUIRE(p.size() == 2);
  CHECK(p[0].label == "green block");
  CHECK(p[0].role == object_role::target);
  CHECK(p[1].label == "red mat");
  CHECK(p[1].role == object_role::other);
  p = s.phrases("move the small blue cube to the yellow bowl, avoid the red box");
  REQUIRE(p.size() == 3);
  CHECK(p[0].label == "blue cube");
  CHECK(p[2].label == "red box");
  CHECK(p[2].role == object_role::obstacle);
  p = s.phrases("avoid the red box and lift the green one");  // the first non-obstacle phrase becomes the target
  REQUIRE(p.size() == 2);
  CHECK(p[0].role == object_role::obstacle);
  CHECK(p[1].role == object_role::target);
  CHECK(p[1].label == "green");  // "one" is a filler; the phrase ends with the instruction
  CHECK(s.phrases("pick up the cup").empty());
  CHECK(s.phrases("green green block").size() == 2);  // "green" and "green block"
}

TEST_CASE("color segmenter: masks match the rendered objects") {
  const sim::scene scene = sim::render(sim::scene_config::tabletop(320, 240, 3));
  const color_segmenter s;
  auto segs = s.segment(scene.rgb.view(), "pick up the green block and put it on the red mat");
  REQUIRE(segs.has_value());
  REQUIRE(segs->size() == 2);
  for (std::size_t k = 0; k < 2; ++k) {
    const auto& seg = (*segs)[k];
    REQUIRE(seg.mask.width() == 320);
    const std::uint8_t label = k == 0 ? 1 : 2;  // green block = object 0, red mat = object 1
    std::size_t inter = 0, uni = 0;
    for (std::size_t i = 0; i < seg.mask.storage().size(); ++i) {
      const bool a = seg.mask.storage()[i] != 0, b = scene.labels.storage()[i] == label;
      inter += a && b;
      uni += a || b;
    }
    CAPTURE(seg.label);
    CHECK(static_cast<double>(inter) / static_cast<double>(uni) > 0.85);
  }
}

TEST_CASE("color segmenter: errors") {
  const sim::scene scene = sim::render(sim::scene_config::tabletop(64, 48, 3));
  const color_segmenter s;
  CHECK(s.segment(scene.rgb.view(), "   ").error().code == perception_errc::empty_query);
  CHECK(s.segment(scene.rgb.view(), "pick up the cup").error().code == perception_errc::no_segments);
  CHECK(s.segment(scene.rgb.view(), "pick up the purple block").error().code == perception_errc::no_segments);
  CHECK(s.segment(image_view<rgb8>(), "pick up the green block").error().code == core_errc::empty_input);
  CHECK(to_hsv({255, 0, 0}).h == doctest::Approx(0.0));
  CHECK(to_hsv({0, 255, 0}).h == doctest::Approx(120.0));
  CHECK(to_hsv({0, 0, 255}).h == doctest::Approx(240.0));
  CHECK(to_hsv({10, 10, 10}).s == 0.0);
}

TEST_CASE("color_segmenter_settings::validate: every field, and segment() returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = backend_errc::invalid_settings;
  CHECK(color_segmenter_settings{}.validate());
  color_segmenter_settings s;
  std::string field;
  SUBCASE("colors") {
    field = "color_segmenter_settings::colors";
    s.colors.clear();
  }
  SUBCASE("colors[i].name") {
    field = "color_segmenter_settings::colors[1].name";
    s.colors[1].name.clear();
  }
  SUBCASE("colors[i].hue_deg") {
    field = "color_segmenter_settings::colors[2].hue_deg";
    s.colors[2].hue_deg = 360.0;
    check_setting_error(s.validate(), bad, field);
    s.colors[2].hue_deg = -1.0;
  }
  SUBCASE("hue_tolerance_deg") {
    field = "color_segmenter_settings::hue_tolerance_deg";
    s.hue_tolerance_deg = 0.0;
    check_setting_error(s.validate(), bad, field);
    s.hue_tolerance_deg = 181.0;
  }
  SUBCASE("min_saturation") {
    field = "color_segmenter_settings::min_saturation";
    s.min_saturation = std::nan("");
  }
  SUBCASE("min_value") {
    field = "color_segmenter_settings::min_value";
    s.min_value = 1.5;
  }
  SUBCASE("min_pixels") {
    field = "color_segmenter_settings::min_pixels";
    s.min_pixels = 0;
  }
  check_setting_error(s.validate(), bad, field);
  color_segmenter seg;
  seg.settings = s;
  const image<rgb8> rgb(8, 6);
  check_setting_error(seg.segment(rgb.view(), "pick up the red cube"), bad, field);
}
