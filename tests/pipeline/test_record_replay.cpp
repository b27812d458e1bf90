// SPDX-License-Identifier: Apache-2.0
#include "gvla/backends/record_replay.hpp"

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/scripted_llm.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

using namespace gvla;

namespace {

std::string temp_path(const char* name) {
  return (std::filesystem::temp_directory_path() / (std::string("gvla_test_") + name + "_" + std::to_string(::getpid()))).string();
}

void check_same(const pipeline_report& a, const pipeline_report& b) {
  REQUIRE(a.ok() == b.ok());
  REQUIRE(a.lifted.objects.size() == b.lifted.objects.size());
  for (std::size_t i = 0; i < a.lifted.objects.size(); ++i) {
    CHECK(a.lifted.objects[i].label == b.lifted.objects[i].label);
    CHECK(a.lifted.objects[i].points_world == b.lifted.objects[i].points_world);
  }
  REQUIRE(a.plan.path.has_value() == b.plan.path.has_value());
  if (a.plan.path) {
    REQUIRE(a.plan.path->path_unit.size() == b.plan.path->path_unit.size());
    for (std::size_t i = 0; i < a.plan.path->path_unit.size(); ++i) CHECK(a.plan.path->path_unit[i].same_as(b.plan.path->path_unit[i]));
  }
  REQUIRE(a.grasp.candidates.size() == b.grasp.candidates.size());
  for (std::size_t i = 0; i < a.grasp.candidates.size(); ++i)
    CHECK(a.grasp.candidates[i].T_world_grasp.matrix() == b.grasp.candidates[i].T_world_grasp.matrix());
  CHECK(a.grasp.filter.reasons == b.grasp.filter.reasons);
  REQUIRE(a.trajectory_world.has_value() == b.trajectory_world.has_value());
  if (a.trajectory_world) {
    REQUIRE(a.trajectory_world->waypoints.size() == b.trajectory_world->waypoints.size());
    for (std::size_t i = 0; i < a.trajectory_world->waypoints.size(); ++i) {
      CHECK(a.trajectory_world->waypoints[i].p_world == b.trajectory_world->waypoints[i].p_world);
      CHECK(a.trajectory_world->waypoints[i].gripper_closed == b.trajectory_world->waypoints[i].gripper_closed);
    }
  }
}

}  // namespace

TEST_CASE("record -> replay gives the identical pipeline result, from a file") {
  const sim::scene scene = sim::render(sim::scene_config::tabletop(320, 240, 5));
  const rgbd_view<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};
  const std::string path = temp_path("tape.jsonl");
  const std::string task = "pick up the green block and put it on the red mat";
  pipeline_report recorded;
  {
    auto t = tape::record_to(path);
    REQUIRE(t.has_value());
    pipeline<recording_segmenter<color_segmenter>, recording_llm<template_llm>, recording_proposer<antipodal_proposer>>
        p{{color_segmenter{}, *t}, {template_llm{}, *t}, {antipodal_proposer{}, *t}};
    p.settings.plan.workspace_world = scene.suggested_workspace();
    recorded = p.run(frame, task);
    INFO((recorded.failure ? recorded.failure->what() : std::string()));
    REQUIRE(recorded.ok());
    CHECK((*t)->size() == 3);
  }
  auto t = tape::load(path);
  REQUIRE(t.has_value());
  pipeline<replaying_segmenter, replaying_llm, replaying_proposer<>> replay{replaying_segmenter{*t}, replaying_llm{*t},
                                                                          replaying_proposer<>{*t}};
  replay.settings.plan.workspace_world = scene.suggested_workspace();
  const auto replayed = replay.run(frame, task);
  INFO((replayed.failure ? replayed.failure->what() : std::string()));
  check_same(recorded, replayed);

  // A request that was not recorded (another task) is not_recorded, at the perceive stage.
  const auto other = replay.run(frame, "push the blue block to the left");
  REQUIRE_FALSE(other.ok());
  CHECK(*other.failed_stage == stage::perceive);
  CHECK(other.failure->error.code == backend_errc::not_recorded);
  std::remove(path.c_str());
}

TEST_CASE("replay: errors replay as errors, repeated requests replay in order, torn last line skipped") {
  auto t = tape::in_memory();
  scripted_llm script;
  script.then_text("first").then_error(backend_errc::rate_limited, "slow down").then_text("third");
  recording_llm<scripted_llm> rec(script, t);
  const std::vector<chat_message> msgs{{chat_role::user, "same question"}};
  CHECK(rec.complete(msgs, {})->text == "first");
  CHECK(rec.complete(msgs, {}).error().code == backend_errc::rate_limited);
  CHECK(rec.complete(msgs, {})->text == "third");
  replaying_llm rep(t);
  CHECK(rep.complete(msgs, {})->text == "first");
  auto e = rep.complete(msgs, {});
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == backend_errc::rate_limited);
  CHECK(e.error().message == "slow down");
  CHECK(rep.complete(msgs, {})->text == "third");
  CHECK(rep.complete(msgs, {}).error().code == backend_errc::not_recorded);  // asked more often than recorded
  completion_options other;
  other.temperature = 0.5;
  CHECK(replaying_llm(t).complete(msgs, other).error().code == backend_errc::not_recorded);  // options are part of the key

  const std::string path = temp_path("torn.jsonl");
  {
    auto file = tape::record_to(path);
    REQUIRE(file.has_value());
    recording_llm<template_llm> r2({}, *file);
    (void)r2.complete(msgs, {});
  }
  {
    std::ofstream f(path, std::ios::app | std::ios::binary);
    f << R"({"v":1,"kind":"llm","key":"0123)";  // a crash mid-write
  }
  auto loaded = tape::load(path);
  REQUIRE(loaded.has_value());
  CHECK((*loaded)->size() == 1);
  {
    std::ofstream f(path, std::ios::app | std::ios::binary);
    f << "\n{\"v\":1}\n" << R"({"v":1,"kind":"llm","key":"x","response":{"text":"t"}})" << "\n";
  }
  auto bad = tape::load(path);
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().code == core_errc::bad_format);
  CHECK(bad.error().index == std::optional<std::size_t>(2));
  CHECK(tape::load(path + ".missing").error().code == core_errc::io_error);
  std::remove(path.c_str());
}

TEST_CASE("replay: mask run-length code round trips and rejects bad codes") {
  image<std::uint8_t> m(7, 5, 0);
  std::mt19937 rng(42);
  for (auto& v : m.storage()) v = (rng() % 3 == 0) ? 255 : 0;
  auto back = detail::decode_mask(detail::encode_mask(m));
  REQUIRE(back.has_value());
  for (std::size_t i = 0; i < m.storage().size(); ++i) CHECK((back->storage()[i] != 0) == (m.storage()[i] != 0));
  CHECK(detail::decode_mask(nlohmann::json::parse("[2, 2, 0, 5]")).error().code == backend_errc::bad_response);
  CHECK(detail::decode_mask(nlohmann::json::parse("[2, 2, 0, 3]")).error().code == backend_errc::bad_response);
  CHECK(detail::decode_mask(nlohmann::json::parse("[100000, 2, 0, 3]")).error().code == backend_errc::bad_response);
  CHECK(detail::decode_mask(nlohmann::json::parse("\"x\"")).error().code == backend_errc::bad_response);
}
