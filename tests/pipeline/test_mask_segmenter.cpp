// SPDX-License-Identifier: Apache-2.0
#include "gvla/backends/mask_segmenter.hpp"

#include "gvla/backends/template_llm.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <cstdint>

TEST_CASE("given_mask_segmenter: the user's labels drive the whole pipeline") {
  const auto s = gvla::sim::render(gvla::sim::scene_config::tabletop(320, 240, 21));
  gvla::pipeline<gvla::given_mask_segmenter, gvla::template_llm> p;
  REQUIRE(p.segmenter.add_label(s.labels.view(), std::uint8_t{3}, "blue block", gvla::object_role::target));
  REQUIRE(p.segmenter.add_label(s.labels.view(), std::uint8_t{2}, "red mat", gvla::object_role::other));
  p.settings.plan.workspace_world = s.suggested_workspace();
  const gvla::rgbd_view<float> frame{s.rgb.view(), s.depth_view_m(), s.cam};
  const auto r = p.run(frame, "pick up the blue block and put it on the red mat");
  INFO((r.failure ? r.failure->what() : std::string("ok")));
  REQUIRE(r.ok());
  CHECK(r.target()->label == "blue block");
  CHECK((r.grasp.chosen()->tcp_world() - s.object_centre(2)).norm() < 0.06);
}

TEST_CASE("given_mask_segmenter: no mask, an absent label, a mask of the wrong size") {
  gvla::given_mask_segmenter seg;
  const gvla::image<gvla::rgb8> rgb(8, 6, gvla::rgb8{0, 0, 0});
  const auto none = seg.segment(rgb.view(), "q");
  REQUIRE_FALSE(none.has_value());
  CHECK(none.error().code == gvla::perception_errc::no_segments);
  const gvla::image<std::uint16_t> labels(8, 6, 7);
  const auto absent = seg.add_label(labels.view(), std::uint16_t{9}, "x", gvla::object_role::target);
  REQUIRE_FALSE(absent.has_value());
  CHECK(absent.error().code == gvla::perception_errc::empty_mask);
  REQUIRE(seg.add_label(labels.view(), std::uint16_t{7}, "all", gvla::object_role::target));
  const gvla::image<gvla::rgb8> other(4, 6, gvla::rgb8{0, 0, 0});
  const auto p = gvla::perceive_stage(seg, gvla::no_refiner{}, other.view(), "q");
  REQUIRE_FALSE(p.ok());
  CHECK(p.failure->error.code == gvla::core_errc::shape_mismatch);
}
