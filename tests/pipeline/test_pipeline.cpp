// SPDX-License-Identifier: Apache-2.0
#include "gvla/pipeline/pipeline.hpp"

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/scripted_llm.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/knowledge/bank.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

using namespace gvla;

namespace {

using default_pipeline = pipeline<color_segmenter, no_refiner, template_llm, no_knowledge, antipodal_proposer>;

struct fixture {
  sim::scene scene = sim::render(sim::scene_config::tabletop(640, 480, 42));
  rgbd_frame<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};
};

}  // namespace

TEST_CASE("pipeline: end to end on the built-in scene") {
  fixture f;
  default_pipeline p;
  p.settings.workspace_world = f.scene.suggested_workspace();
  const auto r = p.run(f.frame, "pick up the green block and put it on the red mat");
  INFO((r.failure ? r.failure->what() : std::string("ok")));
  REQUIRE(r.ok());
  REQUIRE(r.target() != nullptr);
  CHECK(r.target()->label == "green block");
  REQUIRE(r.trajectory_world.has_value());
  const auto chosen = r.grasp.chosen();
  REQUIRE(chosen.has_value());
  // The chosen grasp is on the target: its TCP within the block's half diagonal of the centre.
  const Eigen::Vector3d centre = f.scene.object_centre(0);
  CHECK((chosen->tcp_world() - centre).norm() < 0.05);
  // The trajectory reaches the target.
  const auto& w = r.trajectory_world->waypoints.at(*r.trajectory_world->grasp_waypoint);
  CHECK((w.p_world - centre).norm() < 0.05);
  // And it releases above the mat.
  const Eigen::Vector3d mat = f.scene.object_centre(1);
  bool released_on_mat = false;
  for (const auto& wp : r.trajectory_world->waypoints)
    if (wp.kind == waypoint_kind::open) released_on_mat = (wp.p_world.head<2>() - mat.head<2>()).norm() < 0.06;
  CHECK(released_on_mat);
}
