// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `color_segmenter`: the embedded default `segmenter`. A baseline, not a model:
/// colour words in the instruction ("pick up the green block and put it on the red mat")
/// become HSV-threshold masks, one segment per coloured object phrase.
///
/// How it reads the instruction (lower-cased, split on non-letters):
///  - every colour word of `colors` starts a phrase; the phrase's label is the colour
///    and the next word that is not a colour, an article or a filler ("coloured",
///    "colored", "one", "small", "big", "large", "little"), e.g. "green block";
///  - roles: the first phrase is the `target`; a phrase with "avoid", "around",
///    "obstacle", "without" or "past" among the 3 words before it is an `obstacle`;
///    every other phrase is `other` (a destination such as a mat or a bowl);
///  - the same label twice is one segment.
///
/// How it segments: a pixel matches a colour when its hue is within `hue_tolerance_deg`
/// of the colour's hue and its saturation and value are at least `min_saturation` and
/// `min_value` (HSV in [0, 360) x [0, 1] x [0, 1]). The segment is the largest
/// 4-connected component of matching pixels; components smaller than `min_pixels` do
/// not count. Score = the component's share of all matching pixels.
///
/// Errors: `perception_errc::empty_query` (blank instruction), `perception_errc::no_segments`
/// (no colour word, or no colour found in the image; the message names the phrases).
/// A phrase whose colour is absent while others are found is not returned (the segmenter
/// is stateless); the pipeline then reports the missing target.
///
/// Thread-safety: const and stateless; safe to call from several threads.

#include "gvla/core/image.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/perception/object_mask.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief A named colour for the colour segmenter.
struct named_color {
  std::string name;     ///< the word in instructions, lower case
  double hue_deg{0.0};  ///< [0, 360)
};

/// @brief HSV of an RGB pixel: hue in degrees [0, 360), saturation and value in [0, 1].
struct hsv {
  double h{0}, s{0}, v{0};
};

[[nodiscard]] inline hsv to_hsv(const rgb8& c) noexcept {
  const double r = c.r / 255.0, g = c.g / 255.0, b = c.b / 255.0;
  const double mx = std::max({r, g, b}), mn = std::min({r, g, b}), d = mx - mn;
  hsv out;
  out.v = mx;
  out.s = mx > 0 ? d / mx : 0.0;
  if (d <= 0) return out;
  double h = 0;
  if (mx == r)
    h = std::fmod((g - b) / d, 6.0);
  else if (mx == g)
    h = (b - r) / d + 2.0;
  else
    h = (r - g) / d + 4.0;
  h *= 60.0;
  if (h < 0) h += 360.0;
  out.h = h;
  return out;
}

/// @brief Settings of the colour segmenter.
struct color_segmenter_settings {
  /// The colours known, at least one; each name non-empty, each hue in [0, 360).
  std::vector<named_color> colors{{"red", 0.0},    {"orange", 28.0}, {"yellow", 55.0}, {"green", 125.0},
                                  {"cyan", 185.0}, {"blue", 225.0},  {"purple", 275.0}, {"pink", 320.0}};
  double hue_tolerance_deg{18.0};  ///< half width of a colour's hue band, degrees, in (0, 180]
  double min_saturation{0.45};     ///< [0, 1]
  double min_value{0.20};          ///< [0, 1]
  std::size_t min_pixels{30};      ///< smallest component that counts, pixels (>= 1)

  /// @brief Nothing, or `backend_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = backend_errc::invalid_settings;
    if (colors.empty()) return setting_error(code, "color_segmenter_settings::colors", "must not be empty", colors.size());
    for (std::size_t i = 0; i < colors.size(); ++i) {
      const std::string at = "color_segmenter_settings::colors[" + std::to_string(i) + "]";
      if (colors[i].name.empty()) return setting_error(code, at + ".name", "must not be empty", colors[i].name);
      if (!(colors[i].hue_deg >= 0.0 && colors[i].hue_deg < 360.0))
        return setting_error(code, at + ".hue_deg", "must be in [0, 360)", colors[i].hue_deg);
    }
    if (!(hue_tolerance_deg > 0.0 && hue_tolerance_deg <= 180.0))
      return setting_error(code, "color_segmenter_settings::hue_tolerance_deg", "must be in (0, 180]", hue_tolerance_deg);
    if (!(min_saturation >= 0.0 && min_saturation <= 1.0))
      return setting_error(code, "color_segmenter_settings::min_saturation", "must be in [0, 1]", min_saturation);
    if (!(min_value >= 0.0 && min_value <= 1.0))
      return setting_error(code, "color_segmenter_settings::min_value", "must be in [0, 1]", min_value);
    if (min_pixels < 1) return setting_error(code, "color_segmenter_settings::min_pixels", "must be >= 1", min_pixels);
    return {};
  }
};

namespace detail {

[[nodiscard]] inline std::vector<std::string> words_of(std::string_view text) {
  std::vector<std::string> out;
  std::string cur;
  for (const char ch : text) {
    const auto u = static_cast<unsigned char>(ch);
    if (std::isalpha(u)) {
      cur += static_cast<char>(std::tolower(u));
    } else if (!cur.empty()) {
      out.push_back(std::move(cur));
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(std::move(cur));
  return out;
}

[[nodiscard]] inline double hue_distance(double a, double b) noexcept {
  const double d = std::fabs(a - b);
  return std::min(d, 360.0 - d);
}

}  // namespace detail

/// @brief A colour phrase found in an instruction.
struct color_phrase {
  std::string label;     ///< e.g. "green block"
  std::size_t color{0};  ///< index into the settings' colours
  object_role role{object_role::other};
};

/// @brief The embedded default segmenter (see the file doc). Models `segmenter`.
class color_segmenter {
 public:
  color_segmenter_settings settings{};

  /// @brief The colour phrases of an instruction, in order, with their roles.
  [[nodiscard]] std::vector<color_phrase> phrases(std::string_view instruction) const {
    static constexpr std::array<std::string_view, 13> filler{"the", "a",     "an",    "coloured", "colored",
                                                              "one", "small", "big",   "large",    "little",
                                                              "of",  "that",  "which"};
    static constexpr std::array<std::string_view, 5> avoid{"avoid", "around", "obstacle", "without", "past"};
    const auto words = detail::words_of(instruction);
    std::vector<color_phrase> out;
    for (std::size_t i = 0; i < words.size(); ++i) {
      const auto ci = color_index(words[i]);
      if (!ci) continue;
      std::string label = words[i];
      for (std::size_t j = i + 1; j < words.size(); ++j) {
        if (color_index(words[j])) break;
        if (std::find(filler.begin(), filler.end(), words[j]) != filler.end()) continue;
        label += " " + words[j];
        break;
      }
      if (std::any_of(out.begin(), out.end(), [&](const color_phrase& p) { return p.label == label; })) continue;
      object_role role = out.empty() ? object_role::target : object_role::other;
      for (std::size_t back = 1; back <= 3 && back <= i; ++back)
        if (std::find(avoid.begin(), avoid.end(), words[i - back]) != avoid.end()) role = object_role::obstacle;
      out.push_back({std::move(label), *ci, role});
    }
    // A target named after an obstacle phrase: the first non-obstacle phrase is the target.
    if (!out.empty() && out.front().role == object_role::obstacle) {
      for (auto& p : out)
        if (p.role != object_role::obstacle) {
          p.role = object_role::target;
          break;
        }
    }
    return out;
  }

  /// @brief One segment per colour phrase whose colour is in the image.
  [[nodiscard]] result<std::vector<gvla::object_mask>> segment(image_view<rgb8> rgb, std::string_view instruction) const {
    if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
    if (instruction.find_first_not_of(" \t\r\n") == std::string_view::npos)
      return make_error(perception_errc::empty_query, "the instruction is empty");
    if (rgb.empty()) return make_error(core_errc::empty_input, "the RGB image is empty");
    const auto ph = phrases(instruction);
    if (ph.empty())
      return make_error(perception_errc::no_segments, "the instruction names no colour the colour segmenter knows");
    std::vector<gvla::object_mask> out;
    std::string missing;
    for (const auto& p : ph) {
      auto s = segment_color(rgb, p);
      if (s) {
        out.push_back(std::move(*s));
      } else {
        missing += (missing.empty() ? "" : ", ") + p.label;
      }
    }
    if (out.empty())
      return make_error(perception_errc::no_segments, "no pixels of the named colours (" + missing + ")");
    return out;
  }

 private:
  [[nodiscard]] std::optional<std::size_t> color_index(std::string_view word) const {
    for (std::size_t i = 0; i < settings.colors.size(); ++i)
      if (settings.colors[i].name == word) return i;
    return std::nullopt;
  }

  [[nodiscard]] std::optional<gvla::object_mask> segment_color(image_view<rgb8> rgb, const color_phrase& p) const {
    const int W = rgb.width(), H = rgb.height();
    const double hue = settings.colors[p.color].hue_deg;
    image<std::uint8_t> match(W, H, 0);
    std::size_t total = 0;
    for (int y = 0; y < H; ++y) {
      const rgb8* row = rgb.row(y);
      for (int x = 0; x < W; ++x) {
        const hsv c = to_hsv(row[x]);
        if (c.s >= settings.min_saturation && c.v >= settings.min_value &&
            detail::hue_distance(c.h, hue) <= settings.hue_tolerance_deg) {
          match(x, y) = 1;
          ++total;
        }
      }
    }
    if (total < settings.min_pixels) return std::nullopt;
    // Largest 4-connected component (iterative flood fill with an explicit stack).
    image<std::int32_t> comp(W, H, -1);
    std::vector<std::int32_t> stack;
    std::int32_t best = -1;
    std::size_t best_size = 0, next = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        if (!match(x, y) || comp(x, y) >= 0) continue;
        const auto id = static_cast<std::int32_t>(next++);
        std::size_t size = 0;
        stack.assign(1, y * W + x);
        comp(x, y) = id;
        while (!stack.empty()) {
          const std::int32_t i = stack.back();
          stack.pop_back();
          ++size;
          const int cx = i % W, cy = i / W;
          const int nx[4] = {cx - 1, cx + 1, cx, cx}, ny[4] = {cy, cy, cy - 1, cy + 1};
          for (int k = 0; k < 4; ++k) {
            if (nx[k] < 0 || ny[k] < 0 || nx[k] >= W || ny[k] >= H) continue;
            if (!match(nx[k], ny[k]) || comp(nx[k], ny[k]) >= 0) continue;
            comp(nx[k], ny[k]) = id;
            stack.push_back(ny[k] * W + nx[k]);
          }
        }
        if (size > best_size) {
          best_size = size;
          best = id;
        }
      }
    if (best_size < settings.min_pixels) return std::nullopt;
    gvla::object_mask s;
    s.label = p.label;
    s.role = p.role;
    s.score = static_cast<double>(best_size) / static_cast<double>(total);
    s.mask = image<std::uint8_t>(W, H, 0);
    for (std::size_t i = 0; i < s.mask.storage().size(); ++i) s.mask.storage()[i] = comp.storage()[i] == best ? 1 : 0;
    return s;
  }
};
static_assert(segmenter<color_segmenter>, "color_segmenter must model gvla::segmenter");

}  // namespace gvla
