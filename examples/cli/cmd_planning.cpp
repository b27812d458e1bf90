// SPDX-License-Identifier: Apache-2.0
// gvla parse-path / validate-path / grammar: the planning stage's parser, validator and
// constrained-decoding grammars, from scripts.
#include "cli.hpp"

#include "gvla/core/workspace.hpp"
#include "gvla/io/ply.hpp"
#include "gvla/perception/asm_grammar.hpp"
#include "gvla/planning/grammar.hpp"
#include "gvla/planning/path_parser.hpp"
#include "gvla/planning/validator.hpp"

#include <charconv>
#include <fstream>
#include <iterator>
#include <sstream>

namespace {

constexpr const char* parse_path_usage =
    "usage: gvla parse-path [--file PATH] [--strict [--reasoning]] [--json-answer]\n"
    "\n"
    "Parses a 3DAgent path answer, e.g.\n"
    "  <ans>[(0.25, 0.32, 0.10), <action>Close Gripper</action>, (0.74, 0.21, 0.20)]</ans>\n"
    "read from stdin or from --file. The whole model output may be given: a reasoning block\n"
    "(<think>...</think>, with or without the opening tag), markdown fences and prose around\n"
    "the answer are tolerated (the last <ans>...</ans> wins), as are the paper's quirks\n"
    "(angle-bracket tags, double commas, [x, y, z] tuples, trailing commas); every tolerated\n"
    "deviation is listed under \"warnings\".\n"
    "\n"
    "options:\n"
    "  --file PATH     read the answer from PATH instead of stdin\n"
    "  --strict        accept exactly the language of `gvla grammar path`: the WHOLE input is\n"
    "                    <ans>[STEP, STEP, ...]</ans>\n"
    "                  with 1 to 20 points \"(X, Y, Z)\" and at most 3 actions in a row\n"
    "                  \"<action>Open Gripper|Close Gripper|Grasp</action>\"; numbers 0.d, 0.dd,\n"
    "                  0.ddd, 1.0, 1.00 or 1.000; \",\" or \", \" between numbers and steps and\n"
    "                  no other whitespace (no tab, CR, newline, leading or trailing blank), no\n"
    "                  prose, no sign. With --json-answer: exactly the documents valid against\n"
    "                  `gvla grammar path --format json-schema`, JSON whitespace around only.\n"
    "  --reasoning     with --strict: also accept the reasoning preamble of\n"
    "                  `gvla grammar path --reasoning`: [<think>] TEXT </think>, then at most two\n"
    "                  newlines; TEXT holds no '<' and at most 8192 characters (not with\n"
    "                  --json-answer: the JSON forms have no preamble)\n"
    "  --json-answer   the answer is the JSON format {\"steps\": [{\"point\": [x, y, z]}, {\"action\": \"Grasp\"}]}\n"
    "\n"
    "output (stdout, exit 0):\n"
    "  {\"steps\": [{\"point\": [x, y, z], \"offset\"} | {\"action\": \"Open Gripper\"|\"Close Gripper\"|\"Grasp\", \"offset\"}],\n"
    "   \"points\": N, \"warnings\": [{\"kind\", \"offset\", \"message\"}], \"block\": {\"begin\", \"end\"}}\n"
    "  Points are normalised workspace coordinates; offsets are bytes into the input.\n"
    "\n"
    "errors (stderr, JSON): exit 1 for an unparseable answer (category gvla.parse, its code, name,\n"
    "message and byte offset, at the first byte that deviates), exit 2 for bad usage.\n";

constexpr const char* validate_path_usage =
    "usage: gvla validate-path --path FILE --workspace-min X,Y,Z --workspace-max X,Y,Z\n"
    "                          [--obstacles FILE] [--clearance M] [--max-step M] [--max-points N]\n"
    "                          [--tolerance T] [--clamp] [--start-closed]\n"
    "\n"
    "Validates a path and converts it to world coordinates.\n"
    "\n"
    "options:\n"
    "  --path FILE          the path: the output of parse-path, or the JSON answer format\n"
    "                       {\"steps\": [{\"point\": [x, y, z]}, {\"action\": \"Grasp\"}, ...]} (unit coordinates)\n"
    "  --workspace-min X,Y,Z, --workspace-max X,Y,Z\n"
    "                       the workspace box in the world frame, metres (required)\n"
    "  --obstacles FILE     obstacle points, world frame, metres: a PLY file, or JSON [[x, y, z], ...]\n"
    "  --clearance M        least distance of every segment from every obstacle point, metres (default 0: off)\n"
    "  --max-step M         longest segment, metres (default: no limit)\n"
    "  --max-points N       most points (default 20)\n"
    "  --tolerance T        points within T (unit coordinates) outside [0, 1] are clamped (default 0)\n"
    "  --clamp              clamp points beyond the tolerance too (default: reject them)\n"
    "  --start-closed       the gripper starts closed (default: open)\n"
    "\n"
    "output (stdout): {\"ok\": bool, \"findings\": [{\"code\", \"name\", \"step\", \"message\"}],\n"
    "  \"notes\": [...], \"path_world\": [{\"point\": [x, y, z]} | {\"action\"}] (only when ok)}\n"
    "  exit 0 when the path is valid, exit 1 when there are findings.\n"
    "errors (stderr, JSON): exit 1 for unreadable files, exit 2 for bad usage.\n";

constexpr const char* grammar_usage =
    "usage: gvla grammar path|asm [--format gbnf|json-schema|json-gbnf] [--reasoning] [--raw]\n"
    "\n"
    "Prints the constrained-decoding grammar of an answer:\n"
    "  gbnf         a llama.cpp GBNF grammar of the text answer (default; send it as \"grammar\")\n"
    "  json-schema  the JSON schema of the JSON answer (vLLM \"guided_json\", OpenAI-style\n"
    "               \"response_format\"); numbers in [0, 1], bounded item counts\n"
    "  json-gbnf    a llama.cpp GBNF of the JSON answer: only schema-valid documents (llama.cpp's\n"
    "               own schema conversion drops minimum/maximum), numbers with <= 16 decimals\n"
    "\n"
    "The gbnf grammar is exact both ways: a text is in its language if and only if\n"
    "parse-path --strict (path) or parse-asm --strict (asm) accepts it (with --reasoning:\n"
    "parse-path/parse-asm --strict --reasoning). Path: 1 to 20 points, at most 3 actions in a\n"
    "row. ASM: 1 to 64 objects of 3 to 63 points; labels [A-Za-z][A-Za-z0-9 _-]* of at most\n"
    "256 bytes, not ending in a space (\"green block\", \"cup_2\", \"red-cube\").\n"
    "Numbers 0.d to 0.ddd, 1.0 to 1.000; \",\" or \", \" as separators.\n"
    "\n"
    "options:\n"
    "  --format F   gbnf (default), json-schema or json-gbnf\n"
    "  --reasoning  gbnf only: admit a reasoning preamble first, [<think>] TEXT </think> and at\n"
    "               most two newlines, TEXT without '<', at most 8192 characters. For reasoning\n"
    "               models on llama.cpp (the grammar applies from the first token); run the\n"
    "               server with --reasoning-format deepseek (or send \"reasoning_format\") so the\n"
    "               thought is returned in reasoning_content. vLLM with --reasoning-parser\n"
    "               constrains only the text after the reasoning: use the plain grammar there.\n"
    "  --raw        print the grammar / schema itself instead of a JSON wrapper\n"
    "\n"
    "output (stdout, exit 0): {\"answer\": \"path\"|\"asm\", \"format\", \"grammar\": text} (gbnf,\n"
    "  json-gbnf) or {\"answer\", \"format\", \"schema\": {...}} (json-schema); with --raw the\n"
    "  text / schema only.\n"
    "errors: exit 2 for bad usage.\n";

std::optional<std::string> read_input(const gvla::cli::args& a, std::ostream& err, int& rc) {
  auto text = gvla::cli::read_input(a.get_or("file", ""));
  if (!text) {
    rc = gvla::cli::fail(err, text.error());
    return std::nullopt;
  }
  return std::move(*text);
}

nlohmann::json steps_json(const gvla::unit_path& steps, bool offsets) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& s : steps) {
    nlohmann::json e;
    if (s.is_point()) e["point"] = {s.p_unit.x(), s.p_unit.y(), s.p_unit.z()};
    else e["action"] = std::string(gvla::to_string(s.action));
    if (offsets) e["offset"] = s.offset;
    j.push_back(e);
  }
  return j;
}

int run_parse_path(const gvla::cli::args& a, std::ostream& out, std::ostream& err) {
  if (!a.positional().empty()) return gvla::cli::usage_error(err, "parse-path takes no positional arguments");
  int rc = 0;
  auto text = read_input(a, err, rc);
  if (!text) return rc;
  gvla::path_parse_settings st;
  st.strict = a.has("strict");
  if (a.has("reasoning") && !st.strict) return gvla::cli::usage_error(err, "--reasoning goes with --strict");
  if (a.has("reasoning") && a.has("json-answer"))
    return gvla::cli::usage_error(err, "--reasoning does not go with --json-answer: the strict JSON form has no reasoning "
                                       "preamble (give the answer's JSON alone)");
  st.form.reasoning = a.has("reasoning");
  auto r = a.has("json-answer") ? gvla::parse_path_json(*text, st) : gvla::parse_path(*text, st);
  if (!r) return gvla::cli::fail(err, r.error());
  nlohmann::json w = nlohmann::json::array();
  for (const auto& x : r->warnings)
    w.push_back({{"kind", std::string(gvla::to_string(x.kind))}, {"offset", x.offset}, {"message", x.message}});
  out << nlohmann::json{{"steps", steps_json(r->steps, true)},
                        {"points", gvla::point_count(r->steps)},
                        {"warnings", w},
                        {"block", {{"begin", r->block.begin}, {"end", r->block.end}}}}
             .dump(2, ' ', false, gvla::cli::replace_invalid)
      << "\n";
  return 0;
}

std::optional<Eigen::Vector3d> parse_vec3(const std::string& s) {
  Eigen::Vector3d v;
  const char* p = s.data();
  const char* e = s.data() + s.size();
  for (int i = 0; i < 3; ++i) {
    double x = 0;
    auto r = std::from_chars(p, e, x);
    if (r.ec != std::errc()) return std::nullopt;
    v[i] = x;
    p = r.ptr;
    if (i < 2) {
      if (p == e || *p != ',') return std::nullopt;
      ++p;
    }
  }
  if (p != e) return std::nullopt;
  return v;
}

int run_validate_path(const gvla::cli::args& a, std::ostream& out, std::ostream& err) {
  using gvla::cli::usage_error;
  if (!a.has("path")) return usage_error(err, "--path FILE is required");
  const auto wmin = a.get("workspace-min"), wmax = a.get("workspace-max");
  if (!wmin || !wmax) return usage_error(err, "--workspace-min and --workspace-max are required");
  const auto vmin = parse_vec3(*wmin), vmax = parse_vec3(*wmax);
  if (!vmin || !vmax) return usage_error(err, "--workspace-min/--workspace-max must be X,Y,Z numbers");
  auto ws = gvla::workspace::create(*vmin, *vmax);
  if (!ws) return gvla::cli::fail_usage(err, ws.error());

  gvla::path_validation_settings st;
  bool bad = false;
  if (auto v = a.number<double>("clearance", bad)) st.clearance_m = *v;
  if (auto v = a.number<double>("max-step", bad)) st.max_step_m = *v;
  if (auto v = a.number<std::size_t>("max-points", bad)) st.max_points = *v;
  if (auto v = a.number<double>("tolerance", bad)) st.tolerance = *v;
  if (bad) return usage_error(err, "a numeric option is not a number" + a.number_problem());
  if (st.max_points < 1 || !(st.tolerance >= 0) || !(st.clearance_m >= 0) || !(st.max_step_m > 0))
    return usage_error(err, "--max-points must be >= 1, --tolerance and --clearance >= 0, --max-step > 0");
  st.bounds = a.has("clamp") ? gvla::bounds_policy::clamp : gvla::bounds_policy::reject;
  st.start_open = !a.has("start-closed");
  if (auto ok = st.validate(); !ok) return gvla::cli::fail(err, ok.error());  // a setting: exit 2

  auto ptext = gvla::cli::read_input(*a.get("path"));
  if (!ptext) return gvla::cli::fail(err, ptext.error());
  auto path = gvla::parse_path_json(*ptext);
  if (!path) return gvla::cli::fail(err, path.error());

  std::vector<Eigen::Vector3f> obstacles;
  if (auto f = a.get("obstacles")) {
    const std::string& name = *f;
    if (name.size() >= 4 && (name.substr(name.size() - 4) == ".ply" || name.substr(name.size() - 4) == ".PLY")) {
      auto cloud = gvla::io::read_ply(name);
      if (!cloud) return gvla::cli::fail(err, cloud.error());
      obstacles = cloud->xyz;
    } else {
      auto parsed = gvla::cli::read_json_input(name, "obstacles JSON");
      if (!parsed) return gvla::cli::fail(err, parsed.error());
      const nlohmann::json& j = *parsed;
      if (!j.is_array())
        return gvla::cli::fail(err, gvla::error{gvla::make_error_code(gvla::core_errc::bad_format),
                                                "obstacles JSON must be an array of [x, y, z]"});
      for (std::size_t i = 0; i < j.size(); ++i) {
        const auto& p = j[i];
        if (!p.is_array() || p.size() != 3 || !p[0].is_number() || !p[1].is_number() || !p[2].is_number())
          return gvla::cli::fail(err, gvla::error{gvla::make_error_code(gvla::core_errc::bad_format),
                                                  "obstacle point is not [x, y, z]", std::nullopt, i});
        obstacles.emplace_back(p[0].get<float>(), p[1].get<float>(), p[2].get<float>());
      }
    }
  }

  const auto v = gvla::validate_path(path->steps, *ws, obstacles, st);
  auto findings = [](const std::vector<gvla::path_finding>& fs) {
    nlohmann::json j = nlohmann::json::array();
    for (const auto& f : fs)
      j.push_back({{"code", static_cast<int>(f.code)},
                   {"name", gvla::make_error_code(f.code).message()},
                   {"step", f.step},
                   {"message", f.message}});
    return j;
  };
  nlohmann::json o{{"ok", v.ok()}, {"findings", findings(v.findings)}, {"notes", findings(v.notes)},
                   {"obstacle_points", obstacles.size()}};
  if (v.ok()) {
    nlohmann::json w = nlohmann::json::array();
    for (const auto& s : gvla::to_world(v.path, *ws)) {
      if (s.is_point()) w.push_back({{"point", {s.p_world.x(), s.p_world.y(), s.p_world.z()}}});
      else w.push_back({{"action", std::string(gvla::to_string(s.action))}});
    }
    o["path_world"] = w;
  }
  out << o.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  return v.ok() ? 0 : 1;
}

int run_grammar(const gvla::cli::args& a, std::ostream& out, std::ostream& err) {
  if (a.positional().size() != 1 || (a.positional()[0] != "path" && a.positional()[0] != "asm"))
    return gvla::cli::usage_error(err, "grammar takes one argument: path or asm");
  const std::string which = a.positional()[0];
  const std::string format = a.get_or("format", "gbnf");
  if (format != "gbnf" && format != "json-schema" && format != "json-gbnf")
    return gvla::cli::usage_error(err, "--format must be gbnf, json-schema or json-gbnf");
  if (a.has("reasoning") && format != "gbnf") return gvla::cli::usage_error(err, "--reasoning goes with --format gbnf");
  const bool raw = a.has("raw");
  if (format != "json-schema") {
    gvla::path_form pf;
    gvla::asm_form af;
    pf.reasoning = af.reasoning = a.has("reasoning");
    const std::string g = format == "gbnf" ? (which == "path" ? gvla::path_gbnf(pf) : gvla::asm_gbnf(af))
                                           : (which == "path" ? gvla::path_json_gbnf() : gvla::asm_json_gbnf());
    if (raw) out << g;
    else out << nlohmann::json{{"answer", which}, {"format", format}, {"grammar", g}}.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  } else {
    const nlohmann::json s = which == "path" ? gvla::path_json_schema() : gvla::asm_json_schema();
    if (raw) out << s.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
    else out << nlohmann::json{{"answer", which}, {"format", format}, {"schema", s}}.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  }
  return 0;
}

const gvla::cli::registrar reg_parse_path{gvla::cli::command{
    "parse-path", "parse a 3DAgent path answer to JSON steps + warnings", parse_path_usage, {"file"},
    {"strict", "reasoning", "json-answer"}, run_parse_path}};
const gvla::cli::registrar reg_validate_path{gvla::cli::command{
    "validate-path", "validate a path (bounds, gripper logic, step length, obstacle clearance)", validate_path_usage,
    {"path", "workspace-min", "workspace-max", "obstacles", "clearance", "max-step", "max-points", "tolerance"},
    {"clamp", "start-closed"}, run_validate_path}};
const gvla::cli::registrar reg_grammar{gvla::cli::command{
    "grammar", "print the GBNF grammar or JSON schema of the path / ASM answer", grammar_usage, {"format"}, {"raw", "reasoning"},
    run_grammar}};

}  // namespace
