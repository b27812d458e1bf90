// SPDX-License-Identifier: Apache-2.0
// Lift kernels (BENCHMARKS.md W1, W2, W3a, W3b), each next to its reference in the same run.
//
//  W1  back-project all valid pixels (f32 / u16; 256x256, 640x480, 1024x768)
//      vs a streaming pass that reads the same input bytes and writes the same output bytes.
//  W2  1000 pixel queries, 5x5 median (5 % near holes) vs a copy-sort-median loop.
//  W3a mask (the target box, ~10 % of 640x480) -> xyz vs a streaming pass over the same bytes.
//  W3b FPS of 8 among the ~29k W3a points vs one streaming distance pass per pick.
//  W1s the pipeline's stride-2 scene (`scene_cloud::create`, owning) at 1280x720 vs the
//      portable stride-2 kernel into a caller buffer; MB a mask's bounding box, AVX2 and
//      portable searches, vs a streaming read of the mask.
//  W1o / W3o the owning calls (`backproject(depth, cam)`, `backproject(depth, mask, cam)`:
//      a point_cloud with xyz and pixel_index, allocation included) vs the same limits;
//      `W1/backproject_pix/*` and `W3a/mask_backproject_pix` are the caller-buffer calls
//      with both outputs.
//
// Counters: `points` (output count), `bytes` (bytes the reference streams), `ns_per_px`.
// Compare a kernel's time with the reference of the same size in the same run.
#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/fps.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/geometry/pixel_lookup.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <map>
#include <optional>
#include <random>
#include <utility>
#include <vector>

namespace {

using gvla::sim::scene;

const scene& scene_for(int W, int H) {
  static std::map<std::pair<int, int>, scene> cache;  // benchmark-local data cache
  auto it = cache.find({W, H});
  if (it == cache.end()) it = cache.emplace(std::make_pair(W, H), gvla::sim::render(gvla::sim::scene_config::benchmark(W, H))).first;
  return it->second;
}

// ------------------------------------------------------------------------------------
// References. Compiled for AVX-512, AVX2 and the baseline like the kernels (picked at run
// time), so the limit is the best a plain loop achieves on this machine.
// ------------------------------------------------------------------------------------

#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
// -O2's "very cheap" vectoriser model leaves these loops scalar; ask for -O3's model.
#define BENCH_CLONES \
  __attribute__((target_clones("avx512f", "avx2", "default"), optimize("vect-cost-model=dynamic")))
#define BENCH_NOINLINE __attribute__((noinline))
#elif defined(__clang__) && defined(__x86_64__) && __clang_major__ >= 14
// Clang's multiversioned functions are called through a resolver (never inlined), and
// it refuses `noinline` next to `target_clones`.
#define BENCH_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#define BENCH_NOINLINE
#else
#define BENCH_CLONES
#define BENCH_NOINLINE __attribute__((noinline))
#endif

// Reads all N input values; writes `count` xyz triples (12 bytes each).
BENCH_CLONES BENCH_NOINLINE std::uint32_t stream_f32(const float* d, std::size_t N, std::size_t count,
                                                                 float* out) {
  for (std::size_t i = 0; i < count; ++i) {
    const float v = d[i];
    out[3 * i] = v;
    out[3 * i + 1] = v;
    out[3 * i + 2] = v;
  }
  std::uint32_t acc = 0;
  const auto* bits = reinterpret_cast<const std::uint32_t*>(d);
  for (std::size_t i = count; i < N; ++i) acc |= bits[i];
  return acc;
}

BENCH_CLONES BENCH_NOINLINE std::uint32_t stream_u16(const std::uint16_t* d, std::size_t N,
                                                                 std::size_t count, float* out) {
  for (std::size_t i = 0; i < count; ++i) {
    const float v = static_cast<float>(d[i]);
    out[3 * i] = v;
    out[3 * i + 1] = v;
    out[3 * i + 2] = v;
  }
  std::uint32_t acc = 0;
  for (std::size_t i = count; i < N; ++i) acc |= d[i];
  return acc;
}

// As the two above, and also writes each point's index (4 bytes): the bytes the owning
// call writes (xyz and pixel_index). One body inlined into two multiversioned functions
// (Clang does not multiversion templates).
template <class T>
[[gnu::always_inline]] inline std::uint32_t stream_with_index_body(const T* d, std::size_t N, std::size_t count, float* out,
                                                                   std::uint32_t* pix) {
  for (std::size_t i = 0; i < count; ++i) {
    const float v = static_cast<float>(d[i]);
    out[3 * i] = v;
    out[3 * i + 1] = v;
    out[3 * i + 2] = v;
    pix[i] = static_cast<std::uint32_t>(i);
  }
  std::uint32_t acc = 0;
  for (std::size_t i = count; i < N; ++i) acc |= static_cast<std::uint32_t>(d[i] != T{});
  return acc;
}
BENCH_CLONES BENCH_NOINLINE std::uint32_t stream_with_index(const float* d, std::size_t N, std::size_t count, float* out,
                                                            std::uint32_t* pix) {
  return stream_with_index_body(d, N, count, out, pix);
}
BENCH_CLONES BENCH_NOINLINE std::uint32_t stream_with_index(const std::uint16_t* d, std::size_t N, std::size_t count,
                                                            float* out, std::uint32_t* pix) {
  return stream_with_index_body(d, N, count, out, pix);
}

// Reads all N mask bytes and `count` depth values, writes `count` xyz triples.
BENCH_CLONES BENCH_NOINLINE std::uint32_t stream_mask(const std::uint8_t* m, std::size_t N,
                                                                  const float* d, std::size_t count, float* out) {
  std::uint32_t acc = 0;
  for (std::size_t i = 0; i < N; ++i) acc |= m[i];
  for (std::size_t i = 0; i < count; ++i) {
    const float v = d[i];
    out[3 * i] = v;
    out[3 * i + 1] = v;
    out[3 * i + 2] = v;
  }
  return acc;
}

// The same bytes through the C library: memcpy the input into the output (reads the
// input, writes as many bytes), then memset the remaining output bytes.
__attribute__((noinline)) void stream_memcpy(const void* in, std::size_t in_bytes, void* out, std::size_t out_bytes) {
  const std::size_t c = std::min(in_bytes, out_bytes);
  std::memcpy(out, in, c);
  std::memset(static_cast<char*>(out) + c, 0x3f, out_bytes - c);
}

// One pass per pick: squared distance of every point to a point, min-merged into dist.
BENCH_CLONES BENCH_NOINLINE void distance_pass(const float* xyz, std::size_t n, const float* q,
                                                          float* dist) {
  const float qx = q[0], qy = q[1], qz = q[2];
  for (std::size_t i = 0; i < n; ++i) {
    const float dx = xyz[3 * i] - qx, dy = xyz[3 * i + 1] - qy, dz = xyz[3 * i + 2] - qz;
    const float v = dx * dx + dy * dy + dz * dz;
    dist[i] = v < dist[i] ? v : dist[i];
  }
}

// ------------------------------------------------------------------------------------
// W1
// ------------------------------------------------------------------------------------

template <class T>
gvla::depth_view<T> depth_of(const scene& s) {
  if constexpr (std::is_same_v<T, float>) return s.depth_view_m();
  else return s.depth_view_mm();
}

template <class T>
void W1_backproject(benchmark::State& state) {
  const scene& s = scene_for(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto depth = depth_of<T>(s);
  std::vector<Eigen::Vector3f> out(depth.pixels().size());
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::backproject_into(depth, s.cam, {}, std::span<Eigen::Vector3f>(out)).value();
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
  state.counters["ns_per_px"] = benchmark::Counter(static_cast<double>(depth.pixels().size()),
                                                   benchmark::Counter::kIsIterationInvariantRate |
                                                       benchmark::Counter::kInvert);
}

// The caller-buffer call with both outputs the owning call fills (xyz and pixel indices).
template <class T>
void W1_backproject_pix(benchmark::State& state) {
  const scene& s = scene_for(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto depth = depth_of<T>(s);
  std::vector<Eigen::Vector3f> out(depth.pixels().size());
  std::vector<std::uint32_t> pix(depth.pixels().size());
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::backproject_into(depth, s.cam, {}, std::span<Eigen::Vector3f>(out), std::span<std::uint32_t>(pix)).value();
    benchmark::DoNotOptimize(out.data());
    benchmark::DoNotOptimize(pix.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
  state.counters["ns_per_px"] = benchmark::Counter(static_cast<double>(depth.pixels().size()),
                                                   benchmark::Counter::kIsIterationInvariantRate |
                                                       benchmark::Counter::kInvert);
}

// W1o: the owning call users write (`backproject(depth, cam)`, a point_cloud with xyz and
// pixel_index), allocation included.
template <class T>
void W1o_backproject(benchmark::State& state) {
  const scene& s = scene_for(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto depth = depth_of<T>(s);
  std::size_t n = 0;
  for (auto _ : state) {
    const gvla::point_cloud pc = gvla::backproject(depth, s.cam).value();
    n = pc.size();
    benchmark::DoNotOptimize(pc.xyz.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
  state.counters["ns_per_px"] = benchmark::Counter(static_cast<double>(depth.pixels().size()),
                                                   benchmark::Counter::kIsIterationInvariantRate |
                                                       benchmark::Counter::kInvert);
}

template <class T>
void W1_limit(benchmark::State& state) {
  const scene& s = scene_for(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto depth = depth_of<T>(s);
  const std::size_t N = depth.pixels().size();
  const std::size_t count = N - s.invalid_count;
  std::vector<Eigen::Vector3f> out(N);
  for (auto _ : state) {
    std::uint32_t r = 0;
    if constexpr (std::is_same_v<T, float>) r = stream_f32(depth.pixels().data(), N, count, out.front().data());
    else r = stream_u16(depth.pixels().data(), N, count, out.front().data());
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(count);
  state.counters["bytes"] = static_cast<double>(N * sizeof(T) + count * 12);
  state.counters["ns_per_px"] = benchmark::Counter(static_cast<double>(N), benchmark::Counter::kIsIterationInvariantRate |
                                                                               benchmark::Counter::kInvert);
}

// The limit for what the owning call writes: xyz and a 4-byte index per point.
template <class T>
void W1_limit_pix(benchmark::State& state) {
  const scene& s = scene_for(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto depth = depth_of<T>(s);
  const std::size_t N = depth.pixels().size();
  const std::size_t count = N - s.invalid_count;
  std::vector<Eigen::Vector3f> out(N);
  std::vector<std::uint32_t> pix(N);
  for (auto _ : state) {
    const std::uint32_t r = stream_with_index(depth.pixels().data(), N, count, out.front().data(), pix.data());
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(out.data());
    benchmark::DoNotOptimize(pix.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(count);
  state.counters["bytes"] = static_cast<double>(N * sizeof(T) + count * 16);
  state.counters["ns_per_px"] = benchmark::Counter(static_cast<double>(N), benchmark::Counter::kIsIterationInvariantRate |
                                                                               benchmark::Counter::kInvert);
}

template <class T>
void W1_limit_memcpy(benchmark::State& state) {
  const scene& s = scene_for(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto depth = depth_of<T>(s);
  const std::size_t N = depth.pixels().size();
  const std::size_t count = N - s.invalid_count;
  std::vector<Eigen::Vector3f> out(N);
  for (auto _ : state) {
    stream_memcpy(depth.pixels().data(), N * sizeof(T), out.data(), count * 12);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["bytes"] = static_cast<double>(N * sizeof(T) + count * 12);
  state.counters["ns_per_px"] = benchmark::Counter(static_cast<double>(N), benchmark::Counter::kIsIterationInvariantRate |
                                                                               benchmark::Counter::kInvert);
}

void W1_sizes(benchmark::internal::Benchmark* b) {
  b->Args({256, 256})->Args({640, 480})->Args({1024, 768});
}

BENCHMARK(W1_limit<float>)->Name("W1/limit/f32")->Apply(W1_sizes);
BENCHMARK(W1_limit_pix<float>)->Name("W1/limit_pix/f32")->Apply(W1_sizes);
BENCHMARK(W1_limit_memcpy<float>)->Name("W1/limit_memcpy/f32")->Apply(W1_sizes);
BENCHMARK(W1_backproject<float>)->Name("W1/backproject/f32")->Apply(W1_sizes);
BENCHMARK(W1_backproject_pix<float>)->Name("W1/backproject_pix/f32")->Apply(W1_sizes);
BENCHMARK(W1o_backproject<float>)->Name("W1o/backproject_owning/f32")->Apply(W1_sizes);
BENCHMARK(W1_limit<std::uint16_t>)->Name("W1/limit/u16")->Apply(W1_sizes);
BENCHMARK(W1_limit_pix<std::uint16_t>)->Name("W1/limit_pix/u16")->Apply(W1_sizes);
BENCHMARK(W1_limit_memcpy<std::uint16_t>)->Name("W1/limit_memcpy/u16")->Apply(W1_sizes);
BENCHMARK(W1_backproject<std::uint16_t>)->Name("W1/backproject/u16")->Apply(W1_sizes);
BENCHMARK(W1_backproject_pix<std::uint16_t>)->Name("W1/backproject_pix/u16")->Apply(W1_sizes);
BENCHMARK(W1o_backproject<std::uint16_t>)->Name("W1o/backproject_owning/u16")->Apply(W1_sizes);

// ------------------------------------------------------------------------------------
// W2: 1000 queries, 5 % of them within 2 px of a hole pixel.
// ------------------------------------------------------------------------------------

std::vector<Eigen::Vector2d> w2_queries(const scene& s) {
  std::mt19937 rng(42);
  const int W = s.depth.width(), H = s.depth.height();
  std::vector<std::size_t> holes;
  for (std::size_t i = 0; i < s.depth.storage().size(); ++i)
    if (s.depth.storage()[i] == 0.0f) holes.push_back(i);
  std::uniform_real_distribution<double> u(-0.5, W - 0.5), v(-0.5, H - 0.5), off(-2.4, 2.4);
  std::vector<Eigen::Vector2d> q;
  for (int i = 0; i < 1000; ++i) {
    if (i % 20 == 0) {
      const std::size_t h = holes[rng() % holes.size()];
      const double x = static_cast<double>(h % static_cast<std::size_t>(W)) + off(rng);
      const double y = static_cast<double>(h / static_cast<std::size_t>(W)) + off(rng);
      q.emplace_back(std::clamp(x, 0.0, W - 1.0), std::clamp(y, 0.0, H - 1.0));
    } else {
      q.emplace_back(u(rng), v(rng));
    }
  }
  return q;
}

void W2_lookup(benchmark::State& state) {
  const scene& s = scene_for(640, 480);
  const auto q = w2_queries(s);
  std::vector<Eigen::Vector3f> out(q.size());
  std::size_t ok = 0;
  for (auto _ : state) {
    ok = gvla::lookup_points(s.depth_view_m(), s.cam.intrinsics, q, out).value();
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["ok"] = static_cast<double>(ok);
}

void W2_copy_sort_median(benchmark::State& state) {
  const scene& s = scene_for(640, 480);
  const auto q = w2_queries(s);
  const auto& K = s.cam.intrinsics;
  const auto depth = s.depth_view_m();
  std::vector<Eigen::Vector3f> out(q.size());
  std::vector<float> buf;
  buf.reserve(25);
  std::size_t ok = 0;
  for (auto _ : state) {
    ok = 0;
    for (std::size_t i = 0; i < q.size(); ++i) {
      const int px = static_cast<int>(std::floor(q[i].x() + 0.5)), py = static_cast<int>(std::floor(q[i].y() + 0.5));
      buf.clear();
      for (int y = std::max(0, py - 2); y <= std::min(K.height - 1, py + 2); ++y)
        for (int x = std::max(0, px - 2); x <= std::min(K.width - 1, px + 2); ++x) {
          const float z = depth.pixels()(x, y);
          if (z > 0.0f && std::isfinite(z)) buf.push_back(z);
        }
      if (buf.size() < 3) {
        out[i] = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
        continue;
      }
      std::sort(buf.begin(), buf.end());
      const std::size_t n = buf.size();
      const double z = n % 2 ? buf[n / 2] : 0.5 * (double(buf[n / 2 - 1]) + double(buf[n / 2]));
      out[i] = K.unproject(q[i], z).cast<float>();
      ++ok;
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["ok"] = static_cast<double>(ok);
}

BENCHMARK(W2_copy_sort_median)->Name("W2/copy_sort_median");
BENCHMARK(W2_lookup)->Name("W2/lookup_points");

// ------------------------------------------------------------------------------------
// W1s: the pipeline's scene, `scene_cloud::create(depth, cam, {}, 2)` at 1280x720 (the owning
// call, allocation and row index included), next to the portable kernel at stride 2 into a
// caller buffer (what the scene cost before the AVX-512 kernel took stride 2) and the
// stride-1 scene of the same frame.
// ------------------------------------------------------------------------------------

template <class T>
void W1s_scene(benchmark::State& state) {
  const scene& s = scene_for(1280, 720);
  const auto depth = depth_of<T>(s);
  const int stride = static_cast<int>(state.range(0));
  std::size_t n = 0;
  for (auto _ : state) {
    const gvla::scene_cloud sc = gvla::scene_cloud::create(depth, s.cam, {}, stride).value();
    n = sc.size();
    benchmark::DoNotOptimize(sc.points().xyz.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
}

template <class T>
void W1s_portable_kernel(benchmark::State& state) {
  const scene& s = scene_for(1280, 720);
  const auto depth = depth_of<T>(s);
  const gvla::backproject_options o{.min_depth = 0.05f, .max_depth = 5.0f, .stride = 2, .roi = {}, .frame = gvla::cloud_frame::world};
  const auto plan = gvla::detail::make_lift_plan(depth, s.cam, o).value();
  std::vector<Eigen::Vector3f> xyz(plan.candidates());
  std::vector<std::uint32_t> pix(plan.candidates());
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::detail::lift_dense_default<T, true, true>(plan, depth.pixels(), xyz.front().data(), pix.data(), xyz.size()).written;
    benchmark::DoNotOptimize(xyz.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
}

BENCHMARK(W1s_portable_kernel<float>)->Name("W1s/portable_kernel_stride2/f32");
BENCHMARK(W1s_scene<float>)->Name("W1s/scene_cloud/f32")->Arg(2)->Arg(1);
BENCHMARK(W1s_portable_kernel<std::uint16_t>)->Name("W1s/portable_kernel_stride2/u16");
BENCHMARK(W1s_scene<std::uint16_t>)->Name("W1s/scene_cloud/u16")->Arg(2)->Arg(1);

// ------------------------------------------------------------------------------------
// MB: an object's bounding box in a 1280x720 mask (the lift stage's first step per object),
// the AVX2 search and the portable one, next to a streaming read of every mask byte.
// ------------------------------------------------------------------------------------

BENCH_CLONES BENCH_NOINLINE std::uint32_t stream_bytes(const std::uint8_t* m, std::size_t N) {
  std::uint32_t acc = 0;
  for (std::size_t i = 0; i < N; ++i) acc |= m[i];
  return acc;
}

void MB_mask_bounds(benchmark::State& state) {
  const scene& s = scene_for(1280, 720);
  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), 1};
  const bool simd = state.range(0) != 0;
  std::optional<gvla::pixel_roi> box;
  for (auto _ : state) {
    box = gvla::detail::mask_bounds(mask, 1280, 720, simd);
    benchmark::DoNotOptimize(box);
  }
  if (box != gvla::detail::mask_bounds(mask, 1280, 720, !simd)) state.SkipWithError("the two searches differ");
  state.counters["box_px"] = box ? static_cast<double>(box->width) * box->height : 0.0;
}

void MB_limit(benchmark::State& state) {
  const scene& s = scene_for(1280, 720);
  for (auto _ : state) benchmark::DoNotOptimize(stream_bytes(s.labels.data(), s.labels.storage().size()));
}

BENCHMARK(MB_limit)->Name("MB/limit_stream");
BENCHMARK(MB_mask_bounds)->Name("MB/mask_bounds")->Arg(1)->Arg(0)->ArgNames({"simd"});

// ------------------------------------------------------------------------------------
// W3a / W3b: the target box's label mask at 640x480.
// ------------------------------------------------------------------------------------

void W3a_mask_lift(benchmark::State& state) {
  const scene& s = scene_for(640, 480);
  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), 1};
  std::vector<Eigen::Vector3f> out(s.depth.storage().size());
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::backproject_into(s.depth_view_m(), mask, s.cam, {}, std::span<Eigen::Vector3f>(out)).value();
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  std::size_t set = 0;
  for (auto l : s.labels.storage()) set += (l == 1);
  state.counters["points"] = static_cast<double>(n);
  state.counters["mask_fraction"] = static_cast<double>(set) / static_cast<double>(s.labels.storage().size());
}

void W3a_limit(benchmark::State& state) {
  const scene& s = scene_for(640, 480);
  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), 1};
  const std::size_t n =
      gvla::backproject(s.depth_view_m(), mask, s.cam).value().size();
  std::vector<Eigen::Vector3f> out(s.depth.storage().size());
  for (auto _ : state) {
    const std::uint32_t r = stream_mask(s.labels.data(), s.labels.storage().size(), s.depth.data(), n, out.front().data());
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
}

// W3o: the owning masked call (`backproject(depth, mask, cam)`), allocation included.
void W3o_mask_lift(benchmark::State& state) {
  const scene& s = scene_for(640, 480);
  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), 1};
  std::size_t n = 0;
  for (auto _ : state) {
    const gvla::point_cloud pc = gvla::backproject(s.depth_view_m(), mask, s.cam).value();
    n = pc.size();
    benchmark::DoNotOptimize(pc.xyz.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
}

// W3a with pixel indices: the caller-buffer call with the owning call's two outputs.
void W3a_mask_lift_pix(benchmark::State& state) {
  const scene& s = scene_for(640, 480);
  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), 1};
  std::vector<Eigen::Vector3f> out(s.depth.storage().size());
  std::vector<std::uint32_t> pix(s.depth.storage().size());
  std::size_t n = 0;
  for (auto _ : state) {
    n = gvla::backproject_into(s.depth_view_m(), mask, s.cam, {}, std::span<Eigen::Vector3f>(out),
                               std::span<std::uint32_t>(pix))
            .value();
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(n);
}
BENCHMARK(W3a_mask_lift_pix)->Name("W3a/mask_backproject_pix");
BENCHMARK(W3a_limit)->Name("W3a/limit");
BENCHMARK(W3a_mask_lift)->Name("W3a/mask_backproject");
BENCHMARK(W3o_mask_lift)->Name("W3o/mask_backproject_owning");

std::vector<Eigen::Vector3f> w3b_points() {
  const scene& s = scene_for(640, 480);
  return gvla::backproject(s.depth_view_m(), gvla::label_mask<std::uint8_t>{s.labels.view(), 1}, s.cam).value().xyz;
}

void W3b_fps(benchmark::State& state) {
  const auto pts = w3b_points();
  std::vector<std::uint32_t> idx;
  for (auto _ : state) {
    idx = gvla::farthest_point_sampling(pts, 8, 0).value();
    benchmark::DoNotOptimize(idx.data());
  }
  state.counters["points"] = static_cast<double>(pts.size());
}

void W3b_passes(benchmark::State& state) {
  const auto pts = w3b_points();
  std::vector<float> dist(pts.size());
  for (auto _ : state) {
    std::fill(dist.begin(), dist.end(), std::numeric_limits<float>::infinity());
    for (std::size_t k = 0; k < 8; ++k) distance_pass(pts.front().data(), pts.size(), pts[k * 97].data(), dist.data());
    benchmark::DoNotOptimize(dist.data());
    benchmark::ClobberMemory();
  }
  state.counters["points"] = static_cast<double>(pts.size());
}

BENCHMARK(W3b_passes)->Name("W3b/one_pass_per_pick");
BENCHMARK(W3b_fps)->Name("W3b/farthest_point_sampling");

}  // namespace

BENCHMARK_MAIN();
