// SPDX-License-Identifier: Apache-2.0
// gvla parse-asm: parse a model's ASM answer (objects with 2D points) to JSON.
#include "cli.hpp"

#include "gvla/core/image.hpp"
#include "gvla/perception/asm_parser.hpp"

#include <fstream>
#include <iterator>
#include <sstream>

namespace {

constexpr const char* parse_asm_usage =
    "usage: gvla parse-asm [--file PATH] [--width W --height H] [--grid-1000] [--min-points N]\n"
    "\n"
    "Parses an ASM answer, e.g. <ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>,\n"
    "read from stdin or from --file. The whole model output may be given: a reasoning block\n"
    "(<think>...</think>), markdown fences and prose around the answer are tolerated (the last\n"
    "<ans>...</ans> wins), and every tolerated deviation is listed under \"warnings\".\n"
    "\n"
    "options:\n"
    "  --file PATH      read the answer from PATH instead of stdin\n"
    "  --width W        image width in pixels (with --height: also output pixel points)\n"
    "  --height H       image height in pixels\n"
    "  --grid-1000      coordinates are on a 0-1000 grid instead of [0, 1]\n"
    "  --min-points N   fewest points per object (default 1)\n"
    "\n"
    "output (stdout, exit 0):\n"
    "  {\"objects\": [{\"label\", \"offset\", \"points_normalized\": [[x, y], ...],\n"
    "                \"points_px\": [[u, v], ...]}],   (points_px only with --width/--height)\n"
    "   \"warnings\": [{\"kind\", \"offset\", \"message\"}], \"block\": {\"begin\", \"end\"}}\n"
    "  Normalised points have the origin at the bottom-left (x right, y up); pixel points are\n"
    "  continuous, origin top-left, pixel centres at integers.\n"
    "\n"
    "errors (stderr, JSON): exit 1 for an unparseable answer (with its code, name and byte\n"
    "offset), exit 2 for bad usage.\n";

int run_parse_asm(const gvla::cli::args& a, std::ostream& out, std::ostream& err) {
  bool bad = false;
  const auto width = a.number<int>("width", bad);
  const auto height = a.number<int>("height", bad);
  const auto min_points = a.number<std::size_t>("min-points", bad);
  if (bad) return gvla::cli::usage_error(err, "--width, --height and --min-points take integers");
  if (width.has_value() != height.has_value())
    return gvla::cli::usage_error(err, "--width and --height go together");
  if (width && (*width <= 0 || *height <= 0 || *width > gvla::max_image_side || *height > gvla::max_image_side))
    return gvla::cli::usage_error(err, "--width and --height must be in [1, 32768]");
  if (!a.positional().empty()) return gvla::cli::usage_error(err, "unexpected argument '" + a.positional()[0] + "'");

  gvla::asm_parse_options opt;
  if (a.has("grid-1000")) opt.coordinates = gvla::asm_coordinates::grid_1000;
  if (min_points) opt.min_points = *min_points;

  auto input = gvla::cli::read_input(a.get_or("file", ""));
  if (!input) return gvla::cli::fail(err, input.error());
  const std::string& text = *input;

  auto r = gvla::parse_asm_answer(text, opt);
  if (!r) return gvla::cli::fail(err, r.error());

  nlohmann::json j;
  j["objects"] = nlohmann::json::array();
  for (const auto& o : r->objects) {
    nlohmann::json jo;
    jo["label"] = o.label;
    jo["offset"] = o.offset;
    jo["points_normalized"] = nlohmann::json::array();
    for (const auto& p : o.points_n) jo["points_normalized"].push_back({p.x(), p.y()});
    if (width) {
      jo["points_px"] = nlohmann::json::array();
      for (const auto& p : gvla::to_pixels(o, *width, *height)) jo["points_px"].push_back({p.x(), p.y()});
    }
    j["objects"].push_back(std::move(jo));
  }
  j["warnings"] = nlohmann::json::array();
  for (const auto& w : r->warnings)
    j["warnings"].push_back({{"kind", std::string(gvla::to_string(w.kind))}, {"offset", w.offset}, {"message", w.message}});
  j["block"] = {{"begin", r->block.begin}, {"end", r->block.end}};
  // Labels come from a model: never fail on invalid UTF-8 in the output.
  out << j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  return 0;
}

const gvla::cli::registrar parse_asm_cmd{gvla::cli::command{
    "parse-asm",
    "parse an ASM answer (labelled objects with 2D points) to JSON",
    parse_asm_usage,
    {"file", "width", "height", "min-points"},
    {"grid-1000"},
    run_parse_asm,
}};

}  // namespace
