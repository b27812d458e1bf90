// SPDX-License-Identifier: Apache-2.0
// W6 of BENCHMARKS.md: 1000 parallel-jaw grasp candidates vs 20k scene points (fingers +
// palm + approach corridor boxes, collide if any point inside). The grid filter (grid build
// included) is measured next to the exact brute force over all points, in the same run, and
// its answer is checked to equal the brute force for every candidate. With gvla::collision
// (GVLA_BENCH_HAS_FCL) and an FCL built with octomap, FCL's octree is measured as the peer:
// the scene as an occupancy octree (build included), each candidate's gripper boxes tested
// against it; its disagreements with the exact answer are counted.
//
// W6c: the same scene with clustered candidates, as GraspNet rows: centres = random object
// points + N(0, 0.04^2) per axis, approach directions uniform on the hemisphere pointing
// down into the table (the gripper above the scene), a random closing axis about the
// approach, width U(0.01, 0.08), depth U(0.02, 0.04), height 0.02 (the gripper's finger
// height); converted with `to_canonical`. About 60 % of them collide.
//
// OC: the occluded-space count of the W6c candidates, per row kernel (the fastest the CPU
// has, AVX2, portable) in the same run.
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/occlusion.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#if defined(GVLA_BENCH_HAS_FCL)
#include "gvla/collision/grasp_obstacles.hpp"
#if FCL_HAVE_OCTOMAP
#define GVLA_BENCH_FCL_OCTREE 1
#include <octomap/octomap.h>
#endif
#endif

#include <benchmark/benchmark.h>

#include <algorithm>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

namespace {

using cloud = std::vector<Eigen::Vector3f>;

struct w6_data {
  cloud scene, object;
  std::vector<gvla::grasp_candidate> candidates;
};

// The benchmark scene, back-projected (world frame), subsampled to 20k points; the target
// box's points are the object; candidates are sampled around the target box.
const w6_data& data() {
  static const w6_data d = [] {
    w6_data out;
    const gvla::sim::scene s = gvla::sim::render(gvla::sim::scene_config::benchmark(640, 480, 42));
    cloud all;
    std::vector<std::uint8_t> labels;
    for (int v = 0; v < s.depth.height(); ++v)
      for (int u = 0; u < s.depth.width(); ++u) {
        const float z = s.depth(u, v);
        if (!(z > 0.0f)) continue;
        all.push_back((s.cam.T_world_camera * s.cam.intrinsics.unproject({double(u), double(v)}, z)).cast<float>());
        labels.push_back(s.labels(u, v));
      }
    std::vector<std::size_t> idx(all.size());
    for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
    std::mt19937 rng{42};
    std::shuffle(idx.begin(), idx.end(), rng);
    idx.resize(20000);
    std::sort(idx.begin(), idx.end());  // keep the row-major order of the subsample
    for (const std::size_t i : idx) {
      out.scene.push_back(all[i]);
      if (labels[i] == 1) out.object.push_back(all[i]);
    }
    std::uniform_real_distribution<double> uni(-1.0, 1.0), uw(0.0, 0.08);
    const Eigen::Vector3d c = s.object_centre(0);
    const Eigen::Vector3d half = s.config.objects[0].size / 2.0;
    while (out.candidates.size() < 1000) {
      const Eigen::Vector3d local(uni(rng) * (half.x() + 0.05), uni(rng) * (half.y() + 0.05),
                                  uni(rng) * (half.z() + 0.05));
      Eigen::Vector3d approach(uni(rng), uni(rng), -std::abs(uni(rng)) - 0.2);
      approach.normalize();
      const Eigen::Vector3d closing = Eigen::AngleAxisd(uni(rng) * 3.14159, approach) * approach.unitOrthogonal();
      gvla::grasp_candidate g;
      g.T_world_grasp.linear().col(0) = closing;
      g.T_world_grasp.linear().col(1) = approach.cross(closing);
      g.T_world_grasp.linear().col(2) = approach;
      g.T_world_grasp.translation() = c + s.T_world_object(0).linear() * local;
      g.width_m = uw(rng);
      g.score = 0.5;
      out.candidates.push_back(g);
    }
    return out;
  }();
  return d;
}

// W6c: the W6 scene and object, clustered candidates (see the file comment).
const w6_data& data_clustered() {
  static const w6_data d = [] {
    w6_data out;
    out.scene = data().scene;
    out.object = data().object;
    std::mt19937 rng{4242};
    std::normal_distribution<double> jitter(0.0, 0.04), n01(0.0, 1.0);
    std::uniform_real_distribution<double> uw(0.01, 0.08), ud(0.02, 0.04), ua(0.0, 2.0 * 3.14159265358979);
    std::uniform_int_distribution<std::size_t> pick(0, out.object.size() - 1);
    while (out.candidates.size() < 1000) {
      const Eigen::Vector3d centre =
          out.object[pick(rng)].cast<double>() + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
      Eigen::Vector3d approach(n01(rng), n01(rng), n01(rng));
      if (approach.norm() < 1e-9) continue;
      approach.normalize();
      approach.z() = -std::abs(approach.z());  // uniform on the lower half of the sphere: from above
      const Eigen::Vector3d closing = Eigen::AngleAxisd(ua(rng), approach) * approach.unitOrthogonal();
      Eigen::Matrix3d R_gn;  // GraspNet: approach, closing, height = approach x closing
      R_gn.col(0) = approach;
      R_gn.col(1) = closing;
      R_gn.col(2) = approach.cross(closing);
      gvla::grasp_candidate g;
      g.T_world_grasp.linear() = R_gn;
      g.T_world_grasp.translation() = centre;
      g.width_m = uw(rng);
      g.depth_m = ud(rng);
      g.score = 0.5;
      out.candidates.push_back(gvla::to_canonical(g, gvla::grasp_convention::graspnet).value());
    }
    return out;
  }();
  return d;
}

const w6_data& data_of(bool clustered) { return clustered ? data_clustered() : data(); }

gvla::parallel_jaw_gripper gripper(bool corridor) {
  gvla::parallel_jaw_gripper g;  // W6: finger width 0.01, length 0.06, palm 0.01, corridor 0.03, h 0.02
  if (!corridor) g.corridor_length_m = 0.0;
  return g;
}

std::vector<gvla::rejection_reason> brute_force(const w6_data& d, const gvla::parallel_jaw_gripper& g) {
  std::vector<gvla::rejection_reason> r(d.candidates.size());
  for (std::size_t i = 0; i < d.candidates.size(); ++i)
    r[i] = gvla::brute_force_reason(d.candidates[i], d.scene, d.object, g, 1, 0);
  return r;
}

gvla::result<gvla::filter_result> grid_filter(const w6_data& d, const gvla::parallel_jaw_gripper& g, double cell) {
  gvla::grasp_filter<> f;
  f.gripper = g;
  f.settings.min_object_points = 0;  // W6: collision only
  f.settings.cell_m = cell;
  return f.filter(std::span<const gvla::grasp_candidate>(d.candidates), d.scene, d.object);
}

// Thread CPU seconds per call (the machine is shared: wall time would measure the neighbours).
double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double seconds_of(auto&& fn, int reps) {
  const double t0 = cpu_now();
  for (int i = 0; i < reps; ++i) fn();
  return (cpu_now() - t0) / reps;
}

// Arg 0: corridor (0/1); arg 1 (optional): 1 = the W6c clustered candidates.
void BM_W6_brute_force(benchmark::State& state) {
  const w6_data& d = data_of(state.range(1) != 0);
  const auto g = gripper(state.range(0) != 0);
  std::size_t colliding = 0;
  for (auto _ : state) {
    auto r = brute_force(d, g);
    benchmark::DoNotOptimize(r.data());
    colliding = static_cast<std::size_t>(std::count_if(r.begin(), r.end(), [](auto x) { return x != gvla::rejection_reason::none; }));
  }
  state.counters["colliding"] = static_cast<double>(colliding);
  state.counters["points"] = static_cast<double>(d.scene.size());
  state.counters["candidates"] = static_cast<double>(d.candidates.size());
}

// Arg 0: corridor (0/1); arg 1: grid cell in 0.1 mm units (0 = automatic); arg 2: 1 = the
// W6c clustered candidates.
void BM_W6_grid(benchmark::State& state) {
  const w6_data& d = data_of(state.range(2) != 0);
  const auto g = gripper(state.range(0) != 0);
  const double cell = static_cast<double>(state.range(1)) * 1e-4;
  // Exactness: the same reason as brute force for every candidate.
  const auto want = brute_force(d, g);
  auto got = grid_filter(d, g, cell);
  if (!got || got->reasons != want) {
    state.SkipWithError("grid filter differs from brute force");
    return;
  }
  for (auto _ : state) {
    auto r = grid_filter(d, g, cell);  // grid build included
    benchmark::DoNotOptimize(r->reasons.data());
  }
  // The ratio to brute force measured in this run (brute force timed right here).
  const double t_brute = seconds_of([&] { benchmark::DoNotOptimize(brute_force(d, g).data()); }, 3);
  const double t_grid = seconds_of([&] { benchmark::DoNotOptimize(grid_filter(d, g, cell)->reasons.data()); }, 20);
  state.counters["speedup_vs_brute"] = t_brute / t_grid;
  state.counters["exact"] = 1.0;
  state.counters["colliding"] = static_cast<double>(got->counts.rejected());
}

// OC: the occluded-space count of the 1000 W6c candidates against the 640x480 depth
// image they were drawn on, per row kernel (`kernel` 2: the fastest the CPU has, 1: AVX2,
// 0: portable), each checked to give the portable kernel's counts.
void BM_OC_count_occluded(benchmark::State& state) {
  static const gvla::sim::scene s = gvla::sim::render(gvla::sim::scene_config::benchmark(640, 480, 42));
  const w6_data& d = data_of(true);
  const gvla::parallel_jaw_gripper g;
  const gvla::occlusion_settings os{.policy = gvla::occlusion_policy::count_only};
  using gvla::detail::occlusion_kernel;
  const auto kernel = static_cast<occlusion_kernel>(state.range(0));
  auto run = [&](occlusion_kernel k) {
    std::vector<gvla::occlusion_count> out;
    out.reserve(d.candidates.size());
    for (const auto& c : d.candidates)
      if (gvla::validate_candidate(c, g.max_opening_m))
        out.push_back(gvla::detail::count_occluded_with(c, g, s.depth_view_m(), s.cam, os, k));
    return out;
  };
  const auto a = run(kernel), b = run(occlusion_kernel::portable);
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].occluded != b[i].occluded || a[i].outside != b[i].outside || a[i].unobserved != b[i].unobserved) {
      state.SkipWithError("the kernel's counts differ from the portable kernel's");
      return;
    }
  std::size_t samples = 0;
  for (const auto& n : a) samples += n.samples;
  for (auto _ : state) benchmark::DoNotOptimize(run(kernel).data());
  state.counters["samples"] = static_cast<double>(samples);
}
BENCHMARK(BM_OC_count_occluded)->Arg(2)->Arg(1)->Arg(0)->ArgNames({"kernel"})->Unit(benchmark::kMicrosecond);

void BM_W6_grid_build(benchmark::State& state) {
  const w6_data& d = data();
  for (auto _ : state) {
    auto grid = gvla::point_grid::build(d.scene, 0.01);
    benchmark::DoNotOptimize(grid.points().data());
  }
}

#if defined(GVLA_BENCH_FCL_OCTREE)
// FCL's octree over the scene at `resolution` metres, built from the points (occupied
// leaves), and the colliding candidates: any of fingers, palm, corridor overlapping an
// occupied leaf. Returns one flag per candidate.
std::vector<bool> fcl_octree_filter(const w6_data& d, const gvla::parallel_jaw_gripper& g, double resolution) {
  auto tree = std::make_shared<octomap::OcTree>(resolution);
  for (const auto& p : d.scene) tree->updateNode(octomap::point3d(p.x(), p.y(), p.z()), true, /*lazy_eval=*/true);
  tree->updateInnerOccupancy();
  const fcl::CollisionObjectd scene(std::make_shared<fcl::OcTreed>(tree));
  const fcl::CollisionRequestd req = gvla::detail::overlap_request();
  fcl::CollisionResultd res;
  std::vector<bool> out(d.candidates.size(), false);
  for (std::size_t i = 0; i < d.candidates.size(); ++i) {
    const auto w = gvla::gripper_boxes_world(g, d.candidates[i]);
    for (const gvla::world_box& b : w.span()) {
      const fcl::CollisionObjectd box(std::make_shared<fcl::Boxd>(2.0 * b.half_extents), gvla::detail::to_fcl(b.T_world_box));
      if (gvla::detail::fcl_overlap(box, scene, req, res)) {
        out[i] = true;
        break;
      }
    }
  }
  return out;
}

// Arg 0: corridor (0/1); arg 1: octree resolution in 0.1 mm units.
void BM_W6_fcl_octree(benchmark::State& state) {
  const w6_data& d = data();
  const auto g = gripper(state.range(0) != 0);
  const double resolution = static_cast<double>(state.range(1)) * 1e-4;
  const auto want = brute_force(d, g);
  const auto got = fcl_octree_filter(d, g, resolution);
  std::size_t missed = 0, extra = 0;
  for (std::size_t i = 0; i < want.size(); ++i) {
    const bool exact = want[i] != gvla::rejection_reason::none;
    missed += exact && !got[i];
    extra += !exact && got[i];
  }
  for (auto _ : state) {
    auto r = fcl_octree_filter(d, g, resolution);  // octree build included
    benchmark::DoNotOptimize(r);
  }
  const double t_brute = seconds_of([&] { benchmark::DoNotOptimize(brute_force(d, g).data()); }, 3);
  const double t_fcl = seconds_of([&] { benchmark::DoNotOptimize(fcl_octree_filter(d, g, resolution)); }, 3);
  const double t_grid = seconds_of([&] { benchmark::DoNotOptimize(grid_filter(d, g, 0.0)->reasons.data()); }, 20);
  state.counters["speedup_vs_brute"] = t_brute / t_fcl;
  state.counters["grid_speedup_vs_fcl"] = t_fcl / t_grid;
  state.counters["missed_collisions"] = static_cast<double>(missed);
  state.counters["false_collisions"] = static_cast<double>(extra);
}
#endif

}  // namespace

BENCHMARK(BM_W6_brute_force)->Args({1, 0})->Args({0, 0})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_W6_grid)
    ->Args({1, 0, 0})
    ->Args({1, 50, 0})
    ->Args({1, 100, 0})
    ->Args({1, 200, 0})
    ->Args({1, 300, 0})
    ->Args({0, 0, 0})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_W6_brute_force)->Name("BM_W6c_brute_force")->Args({1, 1})->Args({0, 1})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_W6_grid)
    ->Name("BM_W6c_grid")
    ->Args({1, 0, 1})
    ->Args({1, 50, 1})
    ->Args({1, 100, 1})
    ->Args({1, 200, 1})
    ->Args({0, 0, 1})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_W6_grid_build)->Unit(benchmark::kMicrosecond);
#if defined(GVLA_BENCH_FCL_OCTREE)
BENCHMARK(BM_W6_fcl_octree)->Args({1, 20})->Args({1, 50})->Args({1, 100})->Args({0, 50})->Unit(benchmark::kMillisecond);
#endif

BENCHMARK_MAIN();
