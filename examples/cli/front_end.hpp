// SPDX-License-Identifier: Apache-2.0
#pragma once
// The point front end in the CLI: a locator from the command line (the user's clicks, a
// VLM's ASM text, a recorded VLM tape, optionally recorded to a tape), type-erased so that
// one pipeline type serves them all.
//
//   --points [LABEL=]U,V[;U,V...]   one object per option, repeatable (the first is the
//                                   target); pixels, or normalised with --normalised
//   --negative U,V[;U,V...]         negative clicks of the target
//   --vlm-text TEXT | --vlm-file F  an ASM answer ("<ans>[[cup, (0.41, 0.52), ...]]</ans>")
//   --vlm-tape F                    replay the locator answers recorded in F
//   --record-vlm F                  record the locator's answers to F

#include "cli.hpp"
#include "io_common.hpp"

#include "gvla/backends/fixed_locator.hpp"
#include "gvla/backends/record_replay.hpp"
#include "gvla/perception/mask_predictor.hpp"
#include "gvla/perception/perceive_stage.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace gvla::cli {

/// Any object locator behind one type.
struct any_locator {
  std::function<gvla::result<gvla::location_answer>(gvla::image_view<gvla::rgb8>, std::string_view)> fn;
  [[nodiscard]] gvla::result<gvla::location_answer> locate_objects(gvla::image_view<gvla::rgb8> rgb,
                                                                   std::string_view instruction) const {
    if (!fn) return gvla::make_error(gvla::perception_errc::no_points, "no locator");
    return fn(rgb, instruction);
  }
};
static_assert(gvla::object_locator<any_locator>);

/// True when the command line asks for the point front end.
[[nodiscard]] inline bool wants_point_front_end(const args& a) {
  return a.has("points") || a.has("vlm-text") || a.has("vlm-file") || a.has("vlm-tape");
}

/// "U,V;U,V" -> points; nothing (with `err`) on a malformed list.
[[nodiscard]] inline std::optional<std::vector<Eigen::Vector2d>> parse_point_list(const std::string& text, std::string& err) {
  std::vector<Eigen::Vector2d> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(';', start), text.size());
    const std::string item = text.substr(start, end - start);
    if (!item.empty()) {
      auto uv = parse_uv(item);
      if (!uv || !uv->allFinite()) {
        err = "a point must be 'u,v' (finite numbers), got " + gvla::cli::quoted_arg(item);
        return std::nullopt;
      }
      out.push_back(*uv);
    }
    if (end == text.size()) break;
    start = end + 1;
  }
  if (out.empty()) {
    err = "no point in " + gvla::cli::quoted_arg(text);
    return std::nullopt;
  }
  return out;
}

/// The locator the options name, for images of `width` x `height`. A usage problem is a
/// `core_errc::invalid_argument` error (reported as a usage error by the caller), points
/// off the image `perception_errc::bad_feedback`, an unreadable file or tape its I/O error.
[[nodiscard]] inline gvla::result<any_locator> make_locator(const args& a, int width, int height,
                                                            const std::string& default_label) {
  const int sources = (a.has("points") ? 1 : 0) + (a.has("vlm-text") ? 1 : 0) + (a.has("vlm-file") ? 1 : 0) +
                      (a.has("vlm-tape") ? 1 : 0);
  if (sources != 1)
    return gvla::make_error(gvla::core_errc::invalid_argument,
                            "give exactly one of --points, --vlm-text, --vlm-file and --vlm-tape");
  if (a.has("negative") && !a.has("points"))
    return gvla::make_error(gvla::core_errc::invalid_argument, "--negative goes with --points");
  any_locator loc;
  if (a.has("points")) {
    const bool normalised = a.has("normalised");
    gvla::location_answer ans;
    std::string err;
    const auto to_n = [&](const Eigen::Vector2d& p) -> gvla::result<Eigen::Vector2d> {
      if (normalised) {
        if (p.x() < 0 || p.x() > 1 || p.y() < 0 || p.y() > 1)
          return gvla::make_error(gvla::perception_errc::bad_feedback, "a normalised point outside [0, 1]");
        return p;
      }
      if (p.x() < 0 || p.y() < 0 || p.x() > width - 1 || p.y() > height - 1)
        return gvla::make_error(gvla::perception_errc::bad_feedback,
                                "a point off the " + std::to_string(width) + "x" + std::to_string(height) + " image");
      return gvla::pixel_to_normalized(p, width, height);
    };
    for (const std::string& spec : a.all("points")) {
      const auto eq = spec.find('=');
      gvla::located_object o;
      o.label = eq == std::string::npos ? (ans.objects.empty() ? default_label : "object " + std::to_string(ans.objects.size() + 1))
                                        : spec.substr(0, eq);
      if (std::all_of(o.label.begin(), o.label.end(), [](unsigned char ch) { return std::isspace(ch) != 0; }))
        return gvla::make_error(gvla::core_errc::invalid_argument, "--points: an empty label");
      if (std::any_of(o.label.begin(), o.label.end(), [](unsigned char ch) { return ch < 0x20 || ch == 0x7F; }))
        return gvla::make_error(gvla::core_errc::invalid_argument, "--points: a label with a control character");
      o.role = ans.objects.empty() ? gvla::object_role::target : gvla::object_role::other;
      auto pts = parse_point_list(eq == std::string::npos ? spec : spec.substr(eq + 1), err);
      if (!pts) return gvla::make_error(gvla::core_errc::invalid_argument, "--points: " + err);
      for (const auto& p : *pts) {
        auto n = to_n(p);
        if (!n) return gvla::forward_error(std::move(n.error()));
        o.points_n.push_back(*n);
      }
      for (const auto& other : ans.objects)
        if (other.points_n == o.points_n)
          return gvla::make_error(gvla::core_errc::invalid_argument,
                                  "--points: '" + other.label + "' and '" + o.label + "' have the same points");
      ans.objects.push_back(std::move(o));
    }
    if (a.has("negative")) {
      auto pts = parse_point_list(*a.get("negative"), err);
      if (!pts) return gvla::make_error(gvla::core_errc::invalid_argument, "--negative: " + err);
      for (const auto& p : *pts) {
        auto n = to_n(p);
        if (!n) return gvla::forward_error(std::move(n.error()));
        ans.objects[0].negatives_n.push_back(*n);
      }
    }
    gvla::fixed_locator fixed;
    fixed.answer = std::move(ans);
    loc.fn = [fixed](gvla::image_view<gvla::rgb8> rgb, std::string_view q) { return fixed.locate_objects(rgb, q); };
  } else if (a.has("vlm-text") || a.has("vlm-file")) {
    std::string text;
    if (a.has("vlm-text")) {
      text = *a.get("vlm-text");
    } else {
      auto bytes = read_input(*a.get("vlm-file"));
      if (!bytes) return gvla::forward_error(std::move(bytes.error()));
      text = std::move(*bytes);
    }
    gvla::asm_text_locator vlm{std::move(text), {}};
    loc.fn = [vlm](gvla::image_view<gvla::rgb8> rgb, std::string_view q) { return vlm.locate_objects(rgb, q); };
  } else {
    auto t = gvla::tape::load(*a.get("vlm-tape"));
    if (!t) return gvla::forward_error(std::move(t.error()));
    auto rep = std::make_shared<gvla::replaying_locator>(*t);
    loc.fn = [rep](gvla::image_view<gvla::rgb8> rgb, std::string_view q) { return rep->locate_objects(rgb, q); };
  }
  if (a.has("record-vlm")) {
    auto t = gvla::tape::record_to(*a.get("record-vlm"));
    if (!t) return gvla::forward_error(std::move(t.error()));
    auto rec = std::make_shared<gvla::recording_locator<any_locator>>(loc, *t);
    loc.fn = [rec](gvla::image_view<gvla::rgb8> rgb, std::string_view q) { return rec->locate_objects(rgb, q); };
  }
  return loc;
}

/// The located points and the VLM texts of a run, for the JSON report.
[[nodiscard]] inline nlohmann::json located_json(const gvla::perceive_report& p) {
  nlohmann::json objs = nlohmann::json::array();
  for (const auto& l : p.located) {
    nlohmann::json px = nlohmann::json::array();
    for (const auto& q : l.points_px) px.push_back({q.x(), q.y()});
    objs.push_back({{"label", l.label}, {"role", std::string(to_string(l.role))}, {"points_px", px}});
  }
  nlohmann::json warns = nlohmann::json::array();
  for (const auto& w : p.answer_warnings) warns.push_back({{"kind", std::string(to_string(w.kind))}, {"offset", w.offset}});
  return {{"objects", objs}, {"texts", p.texts}, {"answer_warnings", warns}, {"warnings", p.warnings}};
}

}  // namespace gvla::cli
