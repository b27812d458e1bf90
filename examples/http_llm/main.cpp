// SPDX-License-Identifier: Apache-2.0
// The pipeline with a real LLM behind an OpenAI-compatible server (llama.cpp's llama-server,
// vLLM, Ollama, ...) as the 3DAgent planner, on the built-in synthetic scene.
//
//   llama-server -m DeepSeek-R1-Distill-Qwen-7B-Q4_K_M.gguf --port 8080
//   gvla_example_http_llm --base-url http://127.0.0.1:8080 [--model NAME] [--dialect llama_cpp|vllm|openai]
//                         [--task "pick up the green block and put it on the red mat"] [--grammar]
//
// Without --base-url it explains itself and exits 0 (so CI can build and run it safely).
// The API key, when the server needs one, is read from $OPENAI_API_KEY at each request.
#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/http_llm.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/planning/grammar.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <cstdio>
#include <cstring>
#include <string>

int main(int argc, char** argv) {
  gvla::http_client_settings http;
  std::string task = "pick up the green block and put it on the red mat";
  bool grammar = false, have_server = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--base-url" && has_value) {
      http.base_url = argv[++i];
      have_server = true;
    } else if (a == "--model" && has_value) {
      http.model = argv[++i];
    } else if (a == "--task" && has_value) {
      task = argv[++i];
    } else if (a == "--dialect" && has_value) {
      const std::string d = argv[++i];
      http.dialect = d == "vllm" ? gvla::constraint_dialect::vllm
                     : d == "openai" ? gvla::constraint_dialect::openai
                                     : gvla::constraint_dialect::llama_cpp;
    } else if (a == "--grammar") {
      grammar = true;
    } else {
      std::fprintf(stderr, "usage: %s --base-url URL [--model NAME] [--dialect llama_cpp|vllm|openai] [--task TEXT] [--grammar]\n", argv[0]);
      return 2;
    }
  }
  if (!have_server) {
    std::printf("no --base-url given: nothing to run. Start an OpenAI-compatible server (llama.cpp, vLLM) and pass\n"
                "--base-url http://HOST:PORT [--model NAME] to plan with it on the built-in scene.\n");
    return 0;
  }

  const auto scene = gvla::sim::render(gvla::sim::scene_config::tabletop());
  const gvla::rgbd_view<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};
  gvla::pipeline<gvla::color_segmenter, gvla::openai_chat_client> p;  // antipodal grasps, no knowledge
  p.llm.settings = http;
  p.settings.plan.workspace_world = scene.suggested_workspace();
  p.settings.plan.planner.options.temperature = 0.0;
  p.settings.plan.planner.options.max_tokens = 4096;
  if (grammar) {  // constrain the answer to the path grammar (GBNF; the parser checks it anyway)
    if (http.dialect == gvla::constraint_dialect::openai) {
      std::fprintf(stderr, "--grammar needs a server that takes GBNF (--dialect llama_cpp or vllm)\n");
      return 2;
    }
    p.settings.plan.planner.options.constraint = gvla::path_constraint(gvla::output_constraint::kind::gbnf);
  }

  const auto r = p.run(frame, task);
  for (std::size_t i = 0; i < r.plan.attempts.size(); ++i) {
    const auto& a = r.plan.attempts[i];
    std::printf("--- attempt %zu ---\n%s\n", i + 1, a.answer ? a.answer->text.c_str() : "(no answer)");
    for (const auto& e : a.errors) std::printf("  error: %s\n", e.what().c_str());
  }
  for (const auto& t : r.timings) std::printf("%-9s %8.1f ms\n", std::string(to_string(t.which)).c_str(), t.seconds * 1e3);
  if (!r.ok()) {
    std::printf("failed at %s: %s\n", std::string(to_string(*r.failed_stage)).c_str(), r.failure->what().c_str());
    return 1;
  }
  for (const auto& w : r.trajectory_world->waypoints)
    std::printf("%-9s (%.3f, %.3f, %.3f) %s\n", std::string(to_string(w.kind)).c_str(), w.p_world.x(), w.p_world.y(),
                w.p_world.z(), w.gripper_closed ? "closed" : "open");
  return 0;
}
