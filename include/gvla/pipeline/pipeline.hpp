// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `pipeline<Segmenter, Refiner, Llm, Retriever, Proposer>`: perceive -> lift ->
/// (plan || grasp) -> assemble [-> learn] on one RGB-D frame and an instruction.
///
/// The pipeline is the only place that knows the order of the stages; each stage is
/// also a public member function that can be called alone, and each is built from the
/// free functions of its area (perception/, planning/, grasp/, knowledge/).
///
/// Stages and their failures (`pipeline_report::failed_stage`):
///  - `validate`: the frame (sizes, intrinsics) — `core_errc`;
///  - `perceive`: `segmenter.segment` (+ the click refinement loop when the segmenter is
///    interactive and a refiner other than `no_refiner` is given) — the segmenter's or
///    `perception_errc`;
///  - `lift`: mask -> points -> 3D (`lift_segments`) — `perception_errc`, and
///    `pipeline_errc::no_target` when no object has the `target` role;
///  - `retrieve`: `knowledge.retrieve(instruction, k)` — the retriever's error;
///  - `plan`: the retrying planner (prompt -> complete -> parse -> validate) — `planning_errc`,
///    `backend_errc`;
///  - `grasp`: back-project the scene (world frame), crop it to the target's 3D range,
///    `proposer.propose`, to the canonical frame, the collision filter (with the optional
///    occluded-space test and obstacle check), nearest-centre selection — `grasp_errc`, ...;
///  - `assemble`: `assemble_trajectory` + `validate_trajectory` — `trajectory_errc`;
///  - `learn` (only in `run_and_learn`): judge -> extract -> add — `knowledge_errc`, `backend_errc`.
///
/// The plan and grasp branches share only the lifted objects; with
/// `settings.concurrent_branches` the grasp branch runs on a second thread while the plan
/// branch runs on the calling one. Both branches are deterministic, so the result is the
/// same as the sequential run.
///
/// Thread-safety: `run` is const. One pipeline per thread is always safe; a pipeline
/// shared by threads is safe when its backends' const members are (the shipped defaults
/// are). `run_and_learn` and `learn` add to the knowledge bank and are not const.
/// The observer is called from one thread at a time (the pipeline serialises the calls).

#include "gvla/core/frame.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/core/workspace.hpp"
#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/crop.hpp"
#include "gvla/grasp/concepts.hpp"
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/selection.hpp"
#include "gvla/knowledge/concepts.hpp"
#include "gvla/knowledge/item.hpp"
#include "gvla/knowledge/learn.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/lift.hpp"
#include "gvla/perception/refine.hpp"
#include "gvla/pipeline/trajectory.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/planner.hpp"

#include <chrono>
#include <cstdio>
#include <future>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace gvla {

/// @brief Codes of the pipeline itself.
enum class pipeline_errc : std::uint8_t {
  no_target = 1,     ///< no lifted object has the `target` role
  invalid_settings,  ///< a pipeline setting outside its domain
  not_run,           ///< a stage was not reached because an earlier one failed
};

[[nodiscard]] constexpr const char* category_name(pipeline_errc) noexcept { return "gvla.pipeline"; }
[[nodiscard]] constexpr std::string_view describe(pipeline_errc e) noexcept {
  switch (e) {
    case pipeline_errc::no_target: return "no target object";
    case pipeline_errc::invalid_settings: return "invalid settings";
    case pipeline_errc::not_run: return "stage not run";
  }
  return "unknown pipeline error";
}
[[nodiscard]] inline std::error_code make_error_code(pipeline_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<pipeline_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::pipeline_errc> : std::true_type {};

namespace gvla {

/// @brief The stages, in order.
enum class stage : std::uint8_t { validate, perceive, lift, retrieve, plan, grasp, assemble, learn };

[[nodiscard]] constexpr std::string_view to_string(stage s) noexcept {
  switch (s) {
    case stage::validate: return "validate";
    case stage::perceive: return "perceive";
    case stage::lift: return "lift";
    case stage::retrieve: return "retrieve";
    case stage::plan: return "plan";
    case stage::grasp: return "grasp";
    case stage::assemble: return "assemble";
    case stage::learn: return "learn";
  }
  return "validate";
}

/// @brief Receives stage events (progress display, logging). Default: ignore everything.
/// Calls are serialised by the pipeline; an observer must not throw.
class pipeline_observer {
 public:
  virtual ~pipeline_observer() = default;
  virtual void on_stage_start(stage) {}
  /// @param failure the stage's error, or nullptr when it succeeded
  virtual void on_stage_finish(stage, double /*seconds*/, const error* /*failure*/) {}
};

/// @brief Wall time of one stage.
struct stage_timing {
  stage which{stage::validate};
  double seconds{0.0};
};

/// @brief Where the object centre of the selection comes from.
enum class centre_source : std::uint8_t {
  object_points,  ///< the centroid of the target's lifted 3D points (the paper's rule)
  object_cloud,   ///< the centroid of the target's cropped / masked cloud
};

/// @brief Settings of the pipeline. Plain values; the sub-settings are the stages'.
struct pipeline_settings {
  /// The workspace of the planner's normalised coordinates. Unset: the box of the lifted
  /// objects' points grown by `auto_workspace_margin_m` (and `auto_workspace_height_m` up).
  std::optional<workspace> workspace_world{};
  double auto_workspace_margin_m{0.20};
  double auto_workspace_height_m{0.40};
  refine_options refine{};               ///< the click refinement loop (interactive segmenters only)
  lift_options lift{};                   ///< mask -> points -> 3D
  std::size_t knowledge_k{3};            ///< items retrieved for the planner (0 = none)
  render_options knowledge_render{};     ///< how retrieved items are rendered into the prompt
  planner_settings planner{};            ///< prompt, parser, validator, attempts
  backproject_options scene_cloud{.min_depth = 0.05f, .max_depth = 5.0f, .stride = 2, .roi = {}, .frame = cloud_frame::world};
  float crop_margin_m{0.03f};            ///< grown around the target's 3D range for the object cloud
  bool object_cloud_from_mask{true};     ///< object cloud: the target's mask back-projected (else the crop)
  parallel_jaw_gripper gripper{};        ///< the gripper model of the filter
  filter_settings filter{};              ///< collision filter (+ occluded-space test)
  selection_settings selection{};        ///< nearest-centre selection
  centre_source centre{centre_source::object_points};
  trajectory_settings trajectory{};      ///< assembly
  learn_options learn{};                 ///< judge / extract (run_and_learn only)
  bool concurrent_branches{false};       ///< run the grasp branch on a second thread
};

/// @brief What the perception stages produced.
struct perception_report {
  std::vector<segment> segments;            ///< final segments (after refinement), segmenter order
  std::vector<refine_outcome> refinement;   ///< per segment, when the refinement loop ran
  std::vector<scene_object> objects;        ///< lifted objects (world points)
  std::vector<lift_drop> drops;             ///< points that could not be lifted
};

/// @brief What the grasp branch produced.
struct grasp_report {
  std::size_t scene_points{0};
  std::size_t object_points{0};
  Eigen::AlignedBox3f object_range{};                 ///< the crop box (world)
  Eigen::Vector3d object_centre_world{Eigen::Vector3d::Zero()};
  std::vector<grasp_candidate> candidates;            ///< canonical, the proposer's order
  filter_result filter{};                             ///< reasons per candidate, counts
  std::optional<grasp_selection> selection{};
  [[nodiscard]] std::optional<grasp_candidate> chosen() const {
    if (!selection) return std::nullopt;
    return candidates[selection->index];
  }
};

/// @brief Everything a run produced, for debugging: every stage's output, the timings,
/// and which stage failed with what error.
struct pipeline_report {
  std::string instruction;
  perception_report perception;
  std::vector<scored_item> knowledge;
  plan_report plan{};
  grasp_report grasp;
  std::optional<trajectory> trajectory_world{};
  std::optional<learn_report> learned{};
  std::vector<stage_timing> timings;
  std::optional<stage> failed_stage{};
  std::optional<error> failure{};
  /// Errors of stages that failed after the first failure (the other branch, learn).
  std::vector<std::pair<stage, error>> other_failures;

  [[nodiscard]] bool ok() const noexcept { return !failed_stage.has_value(); }
  [[nodiscard]] double seconds(stage s) const noexcept {
    double t = 0;
    for (const auto& x : timings)
      if (x.which == s) t += x.seconds;
    return t;
  }
  /// @brief The target object (the first with the `target` role), when perception got that far.
  [[nodiscard]] const scene_object* target() const noexcept {
    for (const auto& o : perception.objects)
      if (o.role == object_role::target) return &o;
    return nullptr;
  }
};

namespace detail {

/// @brief Serialises observer calls and records the timing of each stage.
class stage_clock {
 public:
  stage_clock(pipeline_observer* obs, std::vector<stage_timing>& timings) : obs_(obs), timings_(timings) {}
  template <class F>
  auto time(stage s, F&& f) {
    {
      std::scoped_lock lock(mutex_);
      if (obs_) obs_->on_stage_start(s);
    }
    const auto t0 = std::chrono::steady_clock::now();
    auto out = f();
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const error* failure = failure_of(out);
    std::scoped_lock lock(mutex_);
    timings_.push_back({s, sec});
    if (obs_) obs_->on_stage_finish(s, sec, failure);
    return out;
  }

 private:
  template <class T>
  static const error* failure_of(const result<T>& r) {
    return r ? nullptr : &r.error();
  }
  static const error* failure_of(const plan_report& r) { return r.path ? nullptr : &r.path.error(); }

  pipeline_observer* obs_;
  std::vector<stage_timing>& timings_;
  std::mutex mutex_;
};

template <class T>
struct is_no_refiner : std::is_same<T, no_refiner> {};

}  // namespace detail

/// @brief The generic pipeline (see the file doc).
/// @tparam Segmenter a `segmenter` (e.g. `color_segmenter`, your VLM + SAM)
/// @tparam Refiner a `point_refiner`, or `no_refiner` (refinement off)
/// @tparam Llm an `llm_backend` (e.g. `template_llm`, `openai_chat_client`)
/// @tparam Retriever a `knowledge_retriever`, or `no_knowledge`
/// @tparam Proposer a `grasp_proposer` (e.g. `antipodal_proposer`, your M2T2 client)
/// @tparam Obstacle a `grasp_obstacle_check` (e.g. FCL obstacles), `no_obstacle_check` by default
///
/// Backends are public members, configured by assignment:
/// @code
///   gvla::pipeline<gvla::color_segmenter, gvla::no_refiner, gvla::template_llm, gvla::no_knowledge,
///                  gvla::antipodal_proposer> p;
///   p.settings.workspace_world = scene.suggested_workspace();
///   auto report = p.run(frame, "pick up the green block and put it on the red mat");
/// @endcode
template <class Segmenter, class Refiner, class Llm, class Retriever, class Proposer,
          class Obstacle = no_obstacle_check>
class pipeline {
  static_assert(segmenter<Segmenter>,
                "Segmenter must model gvla::segmenter: segment(image_view<rgb8>, std::string_view) -> "
                "result<std::vector<segment>>");
  static_assert(point_refiner<Refiner>,
                "Refiner must model gvla::point_refiner (use gvla::no_refiner to turn refinement off)");
  static_assert(llm_backend<Llm>,
                "Llm must model gvla::llm_backend: complete(std::span<const chat_message>, const "
                "completion_options&) -> result<completion>");
  static_assert(knowledge_retriever<Retriever>,
                "Retriever must model gvla::knowledge_retriever (use gvla::no_knowledge to turn knowledge off)");
  static_assert(grasp_proposer<Proposer>,
                "Proposer must model gvla::grasp_proposer: a static convention and propose(const grasp_query&) -> "
                "result<std::vector<grasp_candidate>>");
  static_assert(grasp_obstacle_check<Obstacle>, "Obstacle must model gvla::grasp_obstacle_check");

 public:
  Segmenter segmenter{};
  Refiner refiner{};
  Llm llm{};
  Retriever knowledge{};
  Proposer proposer{};
  Obstacle obstacle{};
  pipeline_settings settings{};

  /// @brief Stages `perceive` + `lift`: segments (refined when possible) and lifted objects.
  template <class DepthT>
  [[nodiscard]] result<perception_report> perceive(const rgbd_frame<DepthT>& frame, std::string_view instruction) const {
    perception_report out;
    auto segs = perceive_segments(frame, instruction, out);
    if (!segs) return forward_error(std::move(segs.error()));
    auto lifted = lift_stage(frame, out);
    if (!lifted) return forward_error(std::move(lifted.error()));
    return out;
  }

  /// @brief Stage `retrieve`: knowledge items for the instruction (empty when `knowledge_k` is 0).
  [[nodiscard]] result<std::vector<scored_item>> retrieve(std::string_view instruction) const {
    if (settings.knowledge_k == 0) return std::vector<scored_item>{};
    return knowledge.retrieve(instruction, settings.knowledge_k);
  }

  /// @brief Stage `plan`: the retrying planner over the objects.
  [[nodiscard]] plan_report plan(std::span<const scene_object> objects, std::string_view instruction,
                                 std::span<const scored_item> items = {}) const {
    const auto ws = workspace_for(objects);
    if (!ws) {
      plan_report r;
      r.path = forward_error(ws.error());
      return r;
    }
    const std::string block = items.empty() ? std::string() : render_knowledge(items, settings.knowledge_render);
    planner<const Llm&> p(llm, settings.planner);
    return p.plan(objects, *ws, instruction, block);
  }

  /// @brief Stage `grasp`: scene cloud, crop, propose, filter, select.
  /// @param report filled as far as the stage got (also on failure)
  template <class DepthT>
  [[nodiscard]] result<void> grasp(const rgbd_frame<DepthT>& frame, std::span<const scene_object> objects,
                                   std::span<const segment> segments, grasp_report& report) const {
    const scene_object* target = nullptr;
    std::size_t target_index = 0;
    for (std::size_t i = 0; i < objects.size(); ++i)
      if (objects[i].role == object_role::target) {
        target = &objects[i];
        target_index = i;
        break;
      }
    if (!target) return make_error(pipeline_errc::no_target, "no object has the target role");
    auto scene = backproject(frame.depth, frame.cam, settings.scene_cloud);
    if (!scene) return forward_error(std::move(scene.error()));
    report.scene_points = scene->size();
    if (scene->empty()) return make_error(grasp_errc::empty_scene, "the frame has no valid depth in the scene range");

    // The target's 3D range: its lifted points, and its mask cloud when there is one.
    point_cloud object;
    const segment* mask = nullptr;
    for (const auto& s : segments)
      if (s.label == target->label) {
        mask = &s;
        break;
      }
    if (settings.object_cloud_from_mask && mask && mask->mask.width() == frame.depth.width() &&
        mask->mask.height() == frame.depth.height()) {
      backproject_options o = settings.scene_cloud;
      o.stride = 1;
      auto mc = backproject(frame.depth, mask->mask_view(), frame.cam, o);
      if (!mc) return forward_error(std::move(mc.error()));
      object = std::move(*mc);
    }
    std::vector<Eigen::Vector3f> range_points;
    for (const auto& p : target->points_world) range_points.push_back(p.cast<float>());
    range_points.insert(range_points.end(), object.xyz.begin(), object.xyz.end());
    auto range = object_range(range_points, settings.crop_margin_m);
    if (!range) return forward_error(std::move(range.error()));
    report.object_range = *range;
    if (object.empty()) object = crop(*scene, *range);
    report.object_points = object.size();
    if (object.empty()) return make_error(grasp_errc::empty_object, "the target's 3D range holds no scene point");

    Eigen::Vector3d centre;
    if (settings.centre == centre_source::object_cloud) {
      centre = Eigen::Vector3d::Zero();
      for (const auto& p : object.xyz) centre += p.cast<double>();
      centre /= static_cast<double>(object.size());
    } else {
      auto c = object_centre(target->points_world);
      if (!c) return forward_error(std::move(c.error()));
      centre = *c;
    }
    report.object_centre_world = centre;

    grasp_query q;
    q.object_cloud_world = object.xyz;
    q.scene_cloud_world = scene->xyz;
    q.object_points_world = target->points_world;
    q.object_centre_world = centre;
    q.cam = frame.cam;
    q.depth = frame.depth;
    auto proposed = proposer.propose(q);
    if (!proposed) return forward_error(std::move(proposed.error()));
    auto canonical = to_canonical(std::span<const grasp_candidate>(*proposed), Proposer::convention);
    if (!canonical) return forward_error(std::move(canonical.error()));
    report.candidates = std::move(*canonical);
    if (report.candidates.empty())
      return make_error(grasp_errc::no_candidates, "the proposer returned no candidate for '" + target->label + "'");

    grasp_filter<Obstacle> f{settings.gripper, settings.filter, obstacle};
    auto filtered = settings.filter.occlusion.policy == occlusion_policy::off
                        ? f.filter(report.candidates, *scene, object)
                        : f.filter(report.candidates, *scene, object, frame.depth, frame.cam);
    if (!filtered) return forward_error(std::move(filtered.error()));
    report.filter = std::move(*filtered);
    auto pick = select_nearest_centre(report.candidates, report.filter, centre, settings.selection);
    if (!pick) {
      error e = std::move(pick.error());
      e.index = target_index;
      return forward_error(std::move(e));
    }
    report.selection = *pick;
    return {};
  }

  /// @brief Stage `assemble`: path + grasp -> validated 6-DoF waypoints.
  [[nodiscard]] result<trajectory> assemble(std::span<const world_step> path,
                                            const std::optional<grasp_candidate>& chosen) const {
    auto t = assemble_trajectory(path, chosen, settings.trajectory);
    if (!t) return t;
    if (auto ok = validate_trajectory(*t, settings.trajectory.start_open); !ok) return forward_error(std::move(ok.error()));
    return t;
  }

  /// @brief Runs every stage but `learn` (see the file doc).
  template <class DepthT>
  [[nodiscard]] pipeline_report run(const rgbd_frame<DepthT>& frame, std::string_view instruction,
                                    pipeline_observer* observer = nullptr) const {
    pipeline_report r;
    r.instruction = std::string(instruction);
    detail::stage_clock clock(observer, r.timings);
    auto fail = [&r](stage s, error e) {
      if (!r.failed_stage) {
        r.failed_stage = s;
        r.failure = std::move(e);
      } else {
        r.other_failures.emplace_back(s, std::move(e));
      }
    };
    if (auto ok = clock.time(stage::validate, [&] { return frame.validate(); }); !ok) {
      fail(stage::validate, ok.error());
      return r;
    }
    if (auto ok = clock.time(stage::perceive, [&] { return perceive_segments(frame, instruction, r.perception); }); !ok) {
      fail(stage::perceive, ok.error());
      return r;
    }
    if (auto ok = clock.time(stage::lift, [&] { return lift_stage(frame, r.perception); }); !ok) {
      fail(stage::lift, ok.error());
      return r;
    }
    auto items = clock.time(stage::retrieve, [&] { return retrieve(instruction); });
    if (!items) {
      fail(stage::retrieve, items.error());
      return r;
    }
    r.knowledge = std::move(*items);

    auto grasp_branch = [&]() -> result<void> {
      return clock.time(stage::grasp, [&] { return grasp(frame, r.perception.objects, r.perception.segments, r.grasp); });
    };
    result<void> grasp_done;
    if (settings.concurrent_branches) {
      auto fut = std::async(std::launch::async, grasp_branch);
      r.plan = clock.time(stage::plan, [&] { return plan(r.perception.objects, instruction, r.knowledge); });
      grasp_done = fut.get();
    } else {
      r.plan = clock.time(stage::plan, [&] { return plan(r.perception.objects, instruction, r.knowledge); });
      grasp_done = grasp_branch();
    }
    // The plan is reported first, then the grasp: the same order in both modes.
    if (!r.plan.path) fail(stage::plan, r.plan.path.error());
    if (!grasp_done) fail(stage::grasp, grasp_done.error());
    if (!r.ok()) return r;

    auto t = clock.time(stage::assemble, [&] { return assemble(r.plan.path->path_world, r.grasp.chosen()); });
    if (!t) {
      fail(stage::assemble, t.error());
      return r;
    }
    r.trajectory_world = std::move(*t);
    return r;
  }

  /// @brief Stage `learn`: judge the finished run, extract items, add them to the bank.
  /// @param observed what was observed when the trajectory ran (e.g. "the block fell off"),
  /// appended to the trajectory text the judge reads.
  [[nodiscard]] result<learn_report> learn(const pipeline_report& r, std::string_view observed = {}) {
    return gvla::learn(episode_of(r, observed), llm, knowledge, settings.learn);
  }

  /// @brief `run`, then `learn` when the run produced a trajectory (a failed run is still
  /// judged and learnt from when perception got as far as a plan attempt).
  template <class DepthT>
  [[nodiscard]] pipeline_report run_and_learn(const rgbd_frame<DepthT>& frame, std::string_view instruction,
                                              pipeline_observer* observer = nullptr, std::string_view observed = {}) {
    pipeline_report r = run(frame, instruction, observer);
    if (r.plan.attempts.empty()) return r;
    std::vector<stage_timing> extra;
    detail::stage_clock clock(observer, extra);
    auto l = clock.time(stage::learn, [&] { return learn(r, observed); });
    r.timings.insert(r.timings.end(), extra.begin(), extra.end());
    if (l)
      r.learned = std::move(*l);
    else if (!r.failed_stage) {
      r.failed_stage = stage::learn;
      r.failure = l.error();
    } else {
      r.other_failures.emplace_back(stage::learn, l.error());
    }
    return r;
  }

  /// @brief The episode text the judge and the extractor read for a report.
  [[nodiscard]] static episode episode_of(const pipeline_report& r, std::string_view observed = {}) {
    episode ep;
    ep.task = r.instruction;
    for (const auto& o : r.perception.objects) {
      ep.scene_summary += "- " + o.label + " (" + std::string(to_string(o.role)) + ")";
      if (!o.points_world.empty()) {
        const Eigen::Vector3d c = o.centre_world();
        char buf[96];
        std::snprintf(buf, sizeof buf, " at (%.3f, %.3f, %.3f) m", c.x(), c.y(), c.z());
        ep.scene_summary += buf;
      }
      ep.scene_summary += "\n";
    }
    if (r.trajectory_world) {
      for (const auto& w : r.trajectory_world->waypoints) {
        char buf[128];
        std::snprintf(buf, sizeof buf, "%s at (%.3f, %.3f, %.3f)%s\n", std::string(to_string(w.kind)).c_str(), w.p_world.x(),
                      w.p_world.y(), w.p_world.z(),
                      w.kind == waypoint_kind::close ? (w.path_step != std::numeric_limits<std::size_t>::max() ? " Grasp / Close Gripper" : " Close Gripper")
                      : w.kind == waypoint_kind::open ? " Open Gripper"
                                                      : "");
        ep.trajectory += buf;
      }
    } else if (r.failure) {
      ep.trajectory = "The pipeline failed at stage " + std::string(to_string(*r.failed_stage)) + ": " + r.failure->what() + "\n";
    }
    if (!observed.empty()) ep.trajectory += "Observed: " + std::string(observed) + "\n";
    return ep;
  }

 private:
  [[nodiscard]] result<workspace> workspace_for(std::span<const scene_object> objects) const {
    if (settings.workspace_world) return *settings.workspace_world;
    std::vector<Eigen::Vector3d> pts;
    for (const auto& o : objects) pts.insert(pts.end(), o.points_world.begin(), o.points_world.end());
    if (pts.empty()) return make_error(pipeline_errc::no_target, "no object points to derive a workspace from");
    auto ws = workspace::bounding(pts, settings.auto_workspace_margin_m);
    if (!ws) return ws;
    Eigen::Vector3d hi = ws->max();
    hi.z() += settings.auto_workspace_height_m;
    return workspace::create(ws->min(), hi);
  }

  template <class DepthT>
  [[nodiscard]] result<void> perceive_segments(const rgbd_frame<DepthT>& frame, std::string_view instruction,
                                               perception_report& out) const {
    if (frame.rgb.empty()) return make_error(core_errc::empty_input, "the segmenter needs the RGB image");
    if constexpr (interactive_segmenter<Segmenter> && !detail::is_no_refiner<Refiner>::value) {
      auto outs = segment_and_refine(segmenter, refiner, frame.rgb, instruction, settings.refine);
      if (!outs) return forward_error(std::move(outs.error()));
      for (auto& o : *outs) out.segments.push_back(o.final_segment);
      out.refinement = std::move(*outs);
    } else {
      auto segs = segment_checked(segmenter, frame.rgb, instruction);
      if (!segs) return forward_error(std::move(segs.error()));
      out.segments = std::move(*segs);
    }
    return {};
  }

  template <class DepthT>
  [[nodiscard]] result<void> lift_stage(const rgbd_frame<DepthT>& frame, perception_report& out) const {
    auto lifted = lift_segments(frame.depth, frame.cam, out.segments, settings.lift);
    if (!lifted) return forward_error(std::move(lifted.error()));
    out.objects = std::move(lifted->objects);
    out.drops = std::move(lifted->drops);
    for (const auto& o : out.objects)
      if (o.role == object_role::target) return {};
    return make_error(pipeline_errc::no_target, "no segmented object has the target role");
  }
};

}  // namespace gvla
