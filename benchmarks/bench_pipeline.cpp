// SPDX-License-Identifier: Apache-2.0
// P1: the whole pipeline (`pipeline<...>::run`) on a synthetic 1280x720 scene, single
// thread, with backends that return precomputed answers, so what is measured is the
// library:
//  - segmenter: the scene's label image as one mask per object (a copy per call);
//  - LLM: the template planner's answer to the first prompt, then that answer again;
//  - proposer: a fixed list of canonical candidates around the target (a copy per call).
// Scaling: 1 / 10 / 50 objects x 100 / 1,000 / 10,000 candidates.
//
// Per run, in milliseconds of thread CPU time (the machine is shared: wall time would
// measure the neighbours): `run_ms` the whole `run()`; `backends_ms` the time spent inside
// the three backends' calls during that `run()` (each backend clocks its own calls);
// `overhead_ms` = run - backends (the library). Per stage (`<stage>_ms`, the report's wall
// timings; `grasp` still includes the proposer's copy) and per kernel of the grasp stage,
// timed alone on the same inputs once the run's report is released (so they start from
// the same allocator state as the stage does): `k_scene_backproject_ms` (the scene at
// stride 2, world frame), `k_mask_backproject_ms` (the target's mask at stride 1),
// `k_filter_ms` (the candidates' image window of the scene and the collision filter, grid
// build included). Use --benchmark_repetitions and the medians.
//
// The backends are clocked inside the run, not called again after it: a second call made
// while the report still holds its masks needs fresh pages, and on a virtual machine
// whose page faults are slow (several microseconds each) that copy cost more than the
// whole run, which made the overhead come out negative. `faults_per_run` counts the minor
// page faults of `run()` (Linux): near zero once the allocator keeps the memory a run frees
// for the next one; with glibc's defaults it hands the top of the heap back to the system
// after each run, and each run faults its buffers in again (see the README, "Performance").
// `kept_MB`: what the pipeline keeps between runs (`pipeline::scratch`).
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/pipeline/pipeline.hpp"

#include "gvla/backends/template_llm.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <benchmark/benchmark.h>

#include <cmath>
#include <ctime>
#if defined(__linux__)
#include <sys/resource.h>
#endif
#include <map>
#include <optional>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace {

double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Minor page faults of this thread so far (0 where the count is not available).
double minor_faults() {
#if defined(__linux__)
  rusage u{};
  if (getrusage(RUSAGE_THREAD, &u) == 0) return static_cast<double>(u.ru_minflt);
#endif
  return 0;
}

// n boxes on a grid centred in view; object 0 (the target) in the middle row.
gvla::sim::scene_config scene_config_for(int n) {
  gvla::sim::scene_config c;
  c.width = 1280;
  c.height = 720;
  c.seed = 42;
  const int cols = n <= 1 ? 1 : n <= 10 ? 5 : 10;
  const int rows = (n + cols - 1) / cols;
  const double pitch = n <= 10 ? 0.12 : 0.075;
  const double size = n <= 10 ? 0.06 : 0.045;
  std::mt19937 rng{7};
  std::uniform_real_distribution<double> jitter(-0.1, 0.1), yaw(-1.5, 1.5);
  for (int i = 0; i < n; ++i) {
    const int r = i / cols, k = i % cols;
    gvla::sim::object_spec o;
    o.label = "object " + std::to_string(i);
    o.shape = gvla::sim::shape_kind::box;
    o.size = Eigen::Vector3d(size * (1.0 + jitter(rng)), size * (1.0 + jitter(rng)), 1.5 * size * (1.0 + jitter(rng)));
    o.xy = Eigen::Vector2d((k - 0.5 * (cols - 1)) * pitch, (r - 0.5 * (rows - 1)) * pitch);
    o.yaw = yaw(rng);
    o.colour = gvla::rgb8{static_cast<std::uint8_t>(40 + (i * 37) % 200), static_cast<std::uint8_t>(60 + (i * 53) % 180),
                          static_cast<std::uint8_t>(80 + (i * 71) % 160)};
    c.objects.push_back(o);
  }
  return c;
}

// The segmenter backend: one mask per object from the label image, computed once.
struct label_mask_segmenter {
  std::vector<gvla::object_mask> segments;
  mutable double spent_s = 0;  // thread CPU seconds inside this backend's calls
  [[nodiscard]] gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8>, std::string_view) const {
    const double t0 = cpu_now();
    gvla::result<std::vector<gvla::object_mask>> out = segments;
    spent_s += cpu_now() - t0;
    return out;
  }
};

// The LLM backend: the template planner's first answer, then the same answer again.
struct fixed_answer_llm {
  gvla::template_llm inner{};
  mutable std::optional<gvla::completion> answer{};
  mutable double spent_s = 0;
  [[nodiscard]] gvla::result<gvla::completion> complete(std::span<const gvla::chat_message> msgs,
                                                        const gvla::completion_options& opt) const {
    const double t0 = cpu_now();
    if (!answer) {
      auto a = inner.complete(msgs, opt);
      if (!a) return a;
      answer = std::move(*a);
    }
    gvla::result<gvla::completion> out = *answer;
    spent_s += cpu_now() - t0;
    return out;
  }
};

// The proposer backend: precomputed canonical candidates.
struct fixed_proposer {
  static constexpr gvla::grasp_convention convention = gvla::grasp_convention::canonical;
  std::vector<gvla::grasp_candidate> candidates;
  mutable double spent_s = 0;
  [[nodiscard]] gvla::result<std::vector<gvla::grasp_candidate>> propose(const gvla::grasp_query&) const {
    const double t0 = cpu_now();
    gvla::result<std::vector<gvla::grasp_candidate>> out = candidates;
    spent_s += cpu_now() - t0;
    return out;
  }
};

using p1_pipeline = gvla::pipeline<label_mask_segmenter, fixed_answer_llm, fixed_proposer>;

struct p1_case {
  gvla::sim::scene scene;
  std::vector<gvla::object_mask> segments;
  std::vector<gvla::grasp_candidate> candidates;
};

// Candidates as a GraspNet-like proposer would place them: TCPs at target surface points
// jittered by N(0, 0.01^2), approach from above, random closing axis, width U(0.01, 0.08).
std::vector<gvla::grasp_candidate> candidates_for(const gvla::sim::scene& s, std::size_t n) {
  std::vector<Eigen::Vector3f> pts;
  for (int v = 0; v < s.depth.height(); v += 2)
    for (int u = 0; u < s.depth.width(); u += 2) {
      const float z = s.depth(u, v);
      if (s.labels(u, v) != 1 || !(z > 0.0f)) continue;
      pts.push_back((s.cam.T_world_camera * s.cam.intrinsics.unproject({double(u), double(v)}, z)).cast<float>());
    }
  std::mt19937 rng{11};
  std::normal_distribution<double> jitter(0.0, 0.01), n01(0.0, 1.0);
  std::uniform_real_distribution<double> uw(0.01, 0.08), ua(0.0, 6.283185307179586);
  std::uniform_int_distribution<std::size_t> pick(0, pts.size() - 1);
  std::vector<gvla::grasp_candidate> out;
  while (out.size() < n) {
    Eigen::Vector3d approach(n01(rng), n01(rng), n01(rng));
    if (approach.norm() < 1e-9) continue;
    approach.normalize();
    approach.z() = -std::abs(approach.z()) - 0.5;
    approach.normalize();
    const Eigen::Vector3d closing = Eigen::AngleAxisd(ua(rng), approach) * approach.unitOrthogonal();
    gvla::grasp_candidate g;
    g.T_world_grasp.linear().col(0) = closing;
    g.T_world_grasp.linear().col(1) = approach.cross(closing);
    g.T_world_grasp.linear().col(2) = approach;
    g.T_world_grasp.translation() =
        pts[pick(rng)].cast<double>() + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
    g.width_m = uw(rng);
    g.score = 0.5;
    out.push_back(g);
  }
  return out;
}

const p1_case& case_for(int objects, std::size_t candidates) {
  static std::map<std::pair<int, std::size_t>, p1_case> cache;  // benchmark-local data cache
  auto it = cache.find({objects, candidates});
  if (it != cache.end()) return it->second;
  p1_case c{gvla::sim::render(scene_config_for(objects)), {}, {}};
  for (int i = 0; i < objects; ++i) {
    gvla::object_mask s;
    s.label = c.scene.config.objects[static_cast<std::size_t>(i)].label;
    s.role = i == 0 ? gvla::object_role::target : gvla::object_role::other;
    s.mask = gvla::image<std::uint8_t>(c.scene.labels.width(), c.scene.labels.height(), 0);
    for (int v = 0; v < c.scene.labels.height(); ++v)
      for (int u = 0; u < c.scene.labels.width(); ++u)
        if (c.scene.labels(u, v) == i + 1) s.mask(u, v) = 255;
    c.segments.push_back(std::move(s));
  }
  c.candidates = candidates_for(c.scene, candidates);
  return cache.emplace(std::make_pair(objects, candidates), std::move(c)).first->second;
}

// Args: objects, candidates. DepthT: float metres (the scene's), or uint16 millimetres as
// real frames come (a 16-bit PNG; the same depths rounded to 1 mm).
template <class DepthT>
void P1_run(benchmark::State& state) {
  const int objects = static_cast<int>(state.range(0));
  const auto ncand = static_cast<std::size_t>(state.range(1));
  const p1_case& c = case_for(objects, ncand);
  const gvla::rgbd_view<DepthT> frame = [&] {
    if constexpr (std::is_same_v<DepthT, float>) return gvla::rgbd_view<float>{c.scene.rgb.view(), c.scene.depth_view_m(), c.scene.cam};
    else return gvla::rgbd_view<std::uint16_t>{c.scene.rgb.view(), c.scene.depth_view_mm(), c.scene.cam};
  }();
  const std::string task = "pick up the object 0";
  p1_pipeline p;
  p.segmenter.segments = c.segments;
  p.proposer.candidates = c.candidates;
  p.settings.plan.workspace_world = c.scene.suggested_workspace();
  {
    const auto warm = p.run(frame, task);  // fills the LLM's answer
    if (!warm.ok()) {
      state.SkipWithError(("pipeline failed: " + (warm.failure ? warm.failure->what() : std::string("?"))).c_str());
      return;
    }
  }
  std::map<gvla::stage, double> stage_s;
  double run_s = 0, backend_s = 0, k_scene = 0, k_mask = 0, k_filter = 0, faults = 0;
  std::size_t accepted = 0, scene_points = 0;
  std::int64_t runs = 0;
  for (auto _ : state) {
    p.segmenter.spent_s = p.llm.spent_s = p.proposer.spent_s = 0;
    std::vector<gvla::grasp_candidate> candidates;
    {
      const double f0 = minor_faults();
      const double t0 = cpu_now();
      const gvla::pipeline_report r = p.run(frame, task);
      const double t1 = cpu_now();
      faults += minor_faults() - f0;
      benchmark::DoNotOptimize(r.trajectory_world);
      run_s += t1 - t0;
      backend_s += p.segmenter.spent_s + p.llm.spent_s + p.proposer.spent_s;
      for (const auto& t : r.timings) stage_s[t.which] += t.seconds;
      accepted = r.grasp.filter.accepted.size();
      scene_points = r.grasp.scene_points;
      candidates = r.grasp.candidates;
    }
    // The grasp stage's kernels alone, on the same inputs.
    const double s0 = cpu_now();
    auto scene = gvla::scene_cloud::create(frame.depth, frame.cam, p.settings.scene, p.settings.grasp.scene_stride);
    const double s1 = cpu_now();
    const gvla::backproject_options mo{.min_depth = p.settings.scene.min_depth,
                                       .max_depth = p.settings.scene.max_depth,
                                       .stride = 1,
                                       .roi = {},
                                       .frame = gvla::cloud_frame::world};
    auto object = gvla::backproject(frame.depth, c.segments[0].mask_view(), frame.cam, mo);
    const double s2 = cpu_now();
    gvla::grasp_filter<> f{p.settings.grasp.gripper, p.settings.grasp.filter, {}};
    // As the grasp stage: the scene points in the image window of the candidates' reach.
    const auto window = scene->points_seeing(gvla::reach_of(candidates, f.gripper).scene);
    auto filtered = f.filter(candidates, window, object->xyz, frame.depth, frame.cam);
    const double s3 = cpu_now();
    benchmark::DoNotOptimize(filtered);
    k_scene += s1 - s0;
    k_mask += s2 - s1;
    k_filter += s3 - s2;
    ++runs;
  }
  const double per = 1e3 / static_cast<double>(runs);
  state.counters["run_ms"] = run_s * per;
  state.counters["backends_ms"] = backend_s * per;
  state.counters["overhead_ms"] = (run_s - backend_s) * per;
  for (const auto& [s, sec] : stage_s) state.counters[std::string(gvla::to_string(s)) + "_ms"] = sec * per;
  state.counters["k_scene_backproject_ms"] = k_scene * per;
  state.counters["k_mask_backproject_ms"] = k_mask * per;
  state.counters["k_filter_ms"] = k_filter * per;
  state.counters["faults_per_run"] = faults / static_cast<double>(runs);
  state.counters["kept_MB"] = static_cast<double>(p.scratch.kept_bytes()) / 1e6;  // what the pipeline keeps between runs
  state.counters["accepted"] = static_cast<double>(accepted);
  state.counters["scene_points"] = static_cast<double>(scene_points);
}

void P1_pipeline(benchmark::State& state) { P1_run<float>(state); }
void P1_pipeline_u16(benchmark::State& state) { P1_run<std::uint16_t>(state); }

}  // namespace

BENCHMARK(P1_pipeline)
    ->ArgsProduct({{1, 10, 50}, {100, 1000, 10000}})
    ->ArgNames({"objects", "candidates"})
    ->Unit(benchmark::kMillisecond);
// The same pipeline on uint16 millimetre depth, the type real frames come in.
BENCHMARK(P1_pipeline_u16)->Args({10, 1000})->ArgNames({"objects", "candidates"})->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
