// SPDX-License-Identifier: Apache-2.0
#include "gvla/planning/plan_stage.hpp"

#include "gvla/backends/scripted_llm.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <vector>

namespace {

std::vector<gvla::scene_object> two_objects() {
  std::vector<gvla::scene_object> objs(2);
  objs[0].label = "cup";
  objs[0].points_world = {{0.1, 0.2, 0.05}, {0.12, 0.2, 0.05}, {0.1, 0.22, 0.06}};
  objs[1].label = "mat";
  objs[1].role = gvla::object_role::other;
  objs[1].points_world = {{0.5, 0.4, 0.0}, {0.52, 0.4, 0.0}, {0.5, 0.42, 0.0}};
  return objs;
}

const char* const lift_answer = "<ans>[(0.5, 0.5, 0.5), <action>Grasp</action>, (0.5, 0.5, 0.9)]</ans>";

}  // namespace

TEST_CASE("plan_stage: the automatic workspace is the objects' box grown by the margins") {
  gvla::plan_stage_settings st;
  const auto objs = two_objects();
  const auto ws = gvla::plan_workspace(objs, st);
  REQUIRE(ws.has_value());
  CHECK(ws->min().isApprox(Eigen::Vector3d(0.1 - 0.2, 0.2 - 0.2, 0.0 - 0.2)));
  CHECK(ws->max().isApprox(Eigen::Vector3d(0.52 + 0.2, 0.42 + 0.2, 0.06 + 0.2 + 0.4)));
  st.workspace_world = gvla::workspace::create({0, 0, 0}, {1, 1, 1}).value();
  CHECK(gvla::plan_workspace(objs, st)->max() == Eigen::Vector3d(1, 1, 1));
}

TEST_CASE("plan_stage: plans with the given workspace; failures name their step") {
  const auto objs = two_objects();
  gvla::plan_stage_settings st;
  st.workspace_world = gvla::workspace::create({0, 0, 0}, {1, 1, 1}).value();
  SUBCASE("success") {
    gvla::scripted_llm llm;
    llm.then_text(lift_answer);
    const auto p = gvla::plan_stage(llm, objs, "lift the cup", "", st);
    REQUIRE(p.ok());
    REQUIRE(p.report.path.has_value());
    CHECK(p.report.path->path_world.size() == 3);
    CHECK(p.report.attempts.size() == 1);
    CHECK(p.report.outside_workspace.empty());
  }
  SUBCASE("an object point outside the workspace is flagged") {
    auto objs2 = objs;
    objs2[0].points_world[2] = {0.1, 0.22, -0.021};  // below the table, as a depth outlier would be
    gvla::scripted_llm llm;
    llm.then_text(lift_answer);
    const auto p = gvla::plan_stage(llm, objs2, "lift the cup", "", st);
    REQUIRE(p.report.outside_workspace.size() == 1);
    CHECK(p.report.outside_workspace[0] == "object 0 'cup' point 2 at (0.100, 0.220, -0.021)");
  }
  SUBCASE("no objects to derive a workspace from") {
    st.workspace_world.reset();
    gvla::scripted_llm llm;
    const auto p = gvla::plan_stage(llm, std::vector<gvla::scene_object>{}, "lift", "", st);
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "workspace");
    CHECK(p.failure->error.code == gvla::planning_errc::no_objects);
  }
  SUBCASE("bad margins") {
    st.workspace_world.reset();
    st.auto_workspace_margin_m = std::nan("");
    gvla::scripted_llm llm;
    const auto p = gvla::plan_stage(llm, objs, "lift", "", st);
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "settings");
    CHECK(p.failure->error.code == gvla::planning_errc::invalid_settings);
    CHECK(p.failure->error.message.find("auto_workspace_margin_m") != std::string::npos);
    st.auto_workspace_margin_m = 0.2;
    st.auto_workspace_height_m = -1;
    CHECK(gvla::plan_stage(llm, objs, "lift", "", st).failure->error.message.find("auto_workspace_height_m") !=
          std::string::npos);
  }
  SUBCASE("a backend error") {
    gvla::scripted_llm llm;
    llm.then_error(gvla::backend_errc::unavailable, "down");
    const auto p = gvla::plan_stage(llm, objs, "lift", "", st);
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "complete");
    CHECK(p.report.attempts.size() == 1);
  }
  SUBCASE("attempts exhausted") {
    gvla::scripted_llm llm;
    st.planner.max_attempts = 1;
    llm.then_text("no path here");
    const auto p = gvla::plan_stage(llm, objs, "lift", "", st);
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "attempts");
    CHECK(p.failure->error.code == gvla::planning_errc::invalid_answer);
  }
  SUBCASE("an empty task cannot be prompted") {
    gvla::scripted_llm llm;
    const auto p = gvla::plan_stage(llm, objs, "", "", st);
    REQUIRE_FALSE(p.ok());
    CHECK(p.failure->step == "prompt");
  }
}
