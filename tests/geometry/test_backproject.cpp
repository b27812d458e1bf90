// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/fps.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/geometry/pixel_lookup.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

using namespace gvla;

TEST_CASE("backproject: smoke") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(64, 48));
  auto pc = backproject(s.depth_view_m(), s.cam);
  REQUIRE(pc);
  CHECK(pc->size() == 64u * 48u - s.invalid_count);
  auto pm = backproject(s.depth_view_mm(), binary_mask{s.labels.view()}, s.cam);
  REQUIRE(pm);
  auto o = backproject_organized(s.depth_view_m(), s.cam);
  REQUIRE(o);
  auto p = lookup_point(s.depth_view_m(), s.cam.intrinsics, {10.0, 10.0});
  CHECK(p);
  auto m = sample_mask_points(s.depth_view_m(), binary_mask{s.labels.view()}, s.cam.intrinsics);
  REQUIRE(m);
  CHECK(m->size() == 3);
  auto f = farthest_point_sampling(pc->xyz, 5);
  REQUIRE(f);
}
