// SPDX-License-Identifier: Apache-2.0
#include "gvla/backends/record_replay.hpp"

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/fixed_locator.hpp"
#include "gvla/backends/scripted_llm.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include "pipeline/front_end_test_util.hpp"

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

  // A whole last line (with its newline) that is not a record is an error, not a torn line;
  // a member name twice is named, with its offset in the line.
  const std::string one = R"({"v":1,"kind":"llm","key":"x","response":{"text":"t"}})";
  const std::string dup = R"({"v":1,"kind":"llm","key":"y","key":"x","response":{"text":"t"}})";
  auto d = tape::from_text(one + "\n" + dup + "\n");
  REQUIRE_FALSE(d.has_value());
  CHECK(d.error().code == core_errc::bad_format);
  CHECK(d.error().index == std::optional<std::size_t>(2));
  CHECK(d.error().offset == std::optional<std::size_t>(dup.rfind("\"key\"")));
  CHECK(d.error().message.find("twice") != std::string::npos);
  CHECK(tape::from_text(one + "\n" + R"({"v":1})" + "\n").error().index == std::optional<std::size_t>(2));
  // Cut before its newline, the same line is torn and skipped.
  auto cut = tape::from_text(one + "\n" + dup);
  REQUIRE(cut.has_value());
  CHECK((*cut)->size() == 1);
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

TEST_CASE("record -> replay of the point front end: the VLM's points and the predictor's masks") {
  const sim::scene scene = sim::render(sim::scene_config::tabletop(320, 240, 5));
  const rgbd_view<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};
  const std::string path = temp_path("vlm_tape.jsonl");
  const std::string task = "pick up the green block and put it on the red mat";
  const asm_text_locator vlm{gvla_test::asm_text_for(scene, {0, 1}), {}};
  pipeline_report recorded;
  {
    auto t = tape::record_to(path);
    REQUIRE(t.has_value());
    using front = point_front_end<recording_locator<asm_text_locator>, recording_predictor<gvla_test::gt_label_predictor>>;
    pipeline<front, template_llm> p{front{{vlm, *t}, {gvla_test::gt_label_predictor{&scene.labels}, *t}}};
    p.settings.plan.workspace_world = scene.suggested_workspace();
    recorded = p.run(frame, task);
    INFO((recorded.failure ? recorded.failure->what() : std::string()));
    REQUIRE(recorded.ok());
    CHECK((*t)->size() == 3);  // one locator answer, two masks
    REQUIRE(recorded.perception.texts.size() == 1);
    CHECK(recorded.perception.texts[0] == vlm.text);
  }
  auto t = tape::load(path);
  REQUIRE(t.has_value());
  pipeline<point_front_end<replaying_locator, replaying_predictor>, template_llm> replay{
      point_front_end<replaying_locator, replaying_predictor>{replaying_locator{*t}, replaying_predictor{*t}}};
  replay.settings.plan.workspace_world = scene.suggested_workspace();
  const auto replayed = replay.run(frame, task);
  INFO((replayed.failure ? replayed.failure->what() : std::string()));
  check_same(recorded, replayed);
  REQUIRE(replayed.perception.texts.size() == 1);
  CHECK(replayed.perception.texts[0] == vlm.text);
  REQUIRE(replayed.perception.located.size() == 2);
  CHECK(replayed.perception.located[0].points_px == recorded.perception.located[0].points_px);

  // Another frame was never shown to the VLM: not_recorded at perceive.
  const sim::scene other = sim::render(sim::scene_config::tabletop(320, 240, 6));
  const rgbd_view<float> other_frame{other.rgb.view(), other.depth_view_m(), other.cam};
  const auto miss = replay.run(other_frame, task);
  REQUIRE_FALSE(miss.ok());
  CHECK(*miss.failed_stage == stage::perceive);
  CHECK(miss.failure->error.code == backend_errc::not_recorded);
  std::remove(path.c_str());
}

TEST_CASE("replay: locator and predictor records that do not decode are bad_response, errors replay") {
  auto t = tape::in_memory();
  std::vector<rgb8> px(4 * 3);
  const image_view<rgb8> rgb(px.data(), 4, 3);
  // A recorded VLM failure replays as that failure.
  struct down_vlm {
    [[nodiscard]] result<location_answer> locate_objects(image_view<rgb8>, std::string_view) const {
      return make_error(backend_errc::timeout, "VLM timed out");
    }
  };
  recording_locator<down_vlm> rec(down_vlm{}, t);
  CHECK(rec.locate_objects(rgb, "cup").error().code == backend_errc::timeout);
  CHECK(replaying_locator(t).locate_objects(rgb, "cup").error().code == backend_errc::timeout);
  CHECK(replaying_locator(nullptr).locate_objects(rgb, "cup").error().code == backend_errc::not_recorded);
  CHECK(replaying_predictor(nullptr).predict(mask_frame{rgb, {}, {}}, mask_prompt{}).error().code ==
        backend_errc::not_recorded);

  // Hand-written records with a broken answer.
  const std::string path = temp_path("bad_vlm.jsonl");
  const std::string k = detail::image_key(rgb, "cup");
  const mask_frame mf{rgb, {}, {}};
  const std::string pk = detail::prompt_key(mf, mask_prompt{});
  for (const std::string response :
       {R"({"objects": 3})", R"({"objects": [{"label": "cup"}]})", R"({"objects": [{"label": "cup", "points_n": [[0.5]]}]})",
        R"({"objects": [], "warnings": [{"kind": 999}]})", R"({"objects": [], "texts": [1]})"}) {
    // (the predictor record's mask: a bad run-length code, a non-integer start bit)
    {
      std::ofstream f(path, std::ios::binary | std::ios::trunc);
      f << R"({"v":1,"kind":"locator","key":")" << k << R"(","response":)" << response << "}\n";
      f << R"({"v":1,"kind":"predictor","key":")" << pk << R"(","response":[{"score":1,"mask":"nonsense"}]})" << "\n";
    }
    auto loaded = tape::load(path);
    REQUIRE(loaded.has_value());
    INFO(response);
    CHECK(replaying_locator(*loaded).locate_objects(rgb, "cup").error().code == backend_errc::bad_response);
    CHECK(replaying_predictor(*loaded).predict(mf, mask_prompt{}).error().code == backend_errc::bad_response);
  }
  std::remove(path.c_str());
}

TEST_CASE("replay: mistyped fields in LLM, segmenter and proposer records and in recorded errors are bad_response") {
  std::vector<rgb8> px(4 * 3);
  const image_view<rgb8> rgb(px.data(), 4, 3);
  const std::vector<chat_message> msgs{{chat_role::user, "plan"}};
  detail::fnv1a h;
  h.text(detail::llm_request(msgs, {}).dump());
  const std::string llm_key = h.hex(), seg_key = detail::image_key(rgb, "cup");
  const grasp_query q{};
  const std::string prop_key = detail::query_key(q);
  const std::string path = temp_path("mistyped.jsonl");
  const auto write = [&](const std::string& kind, const std::string& key, const std::string& rest) {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f << R"({"v":1,"kind":")" << kind << R"(","key":")" << key << R"(",)" << rest << "}\n";
  };
  const auto check = [&](const std::string& kind, const std::string& key, const std::string& rest) {
    INFO(kind << " " << rest);
    write(kind, key, rest);
    auto t = tape::load(path);
    REQUIRE(t.has_value());
    error e;
    if (kind == "llm") e = replaying_llm(*t).complete(msgs, {}).error();
    else if (kind == "segmenter") e = replaying_segmenter(*t).segment(rgb, "cup").error();
    else e = replaying_proposer<>(*t).propose(q).error();
    CHECK(e.code == backend_errc::bad_response);
    CHECK_FALSE(e.message.empty());
  };
  // Fields of the wrong type inside a response (nlohmann's value() / get() would throw).
  check("llm", llm_key, R"("response":{"text":"t","reasoning":7})");
  check("llm", llm_key, R"("response":{"text":"t","finish":["stop"]})");
  check("llm", llm_key, R"("response":{"text":"t","prompt_tokens":"many"})");
  check("llm", llm_key, R"("response":{"text":"t","completion_tokens":8.1e23})");  // a float too large for int64
  check("segmenter", seg_key, R"("response":[{"label":3,"mask":[4,3,0,12]}])");
  check("segmenter", seg_key, R"("response":[{"label":"cup","score":"high","mask":[4,3,0,12]}])");
  check("proposer", prop_key, R"("response":[{"T_world_grasp":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,"one"]}])");
  check("proposer", prop_key, R"("response":[{"T_world_grasp":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"width_m":"wide"}])");
  // Recorded errors that are not {category, value, message}.
  for (const std::string err : {R"("error":"boom")", R"("error":{"category":5,"value":1})",
                                R"("error":{"category":"gvla.backend","value":"1"})",
                                R"("error":{"category":"gvla.backend","value":1,"message":[1]})"})
    check("llm", llm_key, err);
  // A recorded error with a value outside the enum, or 0, is internal (not a success).
  write("llm", llm_key, R"("error":{"category":"gvla.backend","value":0,"message":"m"})");
  auto t = tape::load(path);
  REQUIRE(t.has_value());
  CHECK(replaying_llm(*t).complete(msgs, {}).error().code == backend_errc::internal);
  std::remove(path.c_str());
}
