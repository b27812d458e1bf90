// SPDX-License-Identifier: Apache-2.0
// Cloud kernels, BENCHMARKS.md W4 (AABB crop of ~300k points) and W5 (kd-tree build,
// radius and kNN queries), each next to its reference in the same run. At the end the
// program prints each kernel's time as a ratio to its reference (best of the repetitions).
//
// Data: the benchmark scene (gvla::sim::render, 640 x 480) back-projected in the camera
// frame (all valid pixels, row-major order, ~292k points); the crop box is the target
// object's AABB, shrunk about its centre to keep ~22k points (see data()). Queries: 10k scene points chosen with a
// fixed seed and jittered by up to 2 mm.
#include "gvla/geometry/crop.hpp"
#include "gvla/geometry/kdtree.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <benchmark/benchmark.h>
#include <nanoflann.hpp>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#endif

namespace {

struct cloud_data {
  std::vector<Eigen::Vector3f> xyz;  // camera frame, metres
  Eigen::AlignedBox3f target_box;
  std::size_t kept{0};
  std::vector<Eigen::Vector3f> queries;
};

const cloud_data& data() {
  static const cloud_data d = [] {
    cloud_data c;
    const gvla::sim::scene s = gvla::sim::render(gvla::sim::scene_config::benchmark(640, 480));
    const gvla::pinhole& K = s.cam.intrinsics;
    std::vector<Eigen::Vector3f> target;
    for (int v = 0; v < K.height; ++v)
      for (int u = 0; u < K.width; ++u) {
        const float z = s.depth(u, v);
        if (!(z > 0.0f)) continue;
        const Eigen::Vector3f p(static_cast<float>((u - K.cx) / K.fx) * z, static_cast<float>((v - K.cy) / K.fy) * z, z);
        c.xyz.push_back(p);
        if (s.labels(u, v) == 1) target.push_back(p);
      }
    // The target alone has ~27k visible points here; BENCHMARKS.md's box keeps ~22k, so the
    // target's AABB is shrunk about its centre (bisection on the scale) until it keeps ~22k.
    const Eigen::AlignedBox3f full = gvla::object_range(target, 0.0f).value();
    float lo_s = 0.0f, hi_s = 1.0f;
    for (int it = 0; it < 30; ++it) {
      const float sc = 0.5f * (lo_s + hi_s);
      const Eigen::Vector3f h = 0.5f * sc * full.sizes();
      c.target_box = Eigen::AlignedBox3f(full.center() - h, full.center() + h);
      c.kept = gvla::crop_indices(c.xyz, c.target_box).size();
      (c.kept < 22000 ? lo_s : hi_s) = sc;
    }
    std::mt19937 rng{42};
    std::uniform_int_distribution<std::size_t> pick(0, c.xyz.size() - 1);
    std::uniform_real_distribution<float> jitter(-0.002f, 0.002f);
    for (int i = 0; i < 10000; ++i)
      c.queries.push_back(c.xyz[pick(rng)] + Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng)));
    return c;
  }();
  return d;
}

// ---------------------------------------------------------------- W4: AABB crop

void BM_W4_crop_gvla(benchmark::State& state) {
  const cloud_data& d = data();
  std::vector<std::uint32_t> out(d.xyz.size());
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::crop_indices_into(d.xyz, d.target_box, std::span<std::uint32_t>(out));
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  if (n != d.kept) state.SkipWithError("wrong crop count");
  state.counters["points"] = static_cast<double>(d.xyz.size());
  state.counters["kept"] = static_cast<double>(n);
}
BENCHMARK(BM_W4_crop_gvla);

// W4 with the points: the caller-buffer crop followed by the caller's own gather into a
// buffer it keeps (the same work as the owning `crop(point_cloud, box)`, without allocation).
void BM_W4_crop_gather_into(benchmark::State& state) {
  const cloud_data& d = data();
  std::vector<std::uint32_t> idx(d.xyz.size());
  std::vector<Eigen::Vector3f> pts(d.xyz.size());
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::crop_indices_into(d.xyz, d.target_box, std::span<std::uint32_t>(idx));
    for (std::size_t j = 0; j < n; ++j) pts[j] = d.xyz[idx[j]];
    benchmark::DoNotOptimize(pts.data());
    benchmark::ClobberMemory();
  }
  if (n != d.kept) state.SkipWithError("wrong crop count");
  state.counters["kept"] = static_cast<double>(n);
}
BENCHMARK(BM_W4_crop_gather_into);

// W4o: the owning calls users write: `crop(point_cloud, box)` (a new cloud of the kept
// points) and `crop_indices(cloud, box)` (a new index vector), allocation included.
void BM_W4o_crop_cloud(benchmark::State& state) {
  const cloud_data& d = data();
  gvla::point_cloud pc;
  pc.xyz = d.xyz;
  std::size_t n = 0;
  for (auto _ : state) {
    const gvla::point_cloud out = gvla::crop(pc, d.target_box);
    n = out.size();
    benchmark::DoNotOptimize(out.xyz.data());
    benchmark::ClobberMemory();
  }
  if (n != d.kept) state.SkipWithError("wrong crop count");
  state.counters["kept"] = static_cast<double>(n);
}
BENCHMARK(BM_W4o_crop_cloud);

void BM_W4o_crop_indices(benchmark::State& state) {
  const cloud_data& d = data();
  std::size_t n = 0;
  for (auto _ : state) {
    const std::vector<std::uint32_t> out = gvla::crop_indices(d.xyz, d.target_box);
    n = out.size();
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  if (n != d.kept) state.SkipWithError("wrong crop count");
  state.counters["kept"] = static_cast<double>(n);
}
BENCHMARK(BM_W4o_crop_indices);

#if defined(__SSE2__)
// The SSE2 path (x86-64 CPUs without AVX2 + BMI2), for information.
void BM_W4_crop_sse2(benchmark::State& state) {
  const cloud_data& d = data();
  std::vector<std::uint32_t> out(d.xyz.size());
  const float lo[3] = {d.target_box.min().x(), d.target_box.min().y(), d.target_box.min().z()};
  const float hi[3] = {d.target_box.max().x(), d.target_box.max().y(), d.target_box.max().z()};
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::detail::crop_packed_sse2(d.xyz.front().data(), d.xyz.size(), lo, hi, out.data());
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  if (n != d.kept) state.SkipWithError("wrong crop count");
}
BENCHMARK(BM_W4_crop_sse2);
#endif

// The portable (non-SIMD) branch-free path, for information.
void BM_W4_crop_portable(benchmark::State& state) {
  const cloud_data& d = data();
  std::vector<std::uint32_t> out(d.xyz.size());
  const float lo[3] = {d.target_box.min().x(), d.target_box.min().y(), d.target_box.min().z()};
  const float hi[3] = {d.target_box.max().x(), d.target_box.max().y(), d.target_box.max().z()};
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::detail::crop_packed_scalar(d.xyz.front().data(), 0, d.xyz.size(), lo, hi, out.data(), 0);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  if (n != d.kept) state.SkipWithError("wrong crop count");
}
BENCHMARK(BM_W4_crop_portable);

// A PCL-CropBox-like loop: branch per point, push_back into a reused vector.
void BM_W4_crop_naive(benchmark::State& state) {
  const cloud_data& d = data();
  std::vector<std::uint32_t> out;
  out.reserve(d.xyz.size());
  for (auto _ : state) {
    out.clear();
    for (std::size_t i = 0; i < d.xyz.size(); ++i)
      if (d.target_box.contains(d.xyz[i])) out.push_back(static_cast<std::uint32_t>(i));
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  if (out.size() != d.kept) state.SkipWithError("wrong crop count");
}
BENCHMARK(BM_W4_crop_naive);

// The limit: read every input byte once (wide loads, OR-reduced) and write the output bytes.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("avx2"))) std::uint32_t stream_read_avx2(const float* p, std::size_t nfloats) {
  __m256i a0 = _mm256_setzero_si256(), a1 = a0, a2 = a0, a3 = a0;
  std::size_t i = 0;
  for (; i + 32 <= nfloats; i += 32) {
    a0 = _mm256_or_si256(a0, _mm256_castps_si256(_mm256_loadu_ps(p + i)));
    a1 = _mm256_or_si256(a1, _mm256_castps_si256(_mm256_loadu_ps(p + i + 8)));
    a2 = _mm256_or_si256(a2, _mm256_castps_si256(_mm256_loadu_ps(p + i + 16)));
    a3 = _mm256_or_si256(a3, _mm256_castps_si256(_mm256_loadu_ps(p + i + 24)));
  }
  const __m256i a = _mm256_or_si256(_mm256_or_si256(a0, a1), _mm256_or_si256(a2, a3));
  alignas(32) std::uint32_t lanes[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(lanes), a);
  std::uint32_t r = 0;
  for (const std::uint32_t l : lanes) r |= l;
  for (; i < nfloats; ++i) {
    std::uint32_t b;
    std::memcpy(&b, p + i, 4);
    r |= b;
  }
  return r;
}
#endif

void BM_W4_limit_stream(benchmark::State& state) {
  const cloud_data& d = data();
  std::vector<std::uint32_t> out(d.xyz.size());
  for (auto _ : state) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
    const std::uint32_t r = stream_read_avx2(d.xyz.front().data(), 3 * d.xyz.size());
#else
    std::uint32_t r = 0;
    for (std::size_t i = 0; i < 3 * d.xyz.size(); ++i) r |= static_cast<std::uint32_t>(d.xyz.front().data()[i]);
#endif
    std::fill_n(out.data(), d.kept, r);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_W4_limit_stream);

// ---------------------------------------------------------------- W5: kd-tree

// The usual nanoflann adaptor a user writes (as in nanoflann's pointcloud example).
struct raw_adaptor {
  const std::vector<Eigen::Vector3f>& pts;
  [[nodiscard]] std::size_t kdtree_get_point_count() const { return pts.size(); }
  [[nodiscard]] float kdtree_get_pt(std::uint32_t i, std::size_t d) const { return pts[i][static_cast<Eigen::Index>(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};
using raw_index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, raw_adaptor, float, std::uint32_t>,
                                                      raw_adaptor, 3, std::uint32_t>;

constexpr float radius_m = 0.01f;
constexpr std::size_t knn_k = 16;

void BM_W5_build_gvla(benchmark::State& state) {
  const cloud_data& d = data();
  for (auto _ : state) {
    gvla::kdtree tree(d.xyz);
    benchmark::DoNotOptimize(&tree);
  }
}
BENCHMARK(BM_W5_build_gvla)->Unit(benchmark::kMillisecond);

void BM_W5_build_raw(benchmark::State& state) {
  const cloud_data& d = data();
  const raw_adaptor a{d.xyz};
  for (auto _ : state) {
    raw_index index(3, a, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    benchmark::DoNotOptimize(&index);
  }
}
BENCHMARK(BM_W5_build_raw)->Unit(benchmark::kMillisecond);

void BM_W5_radius_gvla(benchmark::State& state) {
  const cloud_data& d = data();
  const gvla::kdtree tree(d.xyz);
  std::vector<gvla::neighbor> hits;
  std::size_t total = 0;
  for (auto _ : state) {
    total = 0;
    for (const auto& q : d.queries) total += tree.radius(q, radius_m, hits);
    benchmark::DoNotOptimize(total);
  }
  state.counters["hits_per_query"] = static_cast<double>(total) / static_cast<double>(d.queries.size());
}
BENCHMARK(BM_W5_radius_gvla)->Unit(benchmark::kMillisecond);

void BM_W5_radius_raw(benchmark::State& state) {
  const cloud_data& d = data();
  const raw_adaptor a{d.xyz};
  const raw_index index(3, a, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  std::vector<std::pair<std::uint32_t, float>> hits;
  const nanoflann::SearchParams params(32, 0.0f, true);
  std::size_t total = 0;
  for (auto _ : state) {
    total = 0;
    for (const auto& q : d.queries) total += index.radiusSearch(q.data(), radius_m * radius_m, hits, params);
    benchmark::DoNotOptimize(total);
  }
  state.counters["hits_per_query"] = static_cast<double>(total) / static_cast<double>(d.queries.size());
}
BENCHMARK(BM_W5_radius_raw)->Unit(benchmark::kMillisecond);

void BM_W5_knn_gvla(benchmark::State& state) {
  const cloud_data& d = data();
  const gvla::kdtree tree(d.xyz);
  std::vector<gvla::neighbor> out(knn_k);
  for (auto _ : state) {
    float sum = 0.0f;
    for (const auto& q : d.queries) {
      tree.knn(q, knn_k, std::span<gvla::neighbor>(out));
      sum += out[knn_k - 1].distance;
    }
    benchmark::DoNotOptimize(sum);
  }
}
BENCHMARK(BM_W5_knn_gvla)->Unit(benchmark::kMillisecond);

void BM_W5_knn_raw(benchmark::State& state) {
  const cloud_data& d = data();
  const raw_adaptor a{d.xyz};
  const raw_index index(3, a, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  std::vector<std::uint32_t> idx(knn_k);
  std::vector<float> d2(knn_k);
  for (auto _ : state) {
    float sum = 0.0f;
    for (const auto& q : d.queries) {
      index.knnSearch(q.data(), knn_k, idx.data(), d2.data());
      sum += d2[knn_k - 1];
    }
    benchmark::DoNotOptimize(sum);
  }
}
BENCHMARK(BM_W5_knn_raw)->Unit(benchmark::kMillisecond);

// ---------------------------------------------------------------- ratio report

class ratio_reporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.run_type != Run::RT_Iteration || r.error_occurred) continue;
      const std::string name = r.run_name.function_name;
      const double t = r.GetAdjustedRealTime(), c = r.GetAdjustedCPUTime();
      auto it = best_.find(name);
      if (it == best_.end() || t < it->second) best_[name] = t;
      auto jt = best_cpu_.find(name);
      if (jt == best_cpu_.end() || c < jt->second) best_cpu_[name] = c;
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    const std::pair<const char*, const char*> pairs[] = {
        {"BM_W4_crop_gvla", "BM_W4_limit_stream"},   {"BM_W4_crop_gather_into", "BM_W4_limit_stream"},
        {"BM_W4o_crop_cloud", "BM_W4_limit_stream"}, {"BM_W4o_crop_cloud", "BM_W4_crop_gather_into"},
        {"BM_W4o_crop_indices", "BM_W4_limit_stream"}, {"BM_W4_crop_sse2", "BM_W4_limit_stream"},
        {"BM_W4_crop_portable", "BM_W4_limit_stream"},
        {"BM_W4_crop_naive", "BM_W4_limit_stream"},  {"BM_W5_build_gvla", "BM_W5_build_raw"},
        {"BM_W5_radius_gvla", "BM_W5_radius_raw"}, {"BM_W5_knn_gvla", "BM_W5_knn_raw"},
    };
    std::printf("\nratios, best of repetitions (< 1: faster than the reference):\n");
    std::printf("  %-22s   %-20s   %8s %8s\n", "kernel", "reference", "real", "cpu");
    for (const auto& [k, ref] : pairs) {
      const auto a = best_.find(k), b = best_.find(ref);
      if (a == best_.end() || b == best_.end()) continue;
      std::printf("  %-22s / %-20s = %8.3f %8.3f\n", k, ref, a->second / b->second,
                  best_cpu_.at(k) / best_cpu_.at(ref));
    }
  }

 private:
  std::map<std::string, double> best_;
  std::map<std::string, double> best_cpu_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  ratio_reporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
