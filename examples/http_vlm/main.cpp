// SPDX-License-Identifier: Apache-2.0
// A VLM behind an OpenAI-compatible server (vLLM, llama.cpp's llama-server with --mmproj,
// Ollama, OpenAI) locates the instruction's objects on a frame with the ASM prompt; the
// objects are printed as JSON (labels, roles, normalised and pixel points, the parser's
// warnings and the model's texts).
//
//   vllm serve Qwen/Qwen2.5-VL-7B-Instruct --port 8000
//   gvla_example_http_vlm --url http://127.0.0.1:8000 --model Qwen/Qwen2.5-VL-7B-Instruct
//                         --frame rgb.png --instruction "put the banana in the bowl"      (one line)
//
// Options: --frame F (an RGB PNG, or a camera JSON as io/frame.hpp reads it; without it the
// built-in synthetic scene), --dialect llama_cpp|vllm|openai, --constraint gbnf|json,
// --grid-1000 (a model answering on a 0..1000 grid), --max-side N (longest side sent, 0 =
// as is), --answers N (asks while the answer does not parse), --http-attempts N, --timeout S
// (the whole call). A failure prints {"error": {"category", "code", "name", "message"}} on
// stderr and exits 1; a usage error exits 2. The API key, when the server needs one, is read
// from $OPENAI_API_KEY at each request.
#include "gvla/backends/http_vision.hpp"
#include "gvla/io/frame.hpp"
#include "gvla/io/png.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <optional>
#include <string>
#include <string_view>

namespace {

constexpr auto replace_invalid = nlohmann::json::error_handler_t::replace;

int fail(const gvla::error& e) {
  nlohmann::json j{{"category", e.code.category().name()}, {"code", e.code.value()}, {"name", e.code.message()},
                   {"message", e.message}};
  if (e.offset) j["offset"] = *e.offset;
  if (e.index) j["index"] = *e.index;
  std::fprintf(stderr, "%s\n", nlohmann::json{{"error", j}}.dump(-1, ' ', false, replace_invalid).c_str());
  return 1;
}

int usage(const char* argv0, const std::string& why) {
  nlohmann::json j{{"error", {{"category", "gvla.example"}, {"code", 2}, {"name", "usage"}, {"message", why}}}};
  std::fprintf(stderr, "%s\nusage: %s --url URL [--model M] --instruction TEXT [--frame rgb.png|camera.json]\n"
               "       [--dialect llama_cpp|vllm|openai] [--constraint gbnf|json] [--grid-1000] [--max-side N]\n"
               "       [--answers N] [--http-attempts N] [--timeout S]\n",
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
  bool have_url = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    static constexpr std::string_view takes_value[] = {"--url",    "--model",     "--instruction", "--frame",
                                                       "--dialect", "--constraint", "--max-side",   "--answers",
                                                       "--http-attempts", "--timeout"};
    if (std::find(std::begin(takes_value), std::end(takes_value), a) == std::end(takes_value) && a != "--grid-1000")
      return usage(argv[0], "unknown argument " + a);
    if (a != "--grid-1000" && i + 1 >= argc) return usage(argv[0], "missing value after " + a);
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
    } else if (a == "--grid-1000") {
      s.parse.coordinates = gvla::asm_coordinates::grid_1000;
    } else if (a == "--max-side" || a == "--answers" || a == "--http-attempts") {
      const auto n = number<int>(argv[++i]);
      if (!n) return usage(argv[0], a + " takes a whole number");
      (a == "--max-side" ? s.max_image_side : a == "--answers" ? s.max_answer_attempts : s.http.max_attempts) = *n;
    } else if (a == "--timeout") {
      const auto t = number<double>(argv[++i]);
      if (!t) return usage(argv[0], "--timeout takes seconds");
      s.http.call_timeout_s = *t;
    }
  }
  if (!have_url) return usage(argv[0], "--url is required (an OpenAI-compatible server, e.g. http://127.0.0.1:8000)");
  if (instruction.empty()) return usage(argv[0], "--instruction is required");
  if (auto ok = s.validate(); !ok) return fail(ok.error());

  gvla::image<gvla::rgb8> rgb;
  std::string source = frame_path;
  if (frame_path.empty()) {
    rgb = gvla::sim::render(gvla::sim::scene_config::tabletop(320, 240)).rgb;
    source = "built-in synthetic scene";
  } else if (frame_path.ends_with(".json")) {
    auto f = gvla::io::load_frame(frame_path);
    if (!f) return fail(f.error());
    rgb = std::move(f->rgb);
  } else {
    auto img = gvla::io::read_png_rgb8(frame_path, {.drop_alpha = true, .expand_gray = true});
    if (!img) return fail(img.error());
    rgb = std::move(*img);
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
