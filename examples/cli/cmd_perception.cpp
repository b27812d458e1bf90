// SPDX-License-Identifier: Apache-2.0
// gvla parse-asm: parse a model's ASM answer (objects with 2D points) to JSON.
#include "cli.hpp"

#include "gvla/core/image.hpp"
#include "gvla/perception/asm_grammar.hpp"
#include "gvla/perception/asm_parser.hpp"

#include <fstream>
#include <iterator>
#include <sstream>

namespace {

constexpr const char* parse_asm_usage =
    "usage: gvla parse-asm [--file PATH] [--width W --height H] [--grid-1000] [--min-points N]\n"
    "                      [--strict [--reasoning]] [--json-answer]\n"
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
    "  --grid-1000      coordinates are on a 0-1000 grid instead of [0, 1] (not with --strict)\n"
    "  --min-points N   fewest points per object (default 1; JSON answers: at least 3)\n"
    "  --strict         accept exactly the language of `gvla grammar asm`: the WHOLE input is\n"
    "                     <ans>[[LABEL, (X, Y), (X, Y), (X, Y), ...], ...]</ans>\n"
    "                   with 1 to 64 objects of 3 to 63 points; LABEL [A-Za-z][A-Za-z0-9 _-]*,\n"
    "                   at most 256 bytes, not ending in a space; numbers 0.d, 0.dd, 0.ddd,\n"
    "                   1.0, 1.00 or 1.000; \",\" or \", \" as separators and no other whitespace,\n"
    "                   no prose, no quotes. With --json-answer: exactly the documents valid\n"
    "                   against `gvla grammar asm --format json-schema`, JSON whitespace around only.\n"
    "  --reasoning      with --strict: also accept the reasoning preamble of\n"
    "                   `gvla grammar asm --reasoning` ([<think>] TEXT </think>, at most two\n"
    "                   newlines; TEXT without '<', at most 8192 characters)\n"
    "  --json-answer    the answer is the JSON format\n"
    "                   {\"objects\": [{\"label\": \"cube\", \"points\": [[x, y], ...]}, ...]}\n"
    "\n"
    "output (stdout, exit 0):\n"
    "  {\"objects\": [{\"label\", \"offset\", \"points_normalized\": [[x, y], ...],\n"
    "                \"points_px\": [[u, v], ...]}],   (points_px only with --width/--height)\n"
    "   \"warnings\": [{\"kind\", \"offset\", \"message\"}], \"block\": {\"begin\", \"end\"}}\n"
    "  Normalised points have the origin at the bottom-left (x right, y up); pixel points are\n"
    "  continuous, origin top-left, pixel centres at integers.\n"
    "\n"
    "errors (stderr, JSON): exit 1 for an unparseable answer (with its code, name and byte\n"
    "offset, at the first byte that deviates), exit 2 for bad usage.\n";

int run_parse_asm(const gvla::cli::args& a, std::ostream& out, std::ostream& err) {
  bool bad = false;
  const auto width = a.number<int>("width", bad);
  const auto height = a.number<int>("height", bad);
  const auto min_points = a.number<std::size_t>("min-points", bad);
  if (bad) return gvla::cli::usage_error(err, "--width, --height and --min-points take integers" + a.number_problem());
  if (width.has_value() != height.has_value())
    return gvla::cli::usage_error(err, "--width and --height go together");
  if (width && (*width <= 0 || *height <= 0 || *width > gvla::max_image_side || *height > gvla::max_image_side))
    return gvla::cli::usage_error(err, "--width and --height must be in [1, 32768]");
  if (!a.positional().empty()) return gvla::cli::usage_error(err, "unexpected argument " + gvla::cli::quoted_arg(a.positional()[0]));

  gvla::asm_parse_options opt;
  if (a.has("grid-1000")) opt.coordinates = gvla::asm_coordinates::grid_1000;
  if (min_points) opt.min_points = *min_points;
  opt.strict = a.has("strict");
  if (opt.strict && a.has("grid-1000")) return gvla::cli::usage_error(err, "--strict reads unit coordinates only");
  if (a.has("reasoning") && !opt.strict) return gvla::cli::usage_error(err, "--reasoning goes with --strict");
  opt.form.reasoning = a.has("reasoning");

  auto input = gvla::cli::read_input(a.get_or("file", ""));
  if (!input) return gvla::cli::fail(err, input.error());
  const std::string& text = *input;

  auto r = a.has("json-answer") ? gvla::parse_asm_json(text, opt) : gvla::parse_asm_answer(text, opt);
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
    {"grid-1000", "strict", "reasoning", "json-answer"},
    run_parse_asm,
}};

}  // namespace
