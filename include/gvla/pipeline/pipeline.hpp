// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `pipeline<Segmenter, Llm, Proposer, Retriever, Refiner, Obstacle>`: validate ->
/// perceive -> lift -> retrieve -> (plan || grasp) -> assemble [-> learn] on one RGB-D
/// frame and an instruction.
///
/// The pipeline only composes: each stage is a free function of its area that takes its
/// inputs explicitly and returns `stage_result<its report>` (core/stage.hpp):
///
/// | stage      | function (header)                                   | steps that can fail |
/// |------------|-----------------------------------------------------|---------------------|
/// | `validate` | `rgbd_view::validate`, `pipeline_settings::validate` | `frame`, `settings` |
/// | `perceive` | `perceive_stage` (perception/perceive_stage.hpp), or `locate_stage` (perception/locate_stage.hpp) for a `point_front_end` | `input`, `segment`, `refine`; `settings`, `locate`, `predict` |
/// | `lift`     | `scene_cloud::create`, `lift_stage` (perception/lift_stage.hpp) | `scene`, `settings`, `lift`, `cloud`, `target` |
/// | `retrieve` | `retrieve_stage` (knowledge/retrieve_stage.hpp)     | `retrieve` |
/// | `plan`     | `plan_stage` (planning/plan_stage.hpp)              | `settings`, `workspace`, `prompt`, `complete`, `attempts` |
/// | `grasp`    | `grasp_stage` (grasp/grasp_stage.hpp)               | `settings`, `object`, `propose`, `convert`, `filter`, `select` |
/// | `assemble` | plan-grasp check, `assemble_stage` (trajectory/assemble_stage.hpp) | `consistency`, `assemble`, `validate` |
/// | `learn`    | `learn_stage` (knowledge/learn.hpp), `run_and_learn` only | `judge`, `extract`, `add` |
///
/// The frame's depth is back-projected once per run at the grasp filter's stride
/// (`scene_cloud`, world frame, `settings.grasp.scene_stride`): the grasp stage filters
/// against its points as they are, and the lift stage back-projects each object's mask
/// pixels with its camera and depth range (`banded_mask_cloud`), so
/// the plan and grasp branches share only the lifted objects and can run concurrently
/// (`settings.concurrent_branches`); both are deterministic, so the result is the same.
///
/// Before assembling, the path point just before the first `Grasp` (world frame) is
/// compared with the chosen grasp's TCP (`settings.plan_grasp`, default limit 5 cm): a
/// larger gap is a warning in `pipeline_report::warnings` (policy `warn`, the default),
/// a second plan with the grasp's position in the task text (`replan`: the observer sees
/// a second `plan` stage; `pipeline_report::plan_grasp` keeps both plans and checks), or
/// a failure of `assemble` at step `consistency` with `pipeline_errc::plan_grasp_mismatch`
/// (`fail`).
///
/// Thread-safety: `run` is const. One pipeline per thread is always safe; a pipeline
/// shared by threads is safe when its backends' const members are (the shipped defaults
/// are). `run_and_learn` and `learn` add to the knowledge bank and are not const.
/// The observer is called from one thread at a time (the pipeline serialises the calls).
///
/// Memory kept between runs: the frame's scene cloud (16 bytes a point at the filter's
/// stride: 3.7 MB at 1280 x 720) and the filter's window of it, in `scratch`, which the next
/// run reuses instead of allocating them again (`pipeline_scratch`; `scratch.release()`
/// frees them).

#include "gvla/core/config.hpp"
#include "gvla/core/rgbd_view.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/grasp/concepts.hpp"
#include "gvla/grasp/grasp_stage.hpp"
#include "gvla/knowledge/concepts.hpp"
#include "gvla/knowledge/learn.hpp"
#include "gvla/knowledge/retrieve_stage.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/lift_stage.hpp"
#include "gvla/perception/locate_stage.hpp"
#include "gvla/perception/perceive_stage.hpp"
#include "gvla/pipeline/report.hpp"
#include "gvla/pipeline/settings.hpp"
#include "gvla/planning/plan_stage.hpp"
#include "gvla/trajectory/assemble_stage.hpp"

#include <Eigen/Geometry>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#if GVLA_HEADER_BODIES
#include <future>
#endif
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief The buffers a pipeline keeps from one run for the next: the frame's scene cloud
/// (3.7 MB at 1280 x 720, the filter's stride 2), rebuilt in place by the next run
/// (`scene_cloud::recreate`), and the collision filter's window of it, so a control loop
/// does not allocate and first-touch them again on every frame. That matters where page
/// faults are dear: on a virtual machine measured at 8.6 us a fault, glibc's default
/// allocator handed the freed heap back to the system after each run, and faulting these
/// back in cost three times the rest of the run.
///
/// Thread-safety: a run takes the kept buffers (or, while another run holds them, makes its
/// own) and gives them back when it ends; the calls are serialised by a mutex. A copy or
/// move of a pipeline starts with nothing kept. `release()` frees what is kept;
/// `kept_bytes()` says how much that is.
class pipeline_scratch {
 public:
  /// @brief What one run uses.
  struct buffers {
    scene_cloud scene;                     ///< the frame's scene cloud
    std::vector<Eigen::Vector3f> window;   ///< the filter's window of it
  };

  pipeline_scratch() = default;
  pipeline_scratch(const pipeline_scratch&) noexcept {}
  pipeline_scratch& operator=(const pipeline_scratch&) noexcept { return *this; }
  ~pipeline_scratch() = default;

  /// @brief The kept buffers (empty ones when none are kept, or another run holds them).
  [[nodiscard]] buffers take() {
    std::scoped_lock lock(mutex_);
    return std::exchange(kept_, buffers{});
  }
  /// @brief Keeps `b` for the next run (replacing what is kept).
  void give(buffers&& b) {
    std::scoped_lock lock(mutex_);
    kept_ = std::move(b);
  }
  /// @brief Frees what is kept.
  void release() { (void)take(); }
  /// @brief The bytes kept (the storage capacity of the buffers).
  [[nodiscard]] std::size_t kept_bytes() const {
    std::scoped_lock lock(mutex_);
    return kept_.scene.storage_bytes() + kept_.window.capacity() * sizeof(Eigen::Vector3f);
  }

 private:
  mutable std::mutex mutex_;
  buffers kept_;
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
    std::scoped_lock lock(mutex_);
    timings_.push_back({s, sec});
    if (obs_) obs_->on_stage_finish(s, sec, out.failure ? &out.failure->error : nullptr);
    return out;
  }

 private:
  pipeline_observer* obs_;
  std::vector<stage_timing>& timings_;
  std::mutex mutex_;
};

/// @brief Runs `other` on a new thread and `here` on this one, and returns when both have
/// finished (an exception of `other` is rethrown here, after `here` finished).
GVLA_INLINE void run_concurrently(const std::function<void()>& other, const std::function<void()>& here)
#if GVLA_HEADER_BODIES
{
  auto fut = std::async(std::launch::async, other);
  here();
  fut.get();
}
#else
;
#endif

/// @brief The world point of `path` just before its first `Grasp` action (where the
/// assembled trajectory puts the grasp pose), or nothing when the path does not grasp.
[[nodiscard]] GVLA_INLINE std::optional<Eigen::Vector3d> path_grasp_point(std::span<const world_step> path)
#if GVLA_HEADER_BODIES
{
  std::optional<Eigen::Vector3d> last;
  for (const auto& s : path) {
    if (s.is_point()) last = s.p_world;
    else if (s.action == gripper_action::grasp) return last;
  }
  return std::nullopt;
}
#else
;
#endif

/// @brief The text of a plan-grasp mismatch: both points (world, metres), the distance and the limit.
[[nodiscard]] GVLA_INLINE std::string describe_mismatch(const plan_grasp_check& c, const plan_grasp_settings& s)
#if GVLA_HEADER_BODIES
{
  char buf[256];
  const int n = std::snprintf(buf, sizeof buf,
                              "plan-grasp mismatch (plan %zu): the path grasps at (%.3f, %.3f, %.3f), %.3f m from the "
                              "chosen grasp's TCP at (%.3f, %.3f, %.3f) (limit %.3f m)",
                              c.plan_attempt, c.path_grasp_world.x(), c.path_grasp_world.y(), c.path_grasp_world.z(),
                              c.distance_m, c.grasp_tcp_world.x(), c.grasp_tcp_world.y(), c.grasp_tcp_world.z(),
                              s.max_distance_m);
  return n > 0 && static_cast<std::size_t>(n) < sizeof buf ? std::string(buf) : std::string("plan-grasp mismatch");
}
#else
;
#endif

/// @brief The warning for object points outside the planner's workspace
/// (`plan_report::outside_workspace`): how many, and the first, in unit coordinates.
[[nodiscard]] GVLA_INLINE std::string describe_outside_workspace(std::span<const std::string> outside)
#if GVLA_HEADER_BODIES
{
  return "workspace: " + std::to_string(outside.size()) + " object point" + (outside.size() == 1 ? "" : "s") +
         " outside it, so the planner saw coordinates outside [0, 1] (the first: " + outside.front() +
         "); check the workspace box (metres, world frame)";
}
#else
;
#endif

/// @brief The warning for a target whose points span more than `limit_m` (the diagonal of
/// their box; `pipeline_settings::target_extent_warn_m`), or nothing.
[[nodiscard]] GVLA_INLINE std::optional<std::string> describe_wide_target(const lift_report& lifted, double limit_m)
#if GVLA_HEADER_BODIES
{
  if (!lifted.target || *lifted.target >= lifted.clouds_world.size() || !std::isfinite(limit_m)) return std::nullopt;
  const point_cloud& c = lifted.clouds_world[*lifted.target];
  if (c.empty()) return std::nullopt;
  Eigen::AlignedBox3f box;
  for (const Eigen::Vector3f& p : c.xyz) box.extend(p);
  const double extent = static_cast<double>(box.diagonal().norm());
  if (!(extent > limit_m)) return std::nullopt;
  char buf[96];
  const int n = std::snprintf(buf, sizeof buf, "%.2f m (more than %.2f m)", extent, limit_m);
  return "lift: the target '" + lifted.objects[*lifted.target].label + "' spans " +
         (n > 0 && static_cast<std::size_t>(n) < sizeof buf ? std::string(buf) : std::string("too far")) +
         ": its mask likely holds the supporting surface or the background (a click on the table?)";
}
#else
;
#endif

/// @brief The task text of a replan: the instruction, then where the gripper will grasp
/// (the chosen grasp's TCP in the planner's normalised coordinates) and where the first
/// path grasped, asking for the `Grasp` point at the former.
[[nodiscard]] GVLA_INLINE std::string replan_instruction(std::string_view instruction, const plan_grasp_check& c,
                                                    std::span<const scene_object> objects,
                                                    const plan_stage_settings& plan)
#if GVLA_HEADER_BODIES
{
  std::string out(instruction);
  auto ws = plan_workspace(objects, plan);
  if (!ws) return out;  // not reached: the first plan had this workspace
  const Eigen::Vector3d g = ws->to_unit(c.grasp_tcp_world);
  const Eigen::Vector3d p = ws->to_unit(c.path_grasp_world);
  char buf[320];
  const int n = std::snprintf(buf, sizeof buf,
                              " The gripper will grasp the target at (%.3f, %.3f, %.3f); a previous path grasped at "
                              "(%.3f, %.3f, %.3f), which is not on the target. Put the point just before "
                              "<action>Grasp</action> at (%.3f, %.3f, %.3f).",
                              g.x(), g.y(), g.z(), p.x(), p.y(), p.z(), g.x(), g.y(), g.z());
  if (n > 0 && static_cast<std::size_t>(n) < sizeof buf) out += buf;
  return out;
}
#else
;
#endif

/// @brief The episode the judge and the extractor read for a report: the instruction, the
/// objects (`describe_objects`) and the trajectory (`describe_trajectory`) or the failure.
[[nodiscard]] GVLA_INLINE episode_summary episode_of(const pipeline_report& r, std::string_view observed = {})
#if GVLA_HEADER_BODIES
{
  episode_summary ep;
  ep.task = r.instruction;
  ep.scene_summary = describe_objects(r.lifted.objects);
  if (r.trajectory_world)
    ep.trajectory = describe_trajectory(*r.trajectory_world);
  else if (r.failure)
    ep.trajectory = "The pipeline failed at stage " + std::string(to_string(*r.failed_stage)) + ": " +
                    r.failure->error.what() + "\n";
  if (!observed.empty()) ep.trajectory += "Observed: " + std::string(observed) + "\n";
  return ep;
}
#else
;
#endif

}  // namespace detail

/// @brief The generic pipeline (see the file doc).
/// @tparam Segmenter a `segmenter` (your VLM + SAM, or `color_segmenter`), or a
///   `point_front_end<Locator, Predictor>` (a VLM answering points + a mask predictor, the
///   paper's front end; settings in `settings.locate`; always refinable with clicks)
/// @tparam Llm an `llm_backend` (e.g. `openai_chat_client`, `template_llm`)
/// @tparam Proposer a `grasp_proposer`; `antipodal_proposer` by default (your M2T2 client)
/// @tparam Retriever a `knowledge_retriever`; `no_knowledge` (knowledge off) by default
/// @tparam Refiner a `point_refiner` for an `interactive_segmenter`; `no_refiner` by default.
///   A refiner with a plain segmenter is a compile error.
/// @tparam Obstacle a `grasp_obstacle_check` (e.g. FCL obstacles); `no_obstacle_check` by default
///
/// Backends are public members, configured by assignment:
/// @code
///   gvla::pipeline<my_segmenter, my_llm> p;          // antipodal grasps, no knowledge, no refiner
///   p.settings.plan.workspace_world = my_workspace;
///   auto report = p.run(frame, "pick up the green block and put it on the red mat");
///   if (!report.ok()) std::puts(report.failure->what().c_str());
/// @endcode
template <class Segmenter, class Llm, class Proposer = antipodal_proposer, class Retriever = no_knowledge,
          class Refiner = no_refiner, class Obstacle = no_obstacle_check>
class pipeline {
  static_assert(segmenter<Segmenter> || is_point_front_end_v<Segmenter>,
                "Segmenter must model gvla::segmenter: segment(image_view<rgb8>, std::string_view) -> "
                "result<std::vector<object_mask>>, or be a gvla::point_front_end<Locator, Predictor>");
  static_assert(llm_backend<Llm>,
                "Llm must model gvla::llm_backend: complete(std::span<const chat_message>, const "
                "completion_options&) -> result<completion>");
  static_assert(grasp_proposer<Proposer>,
                "Proposer must model gvla::grasp_proposer: a static convention and propose(const grasp_query&) -> "
                "result<std::vector<grasp_candidate>>");
  static_assert(knowledge_retriever<Retriever>,
                "Retriever must model gvla::knowledge_retriever (use gvla::no_knowledge to turn knowledge off)");
  static_assert(point_refiner<Refiner>,
                "Refiner must model gvla::point_refiner (use gvla::no_refiner to turn refinement off)");
  static_assert(is_point_front_end_v<Segmenter> || refiner_fits_segmenter_v<Segmenter, Refiner>,
                "gvla::pipeline: a point refiner needs an interactive segmenter (one with resegment(rgb, query, "
                "clicks, previous_mask)); use gvla::no_refiner with a plain segmenter");
  static_assert(grasp_obstacle_check<Obstacle>, "Obstacle must model gvla::grasp_obstacle_check");

 public:
  Segmenter segmenter{};
  Llm llm{};
  Proposer proposer{};
  Retriever knowledge{};
  Refiner refiner{};
  Obstacle obstacle{};
  pipeline_settings settings{};
  /// The buffers kept between runs (see `pipeline_scratch`): `run` is const and reuses them.
  mutable pipeline_scratch scratch{};

  /// @brief Runs every stage but `learn` (see the file doc).
  template <class DepthT>
  [[nodiscard]] pipeline_report run(const rgbd_view<DepthT>& frame, std::string_view instruction,
                                    pipeline_observer* observer = nullptr) const {
    pipeline_report r;
    r.instruction = std::string(instruction);
    detail::stage_clock clock(observer, r.timings);
    auto checked = clock.time(stage::validate, [&] {
      stage_result<bool> v;
      if (auto ok = frame.validate(); !ok) return std::move(v.fail("frame", std::move(ok.error())));
      if (auto ok = settings.validate(); !ok) return std::move(v.fail("settings", std::move(ok.error())));
      return v;
    });
    if (!checked) return failed(std::move(r), stage::validate, std::move(*checked.failure));

    auto perceived = clock.time(stage::perceive, [&] {
      if constexpr (is_point_front_end_v<Segmenter>)
        return locate_stage(segmenter, refiner, frame, instruction, settings.locate, settings.refine);
      else
        return perceive_stage(segmenter, refiner, frame.rgb, instruction, settings.refine);
    });
    r.perception = std::move(perceived.report);
    for (const std::string& w : r.perception.warnings) r.warnings.push_back("perceive: " + w);
    if (!perceived) return failed(std::move(r), stage::perceive, std::move(*perceived.failure));

    // The scene kept from the last run, rebuilt in its storage and kept again when this run
    // ends (the report holds no reference into it).
    struct scratch_lease {
      pipeline_scratch& from;
      pipeline_scratch::buffers kept;
      ~scratch_lease() { from.give(std::move(kept)); }
    } lease{scratch, scratch.take()};
    const scene_cloud* scene = &lease.kept.scene;
    auto lifted = clock.time(stage::lift, [&] {
      if (auto s = lease.kept.scene.recreate(frame.depth, frame.cam, settings.scene, settings.grasp.scene_stride); !s)
        return std::move(stage_result<lift_report>{}.fail("scene", std::move(s.error())));
      return lift_stage(frame.depth, frame.cam, *scene, r.perception.segments, settings.lift, settings.depth_band);
    });
    r.lifted = std::move(lifted.report);
    if (!lifted) return failed(std::move(r), stage::lift, std::move(*lifted.failure));
    if (auto w = detail::describe_wide_target(r.lifted, settings.target_extent_warn_m)) r.warnings.push_back(std::move(*w));

    auto known = clock.time(stage::retrieve, [&] { return retrieve_stage(knowledge, instruction, settings.knowledge); });
    r.knowledge = std::move(known.report);
    if (!known) return failed(std::move(r), stage::retrieve, std::move(*known.failure));

    const std::size_t t = *r.lifted.target;
    const grasp_target target{r.lifted.objects[t].label, t, r.lifted.objects[t].points_world,
                              r.lifted.clouds_world[t].xyz, r.lifted.clouds_world[t].pixel_index,
                              t < r.perception.segments.size() ? r.perception.segments[t].mask.view()
                                                               : image_view<std::uint8_t>{}};
    auto plan_branch = [&] {
      return clock.time(stage::plan, [&] {
        return plan_stage(llm, r.lifted.objects, instruction, r.knowledge.block, settings.plan);
      });
    };
    auto grasp_branch = [&] {
      return clock.time(stage::grasp, [&] {
        return grasp_stage(proposer, obstacle, *scene, target, frame.depth, frame.cam, settings.grasp, &lease.kept.window);
      });
    };
    stage_result<plan_report> planned;
    stage_result<grasp_report> grasped;
    if (settings.concurrent_branches) {
      detail::run_concurrently([&] { grasped = grasp_branch(); }, [&] { planned = plan_branch(); });
    } else {
      planned = plan_branch();
      grasped = grasp_branch();
    }
    r.plan = std::move(planned.report);
    r.grasp = std::move(grasped.report);
    if (!r.plan.outside_workspace.empty()) r.warnings.push_back(detail::describe_outside_workspace(r.plan.outside_workspace));
    // The plan is reported first, then the grasp: the same order in both modes.
    if (!planned) r.record_failure(stage::plan, std::move(*planned.failure));
    if (!grasped) r.record_failure(stage::grasp, std::move(*grasped.failure));
    if (!r.ok()) return r;

    // Plan-grasp consistency (settings.plan_grasp): the path's Grasp point against the chosen grasp.
    const std::optional<grasp_candidate> chosen = r.grasp.chosen();
    const auto check = [&](std::size_t attempt) -> std::optional<plan_grasp_check> {
      const auto p = path_grasp_point(r.plan.path->path_world);
      if (!p || !chosen) return std::nullopt;
      plan_grasp_check c;
      c.plan_attempt = attempt;
      c.path_grasp_world = *p;
      c.grasp_tcp_world = chosen->tcp_world();
      c.distance_m = (c.path_grasp_world - c.grasp_tcp_world).norm();
      c.within = c.distance_m <= settings.plan_grasp.max_distance_m;
      r.plan_grasp.checks.push_back(c);
      return c;
    };
    if (auto first = check(1); first && !first->within && settings.plan_grasp.policy == plan_grasp_policy::replan) {
      const std::string again = replan_instruction(instruction, *first, r.lifted.objects, settings.plan);
      auto replanned = clock.time(stage::plan, [&] {
        return plan_stage(llm, r.lifted.objects, again, r.knowledge.block, settings.plan);
      });
      r.plan_grasp.replanned = true;
      if (replanned) {
        r.plan_grasp.first_plan = std::move(r.plan);
        r.plan = std::move(replanned.report);
        check(2);
      } else {
        r.plan_grasp.replan_error = replanned.failure->error;
        r.warnings.push_back("plan-grasp consistency: the replan gave no path (" + replanned.failure->what() +
                             "); the first path is kept");
      }
    }
    if (!r.plan_grasp.consistent()) {
      const plan_grasp_check& last = r.plan_grasp.checks.back();
      if (settings.plan_grasp.policy != plan_grasp_policy::fail) r.warnings.push_back(describe_mismatch(last, settings.plan_grasp));
    }

    auto assembled = clock.time(stage::assemble, [&] {
      if (!r.plan_grasp.consistent() && settings.plan_grasp.policy == plan_grasp_policy::fail)
        return std::move(stage_result<trajectory>{}.fail(
            "consistency", error{make_error_code(pipeline_errc::plan_grasp_mismatch),
                                 describe_mismatch(r.plan_grasp.checks.back(), settings.plan_grasp)}));
      return assemble_stage(r.plan.path->path_world, chosen, settings.trajectory);
    });
    if (!assembled) return failed(std::move(r), stage::assemble, std::move(*assembled.failure));
    r.trajectory_world = std::move(assembled.report);
    return r;
  }

  /// @brief The world point of `path` just before its first `Grasp` action (where the
  /// assembled trajectory puts the grasp pose), or nothing when the path does not grasp.
  [[nodiscard]] static std::optional<Eigen::Vector3d> path_grasp_point(std::span<const world_step> path) {
    return detail::path_grasp_point(path);
  }

  /// @brief The text of a plan-grasp mismatch: both points (world, metres), the distance and the limit.
  [[nodiscard]] static std::string describe_mismatch(const plan_grasp_check& c, const plan_grasp_settings& s) {
    return detail::describe_mismatch(c, s);
  }

  /// @brief The task text of a replan: the instruction, then where the gripper will grasp
  /// (the chosen grasp's TCP in the planner's normalised coordinates) and where the first
  /// path grasped, asking for the `Grasp` point at the former.
  [[nodiscard]] static std::string replan_instruction(std::string_view instruction, const plan_grasp_check& c,
                                                      std::span<const scene_object> objects,
                                                      const plan_stage_settings& plan) {
    return detail::replan_instruction(instruction, c, objects, plan);
  }

  /// @brief Stage `learn`: judge the finished run, extract items, add them to the bank.
  /// @param observed what was observed when the trajectory ran (e.g. "the block fell off"),
  /// appended to the trajectory text the judge reads.
  [[nodiscard]] stage_result<learn_report> learn(const pipeline_report& r, std::string_view observed = {}) {
    return learn_stage(episode_of(r, observed), llm, knowledge, settings.learn);
  }

  /// @brief `run`, then `learn` when planning got as far as an attempt (a failed run is
  /// judged and learnt from too).
  template <class DepthT>
  [[nodiscard]] pipeline_report run_and_learn(const rgbd_view<DepthT>& frame, std::string_view instruction,
                                              pipeline_observer* observer = nullptr, std::string_view observed = {}) {
    pipeline_report r = run(frame, instruction, observer);
    if (r.plan.attempts.empty()) return r;
    std::vector<stage_timing> extra;
    detail::stage_clock clock(observer, extra);
    auto l = clock.time(stage::learn, [&] { return learn(r, observed); });
    r.timings.insert(r.timings.end(), extra.begin(), extra.end());
    if (l) r.learned = std::move(l.report);
    else r.record_failure(stage::learn, std::move(*l.failure));
    return r;
  }

  /// @brief The episode the judge and the extractor read for a report: the instruction, the
  /// objects (`describe_objects`) and the trajectory (`describe_trajectory`) or the failure.
  [[nodiscard]] static episode_summary episode_of(const pipeline_report& r, std::string_view observed = {}) {
    return detail::episode_of(r, observed);
  }

 private:
  [[nodiscard]] static pipeline_report failed(pipeline_report r, stage s, stage_failure f) {
    r.record_failure(s, std::move(f));
    return r;
  }
};

#if GVLA_INSTANTIATE
// The grasp stage with the default proposer and obstacle check: gvla::compiled carries these
// two (gvla/core/config.hpp).
GVLA_EXTERN_TEMPLATE stage_result<grasp_report> grasp_stage<antipodal_proposer, no_obstacle_check, float>(
    const antipodal_proposer&, const no_obstacle_check&, const scene_cloud&, const grasp_target&, const depth_view<float>&,
    const camera&, const grasp_stage_settings&, std::vector<Eigen::Vector3f>*);
GVLA_EXTERN_TEMPLATE stage_result<grasp_report> grasp_stage<antipodal_proposer, no_obstacle_check, std::uint16_t>(
    const antipodal_proposer&, const no_obstacle_check&, const scene_cloud&, const grasp_target&,
    const depth_view<std::uint16_t>&, const camera&, const grasp_stage_settings&, std::vector<Eigen::Vector3f>*);
#endif

}  // namespace gvla
