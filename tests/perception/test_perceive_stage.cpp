// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/perceive_stage.hpp"

#include <doctest/doctest.h>

#include <cstdint>
#include <string>
#include <vector>

namespace {

gvla::object_mask square_segment(std::string label, int w, int h) {
  gvla::object_mask s;
  s.label = std::move(label);
  s.mask = gvla::image<std::uint8_t>(w, h, 0);
  for (int y = 1; y < h - 1; ++y)
    for (int x = 1; x < w - 1; ++x) s.mask(x, y) = 255;
  return s;
}

struct one_mask_segmenter {
  int w{6}, h{4};
  [[nodiscard]] gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8>, std::string_view) const {
    return std::vector<gvla::object_mask>{square_segment("cube", w, h)};
  }
};

struct clickable_segmenter : one_mask_segmenter {
  mutable int resegments{0};
  [[nodiscard]] gvla::result<gvla::object_mask> resegment(gvla::image_view<gvla::rgb8>, std::string_view,
                                                          std::span<const gvla::click>, gvla::image_view<std::uint8_t>) const {
    ++resegments;
    return square_segment("cube", w, h);
  }
};

struct down_segmenter {
  [[nodiscard]] gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8>, std::string_view) const {
    return gvla::make_error(gvla::backend_errc::unavailable, "server down");
  }
};

struct one_click_critic {
  mutable int calls{0};
  [[nodiscard]] gvla::result<gvla::feedback> refine(gvla::image_view<gvla::rgb8>, std::string_view, const gvla::object_mask&,
                                                    std::span<const gvla::click>) const {
    ++calls;
    if (calls == 1) return gvla::feedback{{gvla::click{Eigen::Vector2d(0.0, 0.0), false}}, false};
    return gvla::feedback{{}, true};
  }
};

const std::vector<gvla::rgb8> px(24);
const gvla::image_view<gvla::rgb8> rgb6x4(px.data(), 6, 4);

}  // namespace

static_assert(gvla::refiner_fits_segmenter_v<one_mask_segmenter, gvla::no_refiner>);
static_assert(!gvla::refiner_fits_segmenter_v<one_mask_segmenter, one_click_critic>);
static_assert(gvla::refiner_fits_segmenter_v<clickable_segmenter, one_click_critic>);

TEST_CASE("perceive_stage: the segmenter alone, or with the click loop") {
  SUBCASE("no refiner") {
    const auto p = gvla::perceive_stage(one_mask_segmenter{}, gvla::no_refiner{}, rgb6x4, "pick up the cube");
    REQUIRE(p.ok());
    REQUIRE(p.report.segments.size() == 1);
    CHECK(p.report.segments[0].label == "cube");
    CHECK(p.report.refinement.empty());
  }
  SUBCASE("an interactive segmenter with a refiner runs the loop") {
    clickable_segmenter s;
    one_click_critic c;
    const auto p = gvla::perceive_stage(s, c, rgb6x4, "pick up the cube");
    REQUIRE(p.ok());
    REQUIRE(p.report.refinement.size() == 1);
    CHECK(s.resegments == 1);
    CHECK(c.calls == 2);
    CHECK(p.report.segments.size() == 1);
  }
}

TEST_CASE("perceive_stage: failures name their step") {
  SUBCASE("no image") {
    const auto p = gvla::perceive_stage(one_mask_segmenter{}, gvla::no_refiner{}, gvla::image_view<gvla::rgb8>{}, "q");
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "input");
    CHECK(p.failure->error.code == gvla::core_errc::empty_input);
  }
  SUBCASE("the segmenter fails") {
    const auto p = gvla::perceive_stage(down_segmenter{}, gvla::no_refiner{}, rgb6x4, "q");
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "segment");
    CHECK(p.failure->error.code == gvla::backend_errc::unavailable);
  }
  SUBCASE("a mask of the wrong size") {
    one_mask_segmenter s;
    s.w = 5;
    const auto p = gvla::perceive_stage(s, gvla::no_refiner{}, rgb6x4, "q");
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "segment");
    CHECK(p.failure->error.code == gvla::core_errc::shape_mismatch);
  }
}
