// SPDX-License-Identifier: Apache-2.0
// A VLM behind an OpenAI-compatible server (vLLM, llama.cpp's llama-server with --mmproj,
// Ollama, OpenAI) as the paper's front end. With the embedded region-growing mask predictor
// (backends/region_predictor.hpp) in the build, the whole pipeline runs on the frame:
//   gvla::pipeline<gvla::point_front_end<gvla::openai_vision_locator, gvla::region_grow_predictor>,
//                  gvla::openai_chat_client>
// (VLM points -> masks -> lift -> plan with the same server, or --llm-url -> grasp) and the
// report is printed as JSON. With --locate-only (or without that predictor) the VLM only
// locates the instruction's objects: labels, roles, normalised and pixel points, the
// parser's warnings and the model's texts.
//
//   vllm serve Qwen/Qwen2.5-VL-7B-Instruct --port 8000
//   gvla_example_http_vlm --url http://127.0.0.1:8000 --model Qwen/Qwen2.5-VL-7B-Instruct
//                         --frame camera.json --instruction "put the banana in the bowl"  (one line)
//
// Options: --frame F (an RGB PNG, or a camera JSON as io/frame.hpp reads it, which the
// pipeline needs for depth; without it the built-in synthetic scene), --locate-only,
// --llm-url URL / --llm-model M (the planner's server, default the VLM's),
// --dialect llama_cpp|vllm|openai, --constraint gbnf|json,
// --grid-1000 (a model answering on a 0..1000 grid), --max-side N (longest side sent, 0 =
// as is), --answers N (asks while the answer does not parse), --http-attempts N, --timeout S
// (the whole call), --ca-file PEM (an https:// server's CA, else the system's trust store). A failure prints {"error": {"category", "code", "name", "message"}} on
// stderr and exits 1; a usage error exits 2. The API key, when the server needs one, is read
// from $OPENAI_API_KEY at each request.
#include "gvla/backends/http_vision.hpp"
#include "gvla/io/frame.hpp"
#include "gvla/io/png.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include "gvla/backends/region_predictor.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <optional>
#include <string>
#include <string_view>

namespace {

constexpr auto replace_invalid = nlohmann::json::error_handler_t::replace;

nlohmann::json error_json(const gvla::error& e) {
  nlohmann::json j{{"category", e.code.category().name()}, {"code", e.code.value()}, {"name", e.code.message()},
                   {"message", e.message}};
  if (e.offset) j["offset"] = *e.offset;
  if (e.index) j["index"] = *e.index;
  return j;
}

int fail(const gvla::error& e) {
  std::fprintf(stderr, "%s\n", nlohmann::json{{"error", error_json(e)}}.dump(-1, ' ', false, replace_invalid).c_str());
  return 1;
}

nlohmann::json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

/// The pipeline's report, in short: the located objects, the VLM's texts, the plan, the grasp.
nlohmann::json report_json(const gvla::pipeline_report& r) {
  nlohmann::json j{{"instruction", r.instruction}, {"ok", r.ok()}};
  if (r.failed_stage) {
    j["failed_stage"] = std::string(gvla::to_string(*r.failed_stage));
    j["failed_step"] = std::string(r.failure->step);
    j["failure"] = error_json(r.failure->error);
  }
  j["located"] = nlohmann::json::array();
  for (const auto& lp : r.perception.located) {
    nlohmann::json px = nlohmann::json::array();
    for (const auto& p : lp.points_px) px.push_back({p.x(), p.y()});
    j["located"].push_back({{"label", lp.label}, {"role", std::string(gvla::to_string(lp.role))}, {"points_px", px}});
  }
  j["vlm_texts"] = r.perception.texts;
  j["perception_warnings"] = r.perception.warnings;
  j["objects"] = nlohmann::json::array();
  for (const auto& o : r.lifted.objects)
    j["objects"].push_back({{"label", o.label}, {"role", std::string(gvla::to_string(o.role))}, {"points", o.points_world.size()}});
  j["plan_attempts"] = r.plan.attempts.size();
  if (r.plan.path) {
    nlohmann::json steps = nlohmann::json::array();
    for (const auto& st : r.plan.path->path_world)
      steps.push_back(st.is_point() ? nlohmann::json{{"point", vec(st.p_world)}}
                                    : nlohmann::json{{"action", std::string(gvla::to_string(st.action))}});
    j["path_world"] = steps;
  }
  if (const auto chosen = r.grasp.chosen()) j["grasp_tcp_world"] = vec(chosen->tcp_world());
  if (r.trajectory_world) {
    j["waypoints"] = nlohmann::json::array();
    for (const auto& w : r.trajectory_world->waypoints)
      j["waypoints"].push_back({{"kind", std::string(gvla::to_string(w.kind))}, {"p_world", vec(w.p_world)},
                                {"gripper", w.gripper_closed ? "closed" : "open"}});
  }
  return j;
}

int usage(const char* argv0, const std::string& why) {
  nlohmann::json j{{"error", {{"category", "gvla.example"}, {"code", 2}, {"name", "usage"}, {"message", why}}}};
  std::fprintf(stderr, "%s\nusage: %s --url URL [--model M] --instruction TEXT [--frame rgb.png|camera.json]\n"
               "       [--locate-only] [--llm-url URL] [--llm-model M] [--dialect llama_cpp|vllm|openai] [--constraint gbnf|json] [--grid-1000] [--max-side N]\n"
               "       [--answers N] [--http-attempts N] [--timeout S] [--ca-file PEM]\n",
               j.dump(-1, ' ', false, replace_invalid).c_str(), argv0);
  return 2;
}

template <class T>
std::optional<T> number(const std::string& s) {
  T v{};
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc{} || r.ptr != s.data() + s.size()) return std::nullopt;
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  gvla::vision_locator_settings s;
  s.max_tokens = 1024;
  std::string instruction, frame_path;
  std::optional<std::string> llm_url, llm_model;
  bool have_url = false, locate_only = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    static constexpr std::string_view takes_value[] = {"--url",    "--model",     "--instruction", "--frame",
                                                       "--dialect", "--constraint", "--max-side",   "--answers",
                                                       "--http-attempts", "--timeout", "--llm-url", "--llm-model", "--ca-file"};
    const bool flag = a == "--grid-1000" || a == "--locate-only";
    if (std::find(std::begin(takes_value), std::end(takes_value), a) == std::end(takes_value) && !flag)
      return usage(argv[0], "unknown argument " + a);
    if (!flag && i + 1 >= argc) return usage(argv[0], "missing value after " + a);
    if (a == "--url") {
      s.http.base_url = argv[++i];
      have_url = true;
    } else if (a == "--model") {
      s.http.model = argv[++i];
    } else if (a == "--instruction") {
      instruction = argv[++i];
    } else if (a == "--frame") {
      frame_path = argv[++i];
    } else if (a == "--dialect") {
      const std::string d = argv[++i];
      if (d == "llama_cpp") s.http.dialect = gvla::constraint_dialect::llama_cpp;
      else if (d == "vllm") s.http.dialect = gvla::constraint_dialect::vllm;
      else if (d == "openai") s.http.dialect = gvla::constraint_dialect::openai;
      else return usage(argv[0], "--dialect must be llama_cpp, vllm or openai");
    } else if (a == "--constraint") {
      const std::string c = argv[++i];
      if (c == "gbnf") s.constraint = gvla::output_constraint::kind::gbnf;
      else if (c == "json") s.constraint = gvla::output_constraint::kind::json_schema;
      else return usage(argv[0], "--constraint must be gbnf or json");
    } else if (a == "--locate-only") {
      locate_only = true;
    } else if (a == "--llm-url") {
      llm_url = argv[++i];
    } else if (a == "--llm-model") {
      llm_model = argv[++i];
    } else if (a == "--grid-1000") {
      s.parse.coordinates = gvla::asm_coordinates::grid_1000;
    } else if (a == "--max-side" || a == "--answers" || a == "--http-attempts") {
      const auto n = number<int>(argv[++i]);
      if (!n) return usage(argv[0], a + " takes a whole number");
      (a == "--max-side" ? s.max_image_side : a == "--answers" ? s.max_answer_attempts : s.http.max_attempts) = *n;
    } else if (a == "--ca-file") {
      s.http.tls_ca_file = argv[++i];
    } else if (a == "--timeout") {
      const auto t = number<double>(argv[++i]);
      if (!t) return usage(argv[0], "--timeout takes seconds");
      s.http.call_timeout_s = *t;
    }
  }
  if (!have_url) return usage(argv[0], "--url is required (an OpenAI-compatible server, e.g. http://127.0.0.1:8000)");
  if (instruction.empty()) return usage(argv[0], "--instruction is required");
  if (auto ok = s.validate(); !ok) return fail(ok.error());

  // The frame: the built-in scene, a camera JSON (colour and depth), or a colour PNG.
  std::optional<gvla::sim::scene> scene;
  std::optional<gvla::io::loaded_frame> loaded;
  gvla::image<gvla::rgb8> png;
  std::string source = frame_path;
  if (frame_path.empty()) {
    scene = gvla::sim::render(gvla::sim::scene_config::tabletop(320, 240));
    source = "built-in synthetic scene";
  } else if (frame_path.ends_with(".json")) {
    auto f = gvla::io::load_frame(frame_path);
    if (!f) return fail(f.error());
    loaded = std::move(*f);
  } else {
    auto img = gvla::io::read_png_rgb8(frame_path, {.drop_alpha = true, .expand_gray = true});
    if (!img) return fail(img.error());
    png = std::move(*img);
  }
  const gvla::image<gvla::rgb8>& rgb = scene ? scene->rgb : loaded ? loaded->rgb : png;

  if (!locate_only) {
    if (!scene && !loaded) return usage(argv[0], "the pipeline needs depth: give --frame camera.json (or --locate-only)");
    gvla::http_client_settings planner_http = s.http;
    if (llm_url) planner_http.base_url = *llm_url;
    if (llm_model) planner_http.model = *llm_model;
    using front_end = gvla::point_front_end<gvla::openai_vision_locator, gvla::region_grow_predictor>;
    gvla::pipeline<front_end, gvla::openai_chat_client> p;
    p.segmenter.locator.settings = s;
    p.llm.settings = planner_http;
    p.settings.plan.planner.options.temperature = 0.0;
    p.settings.plan.planner.options.max_tokens = 4096;
    if (scene) p.settings.plan.workspace_world = scene->suggested_workspace();
    const gvla::rgbd_view<float> frame = scene ? gvla::rgbd_view<float>{scene->rgb.view(), scene->depth_view_m(), scene->cam}
                                               : loaded->view();
    const auto r = p.run(frame, instruction);
    nlohmann::json out = report_json(r);
    out["frame"] = {{"source", source}, {"width", rgb.width()}, {"height", rgb.height()}};
    std::printf("%s\n", out.dump(2, ' ', false, replace_invalid).c_str());
    if (!r.ok()) return fail(r.failure->error);
    return 0;
  }

  const gvla::openai_vision_locator vlm(s);
  auto answer = vlm.locate_objects(rgb.view(), instruction);
  if (!answer) return fail(answer.error());
  nlohmann::json out;
  out["frame"] = {{"source", source}, {"width", rgb.width()}, {"height", rgb.height()}};
  out["instruction"] = instruction;
  out["objects"] = nlohmann::json::array();
  for (const auto& o : answer->objects) {
    nlohmann::json pn = nlohmann::json::array(), px = nlohmann::json::array();
    for (const auto& p : o.points_n) {
      pn.push_back({p.x(), p.y()});
      const Eigen::Vector2d q = gvla::normalized_to_pixel(p, rgb.width(), rgb.height());
      px.push_back({q.x(), q.y()});
    }
    out["objects"].push_back({{"label", o.label}, {"role", std::string(gvla::to_string(o.role))}, {"points_n", pn},
                              {"points_px", px}});
  }
  out["warnings"] = nlohmann::json::array();
  for (const auto& w : answer->warnings)
    out["warnings"].push_back({{"kind", std::string(gvla::to_string(w.kind))}, {"offset", w.offset}, {"message", w.message}});
  out["texts"] = answer->texts;
  std::printf("%s\n", out.dump(2, ' ', false, replace_invalid).c_str());
  return 0;
}
