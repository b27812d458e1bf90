// SPDX-License-Identifier: Apache-2.0
#pragma once

// Ground-truth backends of the point front end on the synthetic scene: a mask predictor that
// answers the label region under the first positive click, and the ASM text a VLM would
// answer for a list of the scene's objects (three interior points each).

#include "gvla/perception/mask_predictor.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace gvla_test {

struct gt_label_predictor {
  const gvla::image<std::uint8_t>* labels{nullptr};

  [[nodiscard]] gvla::result<std::vector<gvla::scored_mask>> predict(const gvla::mask_frame& f,
                                                                     const gvla::mask_prompt& q) const {
    for (const auto& c : q.clicks) {
      if (!c.positive) continue;
      const std::uint8_t want = (*labels)(static_cast<int>(c.px.x() + 0.5), static_cast<int>(c.px.y() + 0.5));
      gvla::scored_mask m{gvla::image<std::uint8_t>(f.rgb.width(), f.rgb.height(), 0), 0.95};
      for (int y = 0; y < f.rgb.height(); ++y)
        for (int x = 0; x < f.rgb.width(); ++x) m.mask(x, y) = (*labels)(x, y) == want ? 1 : 0;
      std::vector<gvla::scored_mask> out;
      out.push_back(std::move(m));
      return out;
    }
    return gvla::make_error(gvla::perception_errc::bad_feedback, "no positive click");
  }
};
static_assert(gvla::mask_predictor<gt_label_predictor>);

/// Three pixels deep inside object `i`'s label region (every pixel within 3 px has the label).
[[nodiscard]] inline std::vector<Eigen::Vector2d> interior_pixels(const gvla::sim::scene& s, std::size_t i) {
  const auto want = static_cast<std::uint8_t>(i + 1);
  std::vector<Eigen::Vector2d> inside;
  const int r = 3;
  for (int y = r; y < s.labels.height() - r; ++y)
    for (int x = r; x < s.labels.width() - r; ++x) {
      bool all = true;
      for (int dy = -r; dy <= r && all; ++dy)
        for (int dx = -r; dx <= r && all; ++dx) all = s.labels(x + dx, y + dy) == want;
      if (all) inside.emplace_back(x, y);
    }
  if (inside.empty()) return {};
  return {inside[inside.size() / 4], inside[inside.size() / 2], inside[3 * inside.size() / 4]};
}

/// The ASM answer naming `objects` (indices into the scene's objects), as a VLM would write it.
[[nodiscard]] inline std::string asm_text_for(const gvla::sim::scene& s, const std::vector<std::size_t>& objects) {
  std::string out = "<ans>[";
  for (std::size_t k = 0; k < objects.size(); ++k) {
    if (k) out += ", ";
    out += "[" + s.config.objects[objects[k]].label;
    for (const auto& px : interior_pixels(s, objects[k])) {
      const Eigen::Vector2d n = gvla::pixel_to_normalized(px, s.rgb.width(), s.rgb.height());
      char buf[64];
      std::snprintf(buf, sizeof buf, ", (%.3f, %.3f)", n.x(), n.y());
      out += buf;
    }
    out += "]";
  }
  return out + "]</ans>";
}

}  // namespace gvla_test
