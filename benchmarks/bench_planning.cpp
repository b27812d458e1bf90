// SPDX-License-Identifier: Apache-2.0
// W7 (BENCHMARKS.md): parse 1000 3DAgent path answers (1-20 points with gripper actions,
// 42 % with a ~1.5 kB reasoning preamble full of numbers and gripper words; ~1 MB in
// total) with gvla::parse_path, next to a std::regex parser in the style of the public
// reference code (greedy <ans> regex + tuple/action regex, std::stod). The data is
// generated in-process with std::mt19937{42}; before timing, both parsers must give the
// same steps on every answer (exactness), else the benchmark reports an error.
// Read the ratio as time(BM_W7_regex_reference) / time(BM_W7_gvla_parse_path).
//
// Measured (2-core AMD EPYC VM at 2.1 GHz, g++ 12 -O2, CPU time, median of 3, shared machine):
//   gvla::parse_path 1.15 ms for the 1000 answers (0.98 MB, ~0.8 GB/s), exact on all 1000;
//   std::regex over the whole text (the public reference code's way) 27.3 ms  -> 23.7x;
//   std::regex after an rfind("</think>") strip (a stronger reference)  20.9 ms  -> 18.2x;
//   locate_answer alone (text/answer.hpp) is 0.56 ms of the 1.15 ms.
#include "gvla/planning/path_parser.hpp"

#include <benchmark/benchmark.h>

#include <charconv>
#include <cstdio>
#include <random>
#include <regex>
#include <string>
#include <vector>

namespace {

std::string fixed(double v, int decimals) {
  char buf[32];
  auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed, decimals);
  return std::string(buf, r.ptr);
}

std::string reasoning(std::mt19937& rng) {
  static const char* words[] = {"Close Gripper", "Open Gripper", "Grasp", "the cube", "move above", "then lower to",
                                "the obstacle at", "clearance of", "approach", "lift"};
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::string s = "<think>\nOkay, let me plan the trajectory. ";
  while (s.size() < 1500) {
    s += words[rng() % 10];
    s += ' ';
    if (rng() % 2) s += "(" + fixed(u(rng), 2) + ", " + fixed(u(rng), 2) + ", " + fixed(u(rng), 2) + ") ";
    else s += fixed(u(rng) * 10, 3) + " cm, ";
    if (rng() % 7 == 0) s += "\nWait, maybe I should Open Gripper first. ";
  }
  return s + "\n</think>\n\n";
}

struct corpus {
  std::vector<std::string> answers;
  std::size_t bytes{0};
};

const corpus& data() {
  static const corpus c = [] {
    corpus out;
    std::mt19937 rng{42};
    std::uniform_real_distribution<double> u(0.0, 1.0);
    static const char* actions[] = {"Open Gripper", "Close Gripper", "Grasp"};
    for (int i = 0; i < 1000; ++i) {
      std::string a;
      if (rng() % 100 < 42) a += reasoning(rng);
      else if (rng() % 2) a += "Here is the trajectory for the task.\n";
      a += "<ans>[";
      const int n = 1 + static_cast<int>(rng() % 20);
      for (int k = 0; k < n; ++k) {
        if (k) a += ", ";
        a += "(" + fixed(u(rng), 2 + static_cast<int>(rng() % 2)) + ", " + fixed(u(rng), 2) + ", " + fixed(u(rng), 2) + ")";
        if (rng() % 3 == 0) a += std::string(", <action>") + actions[rng() % 3] + "</action>";
      }
      a += "]</ans>";
      if (rng() % 4 == 0) a += "\nThis path avoids the obstacle and keeps the gripper open until the grasp.";
      out.bytes += a.size();
      out.answers.push_back(std::move(a));
    }
    return out;
  }();
  return c;
}

/// The reference, as the public code does it: a greedy `<ans>(.*)</ans>` regex over the
/// whole text, then a tuple-or-action regex over the body, numbers by std::stod. With
/// `strip_first`, the text up to the last `</think>` is dropped by `rfind` first (a
/// stronger reference: the regex never sees the reasoning). Both are exact on this data
/// (the reasoning holds no <ans> tag).
bool regex_parse(const std::string& text, gvla::unit_path& out, bool strip_first = false) {
  static const std::regex ans(R"(<ans>([\s\S]*)</ans>)");
  static const std::regex tok(R"(\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)|<action>\s*([^<]*?)\s*</action>)");
  out.clear();
  const std::size_t t = strip_first ? text.rfind("</think>") : std::string::npos;
  const std::string rest = t == std::string::npos ? text : text.substr(t + 8);
  std::smatch m;
  if (!std::regex_search(rest, m, ans)) return false;
  const std::string body = m[1].str();
  for (auto it = std::sregex_iterator(body.begin(), body.end(), tok); it != std::sregex_iterator(); ++it) {
    const auto& g = *it;
    if (g[1].matched) {
      out.push_back(gvla::path_step::point({std::stod(g[1].str()), std::stod(g[2].str()), std::stod(g[3].str())}));
    } else {
      const std::string a = g[4].str();
      if (a == "Open Gripper") out.push_back(gvla::path_step::act(gvla::gripper_action::open_gripper));
      else if (a == "Close Gripper") out.push_back(gvla::path_step::act(gvla::gripper_action::close_gripper));
      else if (a == "Grasp") out.push_back(gvla::path_step::act(gvla::gripper_action::grasp));
      else return false;
    }
  }
  return true;
}

bool exact() {
  gvla::unit_path ref;
  for (const auto& a : data().answers) {
    auto mine = gvla::parse_path(a);
    for (bool strip : {false, true}) {
      if (!mine || !regex_parse(a, ref, strip) || mine->steps.size() != ref.size()) return false;
      for (std::size_t i = 0; i < ref.size(); ++i)
        if (!mine->steps[i].same_as(ref[i])) return false;
    }
  }
  return true;
}

void BM_W7_gvla_parse_path(benchmark::State& st) {
  const auto& c = data();
  if (!exact()) {
    st.SkipWithError("gvla::parse_path and the regex reference disagree");
    return;
  }
  std::size_t steps = 0;
  for (auto _ : st) {
    for (const auto& a : c.answers) {
      auto r = gvla::parse_path(a);
      steps += r ? r->steps.size() : 0;
      benchmark::DoNotOptimize(r);
    }
  }
  st.counters["answers"] = 1000;
  st.counters["MB"] = static_cast<double>(c.bytes) / 1e6;
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * c.bytes));
  benchmark::DoNotOptimize(steps);
}

void BM_W7_regex_reference(benchmark::State& st) {
  const auto& c = data();
  gvla::unit_path out;
  for (auto _ : st) {
    for (const auto& a : c.answers) {
      benchmark::DoNotOptimize(regex_parse(a, out));
    }
  }
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * c.bytes));
}

void BM_W7_regex_after_strip(benchmark::State& st) {
  const auto& c = data();
  gvla::unit_path out;
  for (auto _ : st) {
    for (const auto& a : c.answers) {
      benchmark::DoNotOptimize(regex_parse(a, out, true));
    }
  }
  st.SetBytesProcessed(static_cast<std::int64_t>(st.iterations() * c.bytes));
}

}  // namespace

BENCHMARK(BM_W7_gvla_parse_path)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_W7_regex_reference)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_W7_regex_after_strip)->Unit(benchmark::kMillisecond);

namespace {
// The share of locate_answer (text/answer.hpp) in the gvla figure.
void BM_W7_locate_only(benchmark::State& st) {
  const auto& c = data();
  std::vector<gvla::parse_warning> w;
  for (auto _ : st) {
    for (const auto& a : c.answers) {
      w.clear();
      auto r = gvla::locate_answer(a, w);
      benchmark::DoNotOptimize(r);
    }
  }
}
}  // namespace
BENCHMARK(BM_W7_locate_only)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
