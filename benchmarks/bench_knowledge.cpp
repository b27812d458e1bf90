// SPDX-License-Identifier: Apache-2.0
// K1 (BENCHMARKS.md): top-5 cosine over 10k and 100k items of 384-d float embeddings,
// measured next to (a) a streaming read of the embedding matrix (the limit) and (b) a
// naive loop over items (one std::vector per item, scores collected, partial_sort).
// Also: add throughput with fsync per add and per batch of 64.
#include "gvla/knowledge/bank.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <numeric>
#include <random>

#include <unistd.h>

namespace {

constexpr std::size_t dim = 384;

struct corpus {
  std::unique_ptr<gvla::knowledge_bank<>> bank;
  std::vector<float> matrix;                 // n x dim, normalised (the same data as the bank's)
  std::vector<std::vector<float>> per_item;  // the naive layout
  std::vector<std::vector<float>> queries;
};

corpus& get(std::size_t n) {
  static std::map<std::size_t, std::unique_ptr<corpus>> cache;  // benchmark-local, built once per size
  auto& slot = cache[n];
  if (slot) return *slot;
  slot = std::make_unique<corpus>();
  corpus& c = *slot;
  std::mt19937 rng{42};
  std::normal_distribution<float> g;
  c.bank = std::make_unique<gvla::knowledge_bank<>>(gvla::bank_settings{},
                                                    gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = dim}));
  c.matrix.resize(n * dim);
  std::vector<gvla::knowledge_item> batch;
  batch.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::vector<float> v(dim);
    for (auto& x : v) x = g(rng);
    gvla::l2_normalise(v);
    std::copy(v.begin(), v.end(), c.matrix.begin() + static_cast<std::ptrdiff_t>(i * dim));
    gvla::knowledge_item it;
    it.id = "i" + std::to_string(i);
    it.title = "t";
    it.content = "c";
    it.embedding = v;
    batch.push_back(std::move(it));
  }
  for (std::size_t i = 0; i < n; ++i) c.per_item.push_back(batch[i].embedding);
  if (!c.bank->add_batch(std::move(batch))) std::abort();
  for (int q = 0; q < 16; ++q) {
    std::vector<float> v(dim);
    for (auto& x : v) x = g(rng);
    gvla::l2_normalise(v);
    c.queries.push_back(std::move(v));
  }
  return c;
}

void BM_K1_stream_read(benchmark::State& st) {
  auto& c = get(static_cast<std::size_t>(st.range(0)));
  typedef float v4f __attribute__((vector_size(16)));
  for (auto _ : st) {
    v4f a0{}, a1{}, a2{}, a3{};
    const float* p = c.matrix.data();
    const std::size_t n = c.matrix.size();
    for (std::size_t i = 0; i + 16 <= n; i += 16) {
      v4f x0, x1, x2, x3;
      std::memcpy(&x0, p + i, 16);
      std::memcpy(&x1, p + i + 4, 16);
      std::memcpy(&x2, p + i + 8, 16);
      std::memcpy(&x3, p + i + 12, 16);
      a0 += x0;
      a1 += x1;
      a2 += x2;
      a3 += x3;
    }
    v4f t = (a0 + a1) + (a2 + a3);
    float s = t[0] + t[1] + t[2] + t[3];
    benchmark::DoNotOptimize(s);
  }
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * c.matrix.size() * sizeof(float)));
}

void BM_K1_bank_top5(benchmark::State& st) {
  auto& c = get(static_cast<std::size_t>(st.range(0)));
  std::size_t q = 0;
  for (auto _ : st) {
    auto hits = c.bank->top_k_indices(c.queries[q++ % c.queries.size()], 5);
    benchmark::DoNotOptimize(hits.data());
  }
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * c.matrix.size() * sizeof(float)));
}

void BM_K1_bank_retrieve_text(benchmark::State& st) {  // the full path: embed the query text, rank, copy items
  auto& c = get(static_cast<std::size_t>(st.range(0)));
  for (auto _ : st) {
    auto hits = c.bank->retrieve("put the red cube in the bowl", 5);
    benchmark::DoNotOptimize(hits->data());
  }
}

void BM_K1_naive_loop(benchmark::State& st) {
  auto& c = get(static_cast<std::size_t>(st.range(0)));
  std::size_t q = 0;
  for (auto _ : st) {
    const auto& qv = c.queries[q++ % c.queries.size()];
    std::vector<std::pair<float, std::size_t>> scores;
    for (std::size_t i = 0; i < c.per_item.size(); ++i) {
      float d = 0;
      for (std::size_t k = 0; k < dim; ++k) d += c.per_item[i][k] * qv[k];
      scores.push_back({d, i});
    }
    std::partial_sort(scores.begin(), scores.begin() + 5, scores.end(),
                      [](auto a, auto b) { return a.first > b.first || (a.first == b.first && a.second < b.second); });
    benchmark::DoNotOptimize(scores.data());
  }
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * c.matrix.size() * sizeof(float)));
}

std::string bench_file(const char* name) {
  std::string p = "/tmp/gvla_bench_knowledge_" + std::string(name) + "_" + std::to_string(::getpid()) + ".jsonl";
  std::remove(p.c_str());
  return p;
}

void BM_add_fsync_each(benchmark::State& st) {
  const auto p = bench_file("each");
  {
    gvla::knowledge_bank<> bank;
    if (!bank.open_file(p)) std::abort();
    std::size_t i = 0;
    for (auto _ : st) {
      auto r = bank.add(gvla::knowledge_item{.title = "t", .content = std::to_string(i++), .source_task = "pick up the cube"});
      if (!r) st.SkipWithError("add failed");
    }
    st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()));
  }
  std::remove(p.c_str());
}

void BM_add_fsync_batch64(benchmark::State& st) {
  const auto p = bench_file("batch");
  {
    gvla::knowledge_bank<> bank;
    if (!bank.open_file(p)) std::abort();
    std::size_t i = 0;
    for (auto _ : st) {
      std::vector<gvla::knowledge_item> batch;
      for (int k = 0; k < 64; ++k)
        batch.push_back(gvla::knowledge_item{.title = "t", .content = std::to_string(i++), .source_task = "pick up the cube"});
      if (!bank.add_batch(std::move(batch))) st.SkipWithError("add failed");
    }
    st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations() * 64));
  }
  std::remove(p.c_str());
}

}  // namespace

BENCHMARK(BM_K1_stream_read)->Arg(10000)->Arg(100000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_K1_bank_top5)->Arg(10000)->Arg(100000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_K1_naive_loop)->Arg(10000)->Arg(100000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_K1_bank_retrieve_text)->Arg(10000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_add_fsync_each)->Unit(benchmark::kMicrosecond)->Iterations(50);
BENCHMARK(BM_add_fsync_batch64)->Unit(benchmark::kMicrosecond)->Iterations(20);

BENCHMARK_MAIN();
