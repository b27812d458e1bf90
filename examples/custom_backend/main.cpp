// SPDX-License-Identifier: Apache-2.0
// Plugging your own models into the pipeline: a segmenter and an LLM are plain classes
// with one const member function each (the concepts in perception/concepts.hpp and
// llm/concepts.hpp). Replace their bodies with calls to your VLM + SAM and your LLM.
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <cstdio>
#include <string>

// A segmenter: one mask per object it finds. Here: "green-dominant pixels are the target,
// red-dominant pixels are the destination"; a real one runs a VLM + SAM on `rgb`.
struct my_segmenter {
  gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8> rgb, std::string_view) const {
    gvla::object_mask green{"green block", gvla::object_role::target, 0.9, gvla::image<std::uint8_t>(rgb.width(), rgb.height())};
    gvla::object_mask red{"red mat", gvla::object_role::other, 0.9, gvla::image<std::uint8_t>(rgb.width(), rgb.height())};
    for (int y = 0; y < rgb.height(); ++y)
      for (int x = 0; x < rgb.width(); ++x) {
        const gvla::rgb8 c = rgb(x, y);
        green.mask(x, y) = c.g > 2 * c.r && c.g > 2 * c.b ? 255 : 0;
        red.mask(x, y) = c.r > 3 * c.g && c.r > 3 * c.b ? 255 : 0;
      }
    return std::vector<gvla::object_mask>{std::move(green), std::move(red)};
  }
};
static_assert(gvla::segmenter<my_segmenter>, "my_segmenter must model gvla::segmenter");

// An LLM: chat messages in, text out. Here: read the target's first point from the prompt's
// scene block ("[green block (target), (x, y, z), ...]") and answer a lift in the paper's format.
struct my_llm {
  gvla::result<gvla::completion> complete(std::span<const gvla::chat_message> msgs, const gvla::completion_options&) const {
    const std::string& prompt = msgs.back().content;
    const auto at = prompt.find("(target), (");
    double x = 0, y = 0, z = 0;
    if (at == std::string::npos || std::sscanf(prompt.c_str() + at + 10, "(%lf, %lf, %lf)", &x, &y, &z) != 3)
      return gvla::make_error(gvla::backend_errc::bad_response, "no target in the prompt");
    char ans[256];
    std::snprintf(ans, sizeof ans, "<ans>[(%.3f, %.3f, %.3f), (%.3f, %.3f, %.3f), <action>Grasp</action>, (%.3f, %.3f, %.3f)]</ans>",
                  x, y, z + 0.2, x, y, z, x, y, z + 0.3);
    return gvla::completion{ans, "", gvla::finish_reason::stop, {}};
  }
};
static_assert(gvla::llm_backend<my_llm>, "my_llm must model gvla::llm_backend");

int main() {
  const auto scene = gvla::sim::render(gvla::sim::scene_config::tabletop());
  const gvla::rgbd_view<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};
  gvla::pipeline<my_segmenter, my_llm> p;  // antipodal grasps, no knowledge, no refiner: the defaults
  p.settings.plan.workspace_world = scene.suggested_workspace();
  const auto r = p.run(frame, "lift the green block");
  if (!r.ok()) {
    std::printf("failed at %s: %s\n", std::string(to_string(*r.failed_stage)).c_str(), r.failure->what().c_str());
    return 1;
  }
  for (const auto& w : r.trajectory_world->waypoints)
    std::printf("%-9s (%.3f, %.3f, %.3f) %s\n", std::string(to_string(w.kind)).c_str(), w.p_world.x(), w.p_world.y(),
                w.p_world.z(), w.gripper_closed ? "closed" : "open");
  return 0;
}
