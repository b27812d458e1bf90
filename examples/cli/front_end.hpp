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
#include <cstdio>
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

/// One point of a list as given: its coordinates and its text (for messages).
struct listed_point {
  Eigen::Vector2d uv;
  std::string text;
};

/// "U,V;U,V" -> points; nothing (with `err`) on a malformed list.
[[nodiscard]] inline std::optional<std::vector<listed_point>> parse_point_list(const std::string& text, std::string& err) {
  std::vector<listed_point> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(';', start), text.size());
    std::string item = text.substr(start, end - start);
    if (!item.empty()) {
      auto uv = parse_uv(item);
      if (!uv || !uv->allFinite()) {
        err = "a point must be 'u,v' (finite numbers), got " + gvla::cli::quoted_arg(item);
        return std::nullopt;
      }
      out.push_back({*uv, std::move(item)});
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

/// The label of the `index`-th --points option `spec`: its "LABEL=" prefix; without one,
/// `default_label` for the first (the target) and "object N" for the others.
[[nodiscard]] inline std::string points_label(const std::string& spec, std::size_t index, const std::string& default_label) {
  const auto eq = spec.find('=');
  if (eq != std::string::npos) return spec.substr(0, eq);
  return index == 0 ? default_label : "object " + std::to_string(index + 1);
}

/// The target's label of the --points options (the first one's, see `points_label`), or
/// `default_label` without --points.
[[nodiscard]] inline std::string points_target_label(const args& a, const std::string& default_label) {
  const auto specs = a.all("points");
  return specs.empty() ? default_label : points_label(specs.front(), 0, default_label);
}

/// The locator the options name, for images of `K`'s size. A usage problem is a
/// `core_errc::invalid_argument` error (reported as a usage error by the caller), points
/// off the image `perception_errc::bad_feedback` (index = the object; pixels on the image
/// are `K.in_image`'s, [-0.5, W - 0.5) x [-0.5, H - 0.5), the range `segment`'s predictor
/// takes), an unreadable file or tape its I/O error.
[[nodiscard]] inline gvla::result<any_locator> make_locator(const args& a, const gvla::pinhole& K,
                                                            const std::string& default_label) {
  const int width = K.width, height = K.height;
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
    // `option` and `object` name the point in a refusal: "--points: the point '600,720'
    // of 'bottle' is off ...".
    const auto to_n = [&](const listed_point& lp, const char* option, std::size_t object) -> gvla::result<Eigen::Vector2d> {
      const Eigen::Vector2d& p = lp.uv;
      const std::string which = std::string(option) + ": the point " + quoted_arg(lp.text) + " of " +
                                quoted_arg(ans.objects[object].label) + " is ";
      if (normalised) {
        if (p.x() < 0 || p.x() > 1 || p.y() < 0 || p.y() > 1)
          return gvla::make_error(gvla::perception_errc::bad_feedback, which + "outside [0, 1] (normalised)", std::nullopt,
                                  object);
        return p;
      }
      if (!K.in_image(p)) {
        char range[96];
        std::snprintf(range, sizeof range, "u in [-0.5, %d.5), v in [-0.5, %d.5)", width - 1, height - 1);
        return gvla::make_error(gvla::perception_errc::bad_feedback,
                                which + "off the " + std::to_string(width) + "x" + std::to_string(height) +
                                    " image: pixels (centres at integers) take " + range,
                                std::nullopt, object);
      }
      return gvla::pixel_to_normalized(p, width, height);
    };
    const auto specs = a.all("points");
    for (std::size_t i = 0; i < specs.size(); ++i) {
      const std::string& spec = specs[i];
      const auto eq = spec.find('=');
      gvla::located_object o;
      o.label = points_label(spec, i, default_label);
      if (std::all_of(o.label.begin(), o.label.end(), [](unsigned char ch) { return std::isspace(ch) != 0; }))
        return gvla::make_error(gvla::core_errc::invalid_argument, "--points: an empty label");
      if (std::any_of(o.label.begin(), o.label.end(), [](unsigned char ch) { return ch < 0x20 || ch == 0x7F; }))
        return gvla::make_error(gvla::core_errc::invalid_argument, "--points: a label with a control character");
      o.role = i == 0 ? gvla::object_role::target : gvla::object_role::other;
      auto pts = parse_point_list(eq == std::string::npos ? spec : spec.substr(eq + 1), err);
      if (!pts) return gvla::make_error(gvla::core_errc::invalid_argument, "--points: " + err);
      ans.objects.push_back(std::move(o));
      for (const auto& p : *pts) {
        auto n = to_n(p, "--points", i);
        if (!n) return gvla::forward_error(std::move(n.error()));
        ans.objects[i].points_n.push_back(*n);
      }
      for (std::size_t j = 0; j < i; ++j)
        if (ans.objects[j].points_n == ans.objects[i].points_n)
          return gvla::make_error(gvla::core_errc::invalid_argument,
                                  "--points: '" + ans.objects[j].label + "' and '" + ans.objects[i].label + "' have the same points");
    }
    if (a.has("negative")) {
      auto pts = parse_point_list(*a.get("negative"), err);
      if (!pts) return gvla::make_error(gvla::core_errc::invalid_argument, "--negative: " + err);
      for (const auto& p : *pts) {
        auto n = to_n(p, "--negative", 0);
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
