// SPDX-License-Identifier: Apache-2.0
// Perception benchmarks: parse 1000 ASM answers of the sizes models produce (1-6 objects,
// 3-8 points each, 40 % with a reasoning preamble of ~0.5-1.5 kB full of numbers and
// brackets), against a std::regex parser of the same canonical syntax, in the same run.
// The regex reference and gvla must agree exactly on every answer (checked at set-up).
//
// The embedded mask predictor (region growing) on the synthetic 1280x720 tabletop: one click
// per object at its most interior pixel, the call a host writes (`predict(frame, prompt)`),
// against one owning back-projection of the same frame in the same run (the least a
// depth-based predictor reads); the IoU against the label mask is a counter. `/3` is the
// default (with the colour cut), `/0` the grown mask alone.
#include "gvla/backends/region_predictor.hpp"
#include "gvla/geometry/backproject.hpp"
#include "gvla/perception/asm_parser.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

struct parsed {
  std::vector<std::string> labels;
  std::vector<std::vector<Eigen::Vector2d>> points;
  friend bool operator==(const parsed&, const parsed&) = default;
};

std::string number(std::mt19937& rng) {
  std::uniform_int_distribution<int> d(0, 9999);
  char buf[16];
  std::snprintf(buf, sizeof buf, "0.%02d", d(rng) % 100);
  if (d(rng) % 3 == 0) std::snprintf(buf, sizeof buf, "0.%04d", d(rng));
  return buf;
}

std::vector<std::string> make_answers(std::size_t n) {
  std::mt19937 rng{42};
  const char* labels[] = {"cube", "red cube", "green mat", "mug handle", "drawer", "blue bowl", "sponge"};
  std::uniform_int_distribution<int> objs(1, 6), pts(3, 8), lab(0, 6), pct(0, 99), word(0, 5);
  const char* words[] = {"the", "cube", "is", "left of", "point", "gripper"};
  std::vector<std::string> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::string s;
    if (pct(rng) < 40) {
      s += "<think>";
      const int len = 500 + pct(rng) * 10;
      while (static_cast<int>(s.size()) < len) {
        s += words[word(rng)];
        s += " (" + number(rng) + ", " + number(rng) + ") [";
        s += std::to_string(pct(rng)) + "] ";
      }
      s += "</think>\n";
    }
    if (pct(rng) < 30) s += "Here are the objects:\n";
    s += "<ans>[";
    const int no = objs(rng);
    for (int o = 0; o < no; ++o) {
      if (o) s += pct(rng) < 50 ? ",\n" : ", ";
      s += "[";
      s += labels[lab(rng)];
      const int np = pts(rng);
      for (int p = 0; p < np; ++p) s += ",(" + number(rng) + (pct(rng) < 50 ? ", " : ",") + number(rng) + ")";
      s += "]";
    }
    s += "]</ans>";
    out.push_back(std::move(s));
  }
  return out;
}

parsed parse_gvla(const std::string& s) {
  auto r = gvla::parse_asm_answer(s);
  if (!r) throw std::runtime_error(r.error().what());
  parsed p;
  for (auto& o : r->objects) {
    p.labels.push_back(o.label);
    p.points.push_back(o.points_n);
  }
  return p;
}

/// The reference: std::regex over the canonical syntax.
struct regex_parser {
  std::regex block{R"(<ans>([\s\S]*?)</ans>)"};
  std::regex object{R"(\[\s*([A-Za-z][A-Za-z0-9 _-]*?)\s*,((?:\s*\(\s*[-+.0-9eE]+\s*,\s*[-+.0-9eE]+\s*\)\s*,?)+)\s*\])"};
  std::regex point{R"(\(\s*([-+.0-9eE]+)\s*,\s*([-+.0-9eE]+)\s*\))"};

  parsed operator()(const std::string& s) const {
    std::size_t start = s.rfind("</think>");
    start = start == std::string::npos ? 0 : start + 8;
    std::smatch m;
    const std::string tail = s.substr(start);
    if (!std::regex_search(tail, m, block)) throw std::runtime_error("regex: no block");
    const std::string body = m[1].str();
    parsed p;
    for (std::sregex_iterator it(body.begin(), body.end(), object), end; it != end; ++it) {
      p.labels.push_back((*it)[1].str());
      const std::string pts = (*it)[2].str();
      std::vector<Eigen::Vector2d> v;
      for (std::sregex_iterator jt(pts.begin(), pts.end(), point); jt != end; ++jt)
        v.emplace_back(std::stod((*jt)[1].str()), std::stod((*jt)[2].str()));
      p.points.push_back(std::move(v));
    }
    return p;
  }
};

const std::vector<std::string>& answers() {
  static const std::vector<std::string> a = [] {
    auto v = make_answers(1000);
    const regex_parser rx;
    for (const auto& s : v)
      if (!(parse_gvla(s) == rx(s))) throw std::runtime_error("gvla and the regex reference disagree");
    return v;
  }();
  return a;
}

std::size_t total_bytes() {
  std::size_t n = 0;
  for (const auto& s : answers()) n += s.size();
  return n;
}

void BM_asm_parse_gvla(benchmark::State& state) {
  const auto& a = answers();
  for (auto _ : state) {
    for (const auto& s : a) {
      auto r = gvla::parse_asm_answer(s);
      benchmark::DoNotOptimize(r);
    }
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * total_bytes()));
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * a.size()));
}
BENCHMARK(BM_asm_parse_gvla)->Unit(benchmark::kMillisecond);

void BM_asm_parse_regex(benchmark::State& state) {
  const auto& a = answers();
  const regex_parser rx;
  for (auto _ : state) {
    for (const auto& s : a) {
      auto r = rx(s);
      benchmark::DoNotOptimize(r);
    }
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * total_bytes()));
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * a.size()));
}
BENCHMARK(BM_asm_parse_regex)->Unit(benchmark::kMillisecond);

/// Both in the same loop, interleaved; reports regex time / gvla time.
void BM_asm_parse_ratio(benchmark::State& state) {
  const auto& a = answers();
  const regex_parser rx;
  double t_gvla = 0.0, t_regex = 0.0;
  using clock = std::chrono::steady_clock;
  for (auto _ : state) {
    auto t0 = clock::now();
    for (const auto& s : a) {
      auto r = gvla::parse_asm_answer(s);
      benchmark::DoNotOptimize(r);
    }
    auto t1 = clock::now();
    for (const auto& s : a) {
      auto r = rx(s);
      benchmark::DoNotOptimize(r);
    }
    auto t2 = clock::now();
    t_gvla += std::chrono::duration<double>(t1 - t0).count();
    t_regex += std::chrono::duration<double>(t2 - t1).count();
  }
  state.counters["regex_over_gvla"] = t_regex / t_gvla;
  state.counters["gvla_MB_per_s"] =
      static_cast<double>(total_bytes()) * static_cast<double>(state.iterations()) / t_gvla / 1e6;
}
BENCHMARK(BM_asm_parse_ratio)->Unit(benchmark::kMillisecond)->Iterations(5);

// ----- The region-growing mask predictor ------------------------------------------------

struct region_case {
  gvla::sim::scene scene;
  std::vector<gvla::click> clicks;  ///< one per object: its most interior pixel
};

const region_case& region_scene() {
  static const region_case c = [] {
    region_case r;
    r.scene = gvla::sim::render(gvla::sim::scene_config::tabletop(1280, 720));
    const auto& L = r.scene.labels;
    for (std::size_t i = 0; i < r.scene.config.objects.size(); ++i) {
      const auto label = static_cast<std::uint8_t>(i + 1);
      int x0 = L.width(), y0 = L.height(), x1 = -1, y1 = -1;
      for (int y = 0; y < L.height(); ++y)
        for (int x = 0; x < L.width(); ++x)
          if (L(x, y) == label) x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
      if (x1 < 0) throw std::runtime_error("an object of the benchmark scene is not visible");
      // Brute force over the bounding box grown by one: the pixel farthest from any other label.
      std::vector<std::pair<int, int>> border;
      for (int y = std::max(y0 - 1, 0); y <= std::min(y1 + 1, L.height() - 1); ++y)
        for (int x = std::max(x0 - 1, 0); x <= std::min(x1 + 1, L.width() - 1); ++x)
          if (L(x, y) != label) border.emplace_back(x, y);
      long best = -1;
      Eigen::Vector2d px(0, 0);
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          if (L(x, y) != label) continue;
          long d = std::numeric_limits<long>::max();
          for (const auto& [bx, by] : border) d = std::min(d, static_cast<long>(bx - x) * (bx - x) + static_cast<long>(by - y) * (by - y));
          if (d > best) best = d, px = Eigen::Vector2d(x, y);
        }
      r.clicks.push_back(gvla::click{px, true});
    }
    return r;
  }();
  return c;
}

// Arg: the colour cut's iterations (3, the default; 0: the grown mask alone).
void BM_region_grow_predict(benchmark::State& state) {
  const region_case& c = region_scene();
  gvla::mask_frame f;
  f.rgb = c.scene.rgb.view();
  f.depth_m = c.scene.depth.view();
  f.cam = c.scene.cam;
  gvla::region_grow_predictor p;
  p.options.colour_cut_iterations = static_cast<int>(state.range(0));
  std::vector<double> iou(c.clicks.size(), 0.0);
  bool first = true;
  for (auto _ : state) {
    for (std::size_t i = 0; i < c.clicks.size(); ++i) {
      gvla::mask_prompt q;
      q.clicks = std::span<const gvla::click>(&c.clicks[i], 1);
      auto m = p.predict(f, q);
      if (!m || m->empty()) {
        state.SkipWithError("the region grower failed on the benchmark scene");
        return;
      }
      benchmark::DoNotOptimize(m);
      if (first) {
        std::size_t inter = 0, uni = 0;
        const auto& mask = m->front().mask;
        const auto& L = c.scene.labels;
        for (int y = 0; y < L.height(); ++y)
          for (int x = 0; x < L.width(); ++x) {
            const bool a = mask(x, y) != 0, b = L(x, y) == i + 1;
            inter += a && b;
            uni += a || b;
          }
        iou[i] = uni ? static_cast<double>(inter) / static_cast<double>(uni) : 0.0;
      }
    }
    first = false;
  }
  std::sort(iou.begin(), iou.end());
  state.counters["objects"] = static_cast<double>(c.clicks.size());
  state.counters["min_iou"] = iou.front();
  state.counters["median_iou"] = iou[iou.size() / 2];
  state.counters["ms_per_object"] = benchmark::Counter(static_cast<double>(c.clicks.size()) * 1e-3,
                                                      benchmark::Counter::kIsIterationInvariantRate |
                                                          benchmark::Counter::kInvert);
}
BENCHMARK(BM_region_grow_predict)->Arg(3)->Arg(0)->Unit(benchmark::kMillisecond);

/// The reference: one owning back-projection of the same frame (camera frame).
void BM_region_grow_reference(benchmark::State& state) {
  const region_case& c = region_scene();
  auto dv = gvla::depth_view<float>::create(c.scene.depth.view(), 1.0f);
  if (!dv) {
    state.SkipWithError("depth view");
    return;
  }
  for (auto _ : state) {
    auto pc = gvla::backproject(*dv, c.scene.cam);
    benchmark::DoNotOptimize(pc);
  }
}
BENCHMARK(BM_region_grow_reference)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
