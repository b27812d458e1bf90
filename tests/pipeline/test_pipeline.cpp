// SPDX-License-Identifier: Apache-2.0
#include "gvla/pipeline/pipeline.hpp"

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/fixed_locator.hpp"
#include "gvla/backends/mask_segmenter.hpp"
#include "gvla/backends/scripted_llm.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/knowledge/bank.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include "pipeline/front_end_test_util.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <functional>
#include <limits>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

using namespace gvla;

namespace {

using default_pipeline = pipeline<color_segmenter, template_llm, antipodal_proposer, no_knowledge>;

struct fixture {
  sim::scene scene = sim::render(sim::scene_config::tabletop(640, 480, 42));
  rgbd_view<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};
};

}  // namespace

TEST_CASE("pipeline: end to end on the built-in scene") {
  fixture f;
  default_pipeline p;
  p.settings.plan.workspace_world = f.scene.suggested_workspace();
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
  for (const auto& w : r.warnings) {
    CHECK(w.rfind("workspace:", 0) == std::string::npos);
    CHECK(w.rfind("lift:", 0) == std::string::npos);  // the block is not wide
  }
}

TEST_CASE("pipeline: a target whose points span the table is a warning of the run") {
  fixture f;
  // The whole image as the target's mask: the table's points are in it.
  pipeline<given_mask_segmenter, template_llm> p;
  image<std::uint8_t> all(f.scene.rgb.width(), f.scene.rgb.height(), 1);
  REQUIRE(p.segmenter.add_label(all.view(), std::uint8_t{1}, "bowl", object_role::target));
  p.settings.plan.workspace_world = f.scene.suggested_workspace();
  const auto r = p.run(f.frame, "pick up the bowl");
  REQUIRE(r.lifted.target.has_value());
  const auto wide = std::find_if(r.warnings.begin(), r.warnings.end(),
                                 [](const std::string& w) { return w.rfind("lift: the target 'bowl' spans", 0) == 0; });
  CHECK(wide != r.warnings.end());
  // Off at +inf; a limit of 0 or NaN is refused.
  p.settings.target_extent_warn_m = std::numeric_limits<double>::infinity();
  const auto off = p.run(f.frame, "pick up the bowl");
  CHECK(std::none_of(off.warnings.begin(), off.warnings.end(), [](const std::string& w) { return w.rfind("lift:", 0) == 0; }));
  for (const double bad : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN()}) {
    p.settings.target_extent_warn_m = bad;
    const auto refused = p.run(f.frame, "pick up the bowl");
    REQUIRE(refused.failure.has_value());
    CHECK(refused.failure->error.code == pipeline_errc::invalid_settings);
    CHECK(refused.failure->error.message.find("target_extent_warn_m") != std::string::npos);
  }
}

TEST_CASE("pipeline: object points outside the workspace are a warning of the run") {
  fixture f;
  default_pipeline p;
  // A box beside the table: every object point is outside it.
  p.settings.plan.workspace_world = workspace::create({2.0, 2.0, 0.0}, {2.5, 2.5, 0.5}).value();
  const auto r = p.run(f.frame, "pick up the green block and put it on the red mat");
  REQUIRE_FALSE(r.plan.outside_workspace.empty());
  const auto it = std::find_if(r.warnings.begin(), r.warnings.end(),
                               [](const std::string& w) { return w.rfind("workspace:", 0) == 0; });
  REQUIRE(it != r.warnings.end());
  CHECK(it->find(std::to_string(r.plan.outside_workspace.size()) + " object points outside it") != std::string::npos);
  CHECK(it->find(r.plan.outside_workspace.front()) != std::string::npos);
  // A box in millimetres is refused where it is made.
  CHECK(workspace::create({-500, -500, 0}, {500, 500, 500}).error().code == core_errc::invalid_argument);
}

namespace {

/// A segmenter that fails like a model server would.
struct failing_segmenter {
  [[nodiscard]] result<std::vector<gvla::object_mask>> segment(image_view<rgb8>, std::string_view) const {
    return make_error(backend_errc::unavailable, "segmentation server down");
  }
};

/// The colour segmenter, but every segment is marked `other` (no target).
struct no_target_segmenter {
  color_segmenter inner;
  [[nodiscard]] result<std::vector<gvla::object_mask>> segment(image_view<rgb8> rgb, std::string_view q) const {
    auto s = inner.segment(rgb, q);
    if (s)
      for (auto& x : *s) x.role = object_role::other;
    return s;
  }
};

struct failing_retriever {
  [[nodiscard]] result<std::vector<scored_item>> retrieve(std::string_view, std::size_t) const {
    return make_error(knowledge_errc::dimension_mismatch, "index broken");
  }
  [[nodiscard]] result<add_report> add(knowledge_item) { return make_error(knowledge_errc::dimension_mismatch, "index broken"); }
};

struct empty_proposer {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query&) const { return std::vector<grasp_candidate>{}; }
};

/// Records the observer events.
struct recording_observer final : pipeline_observer {
  std::vector<std::string> events;
  void on_stage_start(stage s) override { events.push_back("start " + std::string(to_string(s))); }
  void on_stage_finish(stage s, double seconds, const error* e) override {
    CHECK(seconds >= 0.0);
    events.push_back((e ? "fail " : "done ") + std::string(to_string(s)));
  }
};

const char* const task = "pick up the green block and put it on the red mat";

template <class P>
pipeline_report run_on(P& p, const fixture& f) {
  p.settings.plan.workspace_world = f.scene.suggested_workspace();
  return p.run(f.frame, task);
}

}  // namespace

TEST_CASE("pipeline: a failing stage at each position reports that stage") {
  fixture f;
  SUBCASE("validate") {
    default_pipeline p;
    rgbd_view<float> bad = f.frame;
    bad.cam.intrinsics.width = 320;
    const auto r = p.run(bad, task);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::validate));
    CHECK(r.failure->error.code == core_errc::shape_mismatch);
    CHECK(r.failure->step == "frame");
  }
  SUBCASE("perceive") {
    pipeline<failing_segmenter, template_llm, antipodal_proposer, no_knowledge> p;
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::perceive));
    CHECK(r.failure->error.code == backend_errc::unavailable);
    CHECK(r.failure->step == "segment");
  }
  SUBCASE("lift") {
    pipeline<no_target_segmenter, template_llm, antipodal_proposer, no_knowledge> p;
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::lift));
    CHECK(r.failure->error.code == perception_errc::no_target);
    CHECK(r.failure->step == "target");
  }
  SUBCASE("retrieve") {
    pipeline<color_segmenter, template_llm, antipodal_proposer, failing_retriever> p;
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::retrieve));
    CHECK(r.failure->error.code == knowledge_errc::dimension_mismatch);
    CHECK(r.lifted.objects.size() == 2);  // what came before is kept
  }
  SUBCASE("plan") {
    pipeline<color_segmenter, scripted_llm, antipodal_proposer, no_knowledge> p;
    p.llm.then_error(backend_errc::unavailable, "no server");
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::plan));
    CHECK(r.failure->error.code == backend_errc::unavailable);
    CHECK(r.failure->step == "complete");
    CHECK(r.grasp.selection.has_value());  // the grasp branch still ran
  }
  SUBCASE("grasp") {
    pipeline<color_segmenter, template_llm, empty_proposer, no_knowledge> p;
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::grasp));
    CHECK(r.failure->error.code == grasp_errc::no_candidates);
    CHECK(r.failure->step == "select");
    CHECK(r.plan.path.has_value());  // the plan branch still ran
  }
  SUBCASE("grasp and plan both fail: plan first, grasp in other_failures") {
    pipeline<color_segmenter, scripted_llm, empty_proposer, no_knowledge> p;
    p.llm.then_error(backend_errc::timeout);
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::plan));
    REQUIRE(r.other_failures.size() == 1);
    CHECK(r.other_failures[0].first == stage::grasp);
  }
  SUBCASE("assemble") {
    pipeline<color_segmenter, scripted_llm, antipodal_proposer, no_knowledge> p;
    // Valid for the validator (open between the grasps) but two grasp poses cannot be assembled.
    p.llm.then_text("<ans>[(0.40, 0.52, 0.20), (0.40, 0.52, 0.10), <action>Grasp</action>, (0.4, 0.5, 0.3), "
                    "<action>Open Gripper</action>, (0.6, 0.6, 0.1), <action>Grasp</action>]</ans>");
    const auto r = run_on(p, f);
    INFO((r.failure ? r.failure->what() : std::string()));
    REQUIRE(r.failed_stage == std::optional<stage>(stage::assemble));
    CHECK(r.failure->error.code == trajectory_errc::bad_path);
    CHECK(r.failure->step == "assemble");
  }
  SUBCASE("learn") {
    pipeline<color_segmenter, scripted_llm, antipodal_proposer, knowledge_bank<>> p;
    template_llm t;
    p.settings.plan.workspace_world = f.scene.suggested_workspace();
    // Plan with the template planner's answer, then a judge answer that cannot be parsed.
    const auto msgs = build_agent_prompt(default_pipeline{}.run(f.frame, task).lifted.objects, *p.settings.plan.workspace_world, task, "");
    p.llm.then_text(t.complete(*msgs, {})->text).then_text("I am not sure what happened.");
    const auto r = p.run_and_learn(f.frame, task);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::learn));
    CHECK(r.failure->error.code == knowledge_errc::judge_unparseable);
    CHECK(r.failure->step == "judge");
    CHECK(r.trajectory_world.has_value());
    CHECK(p.knowledge.size() == 0);  // a judge that cannot be parsed adds nothing
  }
}

TEST_CASE("pipeline: concurrent and sequential runs agree; the observer sees every stage in order") {
  fixture f;
  default_pipeline seq;
  default_pipeline par;
  par.settings.concurrent_branches = true;
  recording_observer obs;
  seq.settings.plan.workspace_world = par.settings.plan.workspace_world = f.scene.suggested_workspace();
  const auto a = seq.run(f.frame, task, &obs);
  const auto b = par.run(f.frame, task);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  REQUIRE(a.plan.path->path_unit.size() == b.plan.path->path_unit.size());
  for (std::size_t i = 0; i < a.plan.path->path_unit.size(); ++i) CHECK(a.plan.path->path_unit[i].same_as(b.plan.path->path_unit[i]));
  REQUIRE(a.grasp.candidates.size() == b.grasp.candidates.size());
  CHECK(a.grasp.selection->index == b.grasp.selection->index);
  CHECK(a.grasp.filter.reasons == b.grasp.filter.reasons);
  REQUIRE(a.trajectory_world->waypoints.size() == b.trajectory_world->waypoints.size());
  for (std::size_t i = 0; i < a.trajectory_world->waypoints.size(); ++i)
    CHECK(a.trajectory_world->waypoints[i].p_world == b.trajectory_world->waypoints[i].p_world);
  const std::vector<std::string> expected{"start validate", "done validate", "start perceive", "done perceive",
                                          "start lift",     "done lift",     "start retrieve", "done retrieve",
                                          "start plan",     "done plan",     "start grasp",    "done grasp",
                                          "start assemble", "done assemble"};
  CHECK(obs.events == expected);
  CHECK(a.timings.size() == 7);
  CHECK(a.seconds(stage::grasp) > 0.0);
}

TEST_CASE("pipeline: learning adds knowledge that the next plan's prompt carries") {
  fixture f;
  pipeline<color_segmenter, template_llm, antipodal_proposer, knowledge_bank<>> p;
  p.settings.plan.workspace_world = f.scene.suggested_workspace();
  const auto first = p.run_and_learn(f.frame, task);
  INFO((first.failure ? first.failure->what() : std::string()));
  REQUIRE(first.ok());
  REQUIRE(first.learned.has_value());
  CHECK(first.learned->verdict.status == outcome::success);
  CHECK(p.knowledge.size() == first.learned->items.size());
  CHECK(!first.learned->items.empty());
  const auto second = p.run(f.frame, task);
  REQUIRE(second.ok());
  CHECK(!second.knowledge.items.empty());
  const auto& prompt = second.plan.attempts.at(0).prompt;
  CHECK(prompt.at(0).role == chat_role::system);
  CHECK(prompt.at(0).content.find(first.learned->items[0].title) != std::string::npos);
}

TEST_CASE("pipeline: the short form defaults the proposer, retriever, refiner and obstacle check") {
  using short_form = pipeline<color_segmenter, template_llm>;
  static_assert(std::is_same_v<decltype(short_form{}.proposer), antipodal_proposer>);
  static_assert(std::is_same_v<decltype(short_form{}.knowledge), no_knowledge>);
  static_assert(std::is_same_v<decltype(short_form{}.refiner), no_refiner>);
  static_assert(std::is_same_v<decltype(short_form{}.obstacle), no_obstacle_check>);
  fixture f;
  short_form p;
  const auto r = run_on(p, f);
  INFO((r.failure ? r.failure->what() : std::string("ok")));
  CHECK(r.ok());
}

TEST_CASE("pipeline: the target's mask cloud comes from the one scene back-projection") {
  fixture f;
  default_pipeline p;
  const auto r = run_on(p, f);
  REQUIRE(r.ok());
  const std::size_t t = *r.lifted.target;
  const auto ref = backproject(f.frame.depth, r.perception.segments[t].mask_view(), f.frame.cam,
                               {.min_depth = 0.05f, .max_depth = 5.0f, .stride = 1, .roi = {}, .frame = cloud_frame::world});
  REQUIRE(ref.has_value());
  // The lift stage's cloud: the masked back-projection's points inside the object's depth band.
  std::vector<Eigen::Vector3f> banded;
  const int W = f.frame.depth.width();
  for (std::size_t k = 0; k < ref->size(); ++k) {
    const std::uint32_t p = ref->pixel_index[k];
    if (r.lifted.bands[t].contains(f.frame.depth.metres(static_cast<int>(p) % W, static_cast<int>(p) / W)))
      banded.push_back(ref->xyz[k]);
  }
  CHECK(r.lifted.clouds_world[t].xyz == banded);
  CHECK(r.grasp.object_points == banded.size());
  CHECK(banded.size() > ref->size() / 2);
  const auto strided = backproject(f.frame.depth, f.frame.cam,
                                   {.min_depth = 0.05f, .max_depth = 5.0f, .stride = 2, .roi = {}, .frame = cloud_frame::world});
  CHECK(r.grasp.scene_points == strided->size());
}

TEST_CASE("pipeline: the scene kept between runs is rebuilt for each frame; reports equal a fresh pipeline's") {
  const sim::scene a = sim::render(sim::scene_config::tabletop(320, 240, 42));
  const sim::scene b = sim::render(sim::scene_config::tabletop(320, 240, 7));
  const sim::scene small = sim::render(sim::scene_config::tabletop(160, 120, 42));
  const auto frame_of = [](const sim::scene& s) { return rgbd_view<float>{s.rgb.view(), s.depth_view_m(), s.cam}; };
  const auto fresh_run = [&](const sim::scene& s) {
    default_pipeline q;
    q.settings.plan.workspace_world = s.suggested_workspace();
    return q.run(frame_of(s), task);
  };
  const auto same = [](const pipeline_report& x, const pipeline_report& y) {
    if (x.ok() != y.ok() || x.grasp.scene_points != y.grasp.scene_points) return false;
    if (x.grasp.filter.reasons != y.grasp.filter.reasons) return false;
    if (x.lifted.clouds_world.size() != y.lifted.clouds_world.size()) return false;
    for (std::size_t i = 0; i < x.lifted.clouds_world.size(); ++i)
      if (x.lifted.clouds_world[i].xyz != y.lifted.clouds_world[i].xyz) return false;
    if (!x.ok()) return x.failure->error.code == y.failure->error.code;
    if (x.grasp.selection->index != y.grasp.selection->index) return false;
    if (x.trajectory_world->waypoints.size() != y.trajectory_world->waypoints.size()) return false;
    for (std::size_t i = 0; i < x.trajectory_world->waypoints.size(); ++i)
      if (x.trajectory_world->waypoints[i].p_world != y.trajectory_world->waypoints[i].p_world) return false;
    return true;
  };
  const pipeline_report ref_a = fresh_run(a), ref_b = fresh_run(b), ref_small = fresh_run(small);
  REQUIRE(ref_a.ok());
  REQUIRE(ref_b.ok());

  default_pipeline p;
  CHECK(p.scratch.kept_bytes() == 0);
  const auto run = [&](const sim::scene& s) {
    p.settings.plan.workspace_world = s.suggested_workspace();
    return p.run(frame_of(s), task);
  };
  CHECK(same(run(a), ref_a));
  // The stride-2 scene's storage (16 bytes a point) and the filter's window are kept.
  const std::size_t kept = p.scratch.kept_bytes();
  CHECK(kept > ref_a.grasp.scene_points * 16);
  CHECK(same(run(b), ref_b));
  CHECK(same(run(small), ref_small));
  CHECK(same(run(a), ref_a));
  CHECK(p.scratch.kept_bytes() == kept);  // the largest frame's storage, reused

  SUBCASE("a run that fails in the lift leaves nothing wrong for the next") {
    image<float> nan_depth(320, 240, std::numeric_limits<float>::quiet_NaN());
    p.settings.plan.workspace_world = a.suggested_workspace();
    const auto failed = p.run(rgbd_view<float>{a.rgb.view(), depth_view<float>(nan_depth.view()), a.cam}, task);
    REQUIRE_FALSE(failed.ok());
    CHECK(failed.failed_stage == stage::lift);
    CHECK(same(run(a), ref_a));
  }
  SUBCASE("a copy starts with nothing kept; release frees") {
    const default_pipeline copy = p;
    CHECK(copy.scratch.kept_bytes() == 0);
    CHECK(p.scratch.kept_bytes() == kept);
    p.scratch.release();
    CHECK(p.scratch.kept_bytes() == 0);
    CHECK(same(run(b), ref_b));
  }
  SUBCASE("two threads running one pipeline get the reports of fresh pipelines") {
    const pipeline_settings settings = p.settings;
    p.settings.plan.workspace_world = a.suggested_workspace();  // the same workspace for both scenes
    const pipeline_report wa = fresh_run(a);
    default_pipeline q;
    q.settings.plan.workspace_world = a.suggested_workspace();
    const pipeline_report wb = q.run(frame_of(b), task);
    bool all_same = true;
    std::thread other([&] {
      for (int i = 0; i < 3; ++i) all_same = same(p.run(frame_of(b), task), wb) && all_same;
    });
    bool here = true;
    for (int i = 0; i < 3; ++i) here = same(p.run(frame_of(a), task), wa) && here;
    other.join();
    CHECK(here);
    CHECK(all_same);
    p.settings = settings;
  }
}

TEST_CASE("pipeline: invalid settings are refused before any stage runs, naming the field") {
  fixture f;
  auto refused = [&](auto mutate, const char* field) {
    CAPTURE(field);
    default_pipeline p;
    mutate(p.settings);
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::validate));
    CHECK(r.failure->step == "settings");
    CHECK(r.failure->error.code == pipeline_errc::invalid_settings);
    CHECK(r.failure->error.message.find(field) != std::string::npos);
    CHECK(r.perception.segments.empty());
  };
  refused([](pipeline_settings& s) { s.scene.max_depth = 0.0f; }, "max_depth");
  refused([](pipeline_settings& s) { s.grasp.scene_stride = 0; }, "scene_stride");
  refused([](pipeline_settings& s) { s.grasp.crop_margin_m = -1.0f; }, "crop_margin_m");
  refused([](pipeline_settings& s) { s.grasp.filter.min_points = 0; }, "min_points");
  refused([](pipeline_settings& s) { s.plan.auto_workspace_margin_m = -1.0; }, "auto_workspace_margin_m");
  // Every stage's settings are checked, under the member's name.
  refused([](pipeline_settings& s) { s.refine.max_iterations = -1; }, "refine_options::max_iterations");
  refused([](pipeline_settings& s) { s.lift.min_points = 0; }, "lift_options::min_points");
  refused([](pipeline_settings& s) { s.knowledge.k = 1u << 20; }, "retrieve_settings::k");
  refused([](pipeline_settings& s) { s.knowledge.render.header = "\xff"; }, "render_options::header");
  refused([](pipeline_settings& s) { s.trajectory.pre_grasp_backoff_m = -0.1; }, "trajectory_settings::pre_grasp_backoff_m");
  refused([](pipeline_settings& s) { s.learn.max_items = 0; }, "learn_options::max_items");
  for (const auto& member_and_mutation :
       std::vector<std::pair<std::string, std::function<void(pipeline_settings&)>>>{
           {"pipeline_settings.refine:", [](pipeline_settings& s) { s.refine.max_iterations = -1; }},
           {"pipeline_settings.lift:", [](pipeline_settings& s) { s.lift.min_points = 0; }},
           {"pipeline_settings.knowledge:", [](pipeline_settings& s) { s.knowledge.k = 1u << 20; }},
           {"pipeline_settings.trajectory:", [](pipeline_settings& s) { s.trajectory.pre_grasp_backoff_m = -0.1; }},
           {"pipeline_settings.learn:", [](pipeline_settings& s) { s.learn.max_items = 0; }}}) {
    const std::string& member = member_and_mutation.first;  // no structured binding: clang 14 lambdas
    pipeline_settings s;
    member_and_mutation.second(s);
    const auto v = s.validate();
    REQUIRE_FALSE(v.has_value());
    CHECK(v.error().code == pipeline_errc::invalid_settings);
    CHECK(v.error().message.rfind(member, 0) == 0);
  }
  // The defaults are valid.
  CHECK(pipeline_settings{}.validate().has_value());
}

namespace {

/// A path in the answer format through the world points `pts` (the workspace's unit
/// coordinates), with `Grasp` after the second point and `Open Gripper` at the end.
std::string path_answer(const workspace& ws, const std::vector<Eigen::Vector3d>& pts) {
  std::string s = "<ans>[";
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3d u = ws.to_unit(pts[i]);
    char buf[96];
    std::snprintf(buf, sizeof buf, "(%.4f, %.4f, %.4f), ", u.x(), u.y(), u.z());
    s += buf;
    if (i == 1) s += "<action>Grasp</action>, ";
  }
  return s + "<action>Open Gripper</action>]</ans>";
}

/// A path that grasps at `at` and puts down above the mat.
std::string grasp_path_at(const fixture& f, const Eigen::Vector3d& at) {
  const Eigen::Vector3d up(0, 0, 0.10);
  const Eigen::Vector3d mat = f.scene.object_centre(1) + Eigen::Vector3d(0, 0, 0.08);
  return path_answer(f.scene.suggested_workspace(), {at + up, at, at + up, mat});
}

using scripted_pipeline = pipeline<color_segmenter, scripted_llm, antipodal_proposer, no_knowledge>;

}  // namespace

TEST_CASE("pipeline: plan-grasp consistency, by policy") {
  fixture f;
  const Eigen::Vector3d block = f.scene.object_centre(0);
  // 15 cm beside the block, in free space: not where the gripper will grasp.
  const Eigen::Vector3d off = block + Eigen::Vector3d(0.0, 0.15, 0.0);
  scripted_pipeline p;
  p.settings.plan.workspace_world = f.scene.suggested_workspace();
  // Oracle: the path's Grasp point (world) is the point before Grasp, to within the answer's rounding.
  const auto check_first = [&](const pipeline_report& r) {
    REQUIRE(!r.plan_grasp.checks.empty());
    const auto& c = r.plan_grasp.checks.front();
    CHECK(c.plan_attempt == 1);
    CHECK((c.path_grasp_world - off).norm() < 1e-3);
    REQUIRE(r.grasp.chosen().has_value());
    CHECK(c.grasp_tcp_world == r.grasp.chosen()->tcp_world());
    CHECK(c.distance_m == doctest::Approx((off - r.grasp.chosen()->tcp_world()).norm()));
    CHECK(c.distance_m > p.settings.plan_grasp.max_distance_m);
    CHECK(!c.within);
  };

  SUBCASE("a path at the grasped object passes without a warning") {
    p.llm.then_text(grasp_path_at(f, block));
    const auto r = p.run(f.frame, task);
    INFO((r.failure ? r.failure->what() : std::string("ok")));
    REQUIRE(r.ok());
    REQUIRE(r.plan_grasp.checks.size() == 1);
    CHECK(r.plan_grasp.checks[0].within);
    CHECK(r.plan_grasp.consistent());
    CHECK(r.warnings.empty());
    CHECK(p.llm.requests().size() == 1);
  }
  SUBCASE("warn (the default): the run succeeds with a warning naming both points and the distance") {
    CHECK(p.settings.plan_grasp.policy == plan_grasp_policy::warn);
    CHECK(p.settings.plan_grasp.max_distance_m == 0.05);
    p.llm.then_text(grasp_path_at(f, off));
    const auto r = p.run(f.frame, task);
    INFO((r.failure ? r.failure->what() : std::string("ok")));
    REQUIRE(r.ok());
    check_first(r);
    CHECK(!r.plan_grasp.replanned);
    REQUIRE(r.warnings.size() == 1);
    const auto& c = r.plan_grasp.checks[0];
    char dist[32];
    std::snprintf(dist, sizeof dist, "%.3f m", c.distance_m);
    char at[64];
    std::snprintf(at, sizeof at, "(%.3f, %.3f, %.3f)", c.path_grasp_world.x(), c.path_grasp_world.y(), c.path_grasp_world.z());
    CHECK(r.warnings[0].find(dist) != std::string::npos);
    CHECK(r.warnings[0].find(at) != std::string::npos);
    std::snprintf(at, sizeof at, "(%.3f, %.3f, %.3f)", c.grasp_tcp_world.x(), c.grasp_tcp_world.y(), c.grasp_tcp_world.z());
    CHECK(r.warnings[0].find(at) != std::string::npos);
    CHECK(r.trajectory_world.has_value());
    CHECK(p.llm.requests().size() == 1);
  }
  SUBCASE("fail: assemble fails at step consistency with plan_grasp_mismatch") {
    p.settings.plan_grasp.policy = plan_grasp_policy::fail;
    p.llm.then_text(grasp_path_at(f, off));
    const auto r = p.run(f.frame, task);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::assemble));
    CHECK(r.failure->step == "consistency");
    CHECK(r.failure->error.code == pipeline_errc::plan_grasp_mismatch);
    check_first(r);
    CHECK(!r.trajectory_world.has_value());
    CHECK(r.warnings.empty());
  }
  SUBCASE("fail: a larger limit accepts the same path") {
    p.settings.plan_grasp.policy = plan_grasp_policy::fail;
    p.settings.plan_grasp.max_distance_m = 0.5;
    p.llm.then_text(grasp_path_at(f, off));
    const auto r = p.run(f.frame, task);
    REQUIRE(r.ok());
    CHECK(r.plan_grasp.checks.at(0).within);
  }
  SUBCASE("replan: the grasp's position reaches the second prompt; a consistent replan is used") {
    p.settings.plan_grasp.policy = plan_grasp_policy::replan;
    p.llm.then_text(grasp_path_at(f, off)).then_text(grasp_path_at(f, block));
    recording_observer obs;
    const auto r = p.run(f.frame, task, &obs);
    INFO((r.failure ? r.failure->what() : std::string("ok")));
    REQUIRE(r.ok());
    check_first(r);
    CHECK(r.plan_grasp.replanned);
    REQUIRE(r.plan_grasp.checks.size() == 2);
    CHECK(r.plan_grasp.checks[1].plan_attempt == 2);
    CHECK(r.plan_grasp.checks[1].within);
    CHECK(r.plan_grasp.consistent());
    CHECK(r.warnings.empty());
    REQUIRE(r.plan_grasp.first_plan.has_value());
    CHECK(r.plan_grasp.first_plan->path.has_value());
    // The trajectory follows the second plan: its last point is the second answer's.
    CHECK((Eigen::Vector3d(r.plan.path->path_world[1].p_world) - block).norm() < 1e-3);
    const auto reqs = p.llm.requests();
    REQUIRE(reqs.size() == 2);
    const Eigen::Vector3d g = f.scene.suggested_workspace().to_unit(r.grasp.chosen()->tcp_world());
    char at[64];
    std::snprintf(at, sizeof at, "(%.3f, %.3f, %.3f)", g.x(), g.y(), g.z());
    CHECK(reqs[1].messages.back().content.find(at) != std::string::npos);
    CHECK(reqs[0].messages.back().content.find(at) == std::string::npos);
    CHECK(std::count(obs.events.begin(), obs.events.end(), std::string("start plan")) == 2);
  }
  SUBCASE("replan: a second mismatch is a warning naming plan 2") {
    p.settings.plan_grasp.policy = plan_grasp_policy::replan;
    p.llm.then_text(grasp_path_at(f, off)).then_text(grasp_path_at(f, off));
    const auto r = p.run(f.frame, task);
    REQUIRE(r.ok());
    REQUIRE(r.plan_grasp.checks.size() == 2);
    CHECK(!r.plan_grasp.checks[1].within);
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].find("plan 2") != std::string::npos);
  }
  SUBCASE("replan: a replan that fails keeps the first path, with a warning") {
    p.settings.plan_grasp.policy = plan_grasp_policy::replan;
    p.llm.then_text(grasp_path_at(f, off)).then_error(backend_errc::timeout, "no answer");
    const auto r = p.run(f.frame, task);
    REQUIRE(r.ok());
    CHECK(r.plan_grasp.replanned);
    REQUIRE(r.plan_grasp.replan_error.has_value());
    CHECK(r.plan_grasp.replan_error->code == backend_errc::timeout);
    CHECK(!r.plan_grasp.first_plan.has_value());
    CHECK(r.warnings.size() == 2);  // the failed replan, the mismatch
  }
}

TEST_CASE("pipeline: invalid plan-grasp settings are refused, naming the field") {
  fixture f;
  for (const double d : {0.0, -0.1, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    CAPTURE(d);
    default_pipeline p;
    p.settings.plan_grasp.max_distance_m = d;
    const auto r = run_on(p, f);
    REQUIRE(r.failed_stage == std::optional<stage>(stage::validate));
    CHECK(r.failure->error.code == pipeline_errc::invalid_settings);
    CHECK(r.failure->error.message.find("plan_grasp_settings::max_distance_m") != std::string::npos);
  }
  default_pipeline p;
  p.settings.plan_grasp.policy = static_cast<plan_grasp_policy>(7);
  const auto r = run_on(p, f);
  REQUIRE(r.failed_stage == std::optional<stage>(stage::validate));
  CHECK(r.failure->error.code == pipeline_errc::invalid_settings);
  CHECK(r.failure->error.message.find("plan_grasp_settings::policy") != std::string::npos);
}

TEST_CASE("pipeline: the point front end (VLM points -> masks) end to end on the built-in scene") {
  fixture f;
  using front = point_front_end<asm_text_locator, gvla_test::gt_label_predictor>;
  pipeline<front, template_llm> p{front{asm_text_locator{gvla_test::asm_text_for(f.scene, {0, 1}), {}},
                                        gvla_test::gt_label_predictor{&f.scene.labels}}};
  p.settings.plan.workspace_world = f.scene.suggested_workspace();
  const auto r = p.run(f.frame, "pick up the green block and put it on the red mat");
  INFO((r.failure ? r.failure->what() : std::string("ok")));
  REQUIRE(r.ok());
  REQUIRE(r.perception.segments.size() == 2);
  REQUIRE(r.perception.located.size() == 2);
  CHECK(r.perception.texts.size() == 1);
  REQUIRE(r.target() != nullptr);
  CHECK(r.target()->label == "green block");
  const auto chosen = r.grasp.chosen();
  REQUIRE(chosen.has_value());
  CHECK((chosen->tcp_world() - f.scene.object_centre(0)).norm() < 0.05);
  REQUIRE(r.trajectory_world.has_value());

  SUBCASE("locate settings are validated with the others") {
    p.settings.locate.max_objects = 0;
    const auto bad = p.run(f.frame, "pick up the green block");
    REQUIRE_FALSE(bad.ok());
    CHECK(*bad.failed_stage == stage::validate);
    CHECK(bad.failure->error.code == pipeline_errc::invalid_settings);
    CHECK(bad.failure->error.message.find("pipeline_settings.locate") != std::string::npos);
  }
  SUBCASE("the front end's warnings are the run's, marked perceive") {
    p.settings.locate.max_objects = 1;  // the mat is dropped with a warning
    const auto one = p.run(f.frame, "pick up the green block and put it on the red mat");
    REQUIRE_FALSE(one.perception.warnings.empty());
    CHECK(std::find(one.warnings.begin(), one.warnings.end(), "perceive: " + one.perception.warnings.front()) !=
          one.warnings.end());
  }
  SUBCASE("a VLM answer that does not parse fails perceive at step locate") {
    p.segmenter.locator.text = "I see no block.";
    const auto bad = p.run(f.frame, "pick up the green block");
    REQUIRE_FALSE(bad.ok());
    CHECK(*bad.failed_stage == stage::perceive);
    CHECK(bad.failure->step == "locate");
  }
}

// The point front end takes a refiner (the mask predictor takes clicks).
static_assert(std::is_class_v<pipeline<point_front_end<asm_text_locator, gvla_test::gt_label_predictor>, template_llm,
                                       antipodal_proposer, no_knowledge, no_refiner>>);
