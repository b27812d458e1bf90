// SPDX-License-Identifier: Apache-2.0
#include "gvla/planning/grammar.hpp"

#include "planning/gbnf_recogniser.hpp"

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include <random>
#include <set>
#include <stdexcept>

namespace {

using gvla_test::gbnf_grammar;

gvla::path_parse_settings strict_settings(bool reasoning = false) {
  gvla::path_parse_settings st;
  st.strict = true;
  st.form.reasoning = reasoning;
  return st;
}

// Canonical numbers with 1 to 3 decimals, in [0, 1].
std::string canonical_number(std::mt19937& rng) {
  const int decimals = 1 + static_cast<int>(rng() % 3);
  if (rng() % 10 == 0) return "1." + std::string(static_cast<std::size_t>(decimals), '0');
  std::string s = "0.";
  for (int d = 0; d < decimals; ++d) s += static_cast<char>('0' + rng() % 10);
  return s;
}

std::string sep(std::mt19937& rng) { return rng() % 2 ? ", " : ","; }

// A canonical path answer built directly (not from the grammar): `points` points, action
// runs of 0..3 before each point and after the last, every action name used.
std::string canonical_path(std::mt19937& rng, std::size_t points) {
  std::vector<std::string> items;
  auto run = [&] {
    for (std::size_t a = 0, n = rng() % 4; a < n; ++a)
      items.push_back("<action>" + std::string(gvla::vocabulary::action_names[rng() % 3]) + "</action>");
  };
  for (std::size_t p = 0; p < points; ++p) {
    run();
    items.push_back("(" + canonical_number(rng) + sep(rng) + canonical_number(rng) + sep(rng) + canonical_number(rng) + ")");
  }
  run();
  std::string s = "<ans>[";
  for (std::size_t i = 0; i < items.size(); ++i) s += (i ? sep(rng) : "") + items[i];
  return s + "]</ans>";
}

struct agreement {
  std::size_t generated = 0, mutated = 0, agree = 0, in_language = 0;
};

// strict(text) == grammar.accepts(text) over generated answers and their mutants.
template <class Strict>
agreement check_exact(const gbnf_grammar& g, Strict strict, std::size_t n_generated, std::size_t mutants_each,
                      std::uint32_t seed, std::size_t cap = 6) {
  std::mt19937 rng{seed};
  agreement a;
  for (std::size_t i = 0; i < n_generated; ++i) {
    const std::string text = g.generate(rng, cap);
    ++a.generated;
    const bool s = strict(text), m = g.accepts(text);
    CHECK_MESSAGE(m, text);
    CHECK_MESSAGE(s, text);
    a.agree += s == m;
    a.in_language += m;
    for (std::size_t k = 0; k < mutants_each; ++k) {
      std::string mt = text;
      for (std::size_t e = 0, edits = 1 + rng() % 3; e < edits; ++e) gvla_test::mutate_text(mt, rng);
      ++a.mutated;
      const bool sm = strict(mt), mm = g.accepts(mt);
      CHECK_MESSAGE(sm == mm, (std::string(mm ? "in the grammar, strict rejects: " : "not in the grammar, strict accepts: ") + mt));
      a.agree += sm == mm;
      a.in_language += mm;
    }
  }
  return a;
}

}  // namespace

TEST_CASE("GBNF recogniser: llama.cpp's syntax and semantics") {
  auto accepts = [](const char* g, std::string_view t) { return gbnf_grammar(g).accepts(t); };
  // Alternation, grouping, repetition.
  CHECK(accepts("root ::= \"a\" | \"b\"", "b"));
  CHECK_FALSE(accepts("root ::= \"a\" | \"b\"", "ab"));
  CHECK(accepts("root ::= (\"a\" \"b\")* \"c\"", "ababc"));
  CHECK(accepts("root ::= (\"a\" \"b\")* \"c\"", "c"));
  CHECK_FALSE(accepts("root ::= (\"a\" \"b\")+ \"c\"", "c"));
  CHECK(accepts("root ::= \"a\"? \"b\"", "b"));
  CHECK(accepts("root ::= [0-9]{2,3}", "123"));
  CHECK_FALSE(accepts("root ::= [0-9]{2,3}", "1234"));
  CHECK_FALSE(accepts("root ::= [0-9]{2,3}", "1"));
  CHECK(accepts("root ::= [0-9]{2}", "12"));
  CHECK_FALSE(accepts("root ::= [0-9]{2}", "123"));
  CHECK(accepts("root ::= [0-9]{2,}", "123456"));
  CHECK(accepts("root ::= (\"a\"?){0,3} \"b\"", "aab"));  // empty iterations terminate
  // Classes: ranges, several ranges, negation, escapes in classes.
  CHECK(accepts("root ::= [a-cx]+", "abxc"));
  CHECK_FALSE(accepts("root ::= [a-cx]+", "abd"));
  CHECK(accepts("root ::= [^<]*", "no tags here\n\xC3\xA9"));
  CHECK_FALSE(accepts("root ::= [^<]*", "a<b"));
  CHECK(accepts("root ::= [\\]\\[-]+", "[]-"));
  CHECK(accepts("root ::= [ -~]", "~"));
  CHECK(accepts("root ::= .", "\xE4\xB8\xAD"));  // one code point, three bytes
  CHECK_FALSE(accepts("root ::= .", "ab"));
  CHECK_FALSE(accepts("root ::= .*", "\xFF"));  // invalid UTF-8 matches nothing
  // Literal escapes.
  CHECK(accepts("root ::= \"\\n\\t\\r\\\"\\\\\"", "\n\t\r\"\\"));
  CHECK(accepts("root ::= \"\\x41\\u00e9\\U0001F600\"", "A\xC3\xA9\xF0\x9F\x98\x80"));
  CHECK_THROWS_AS(gbnf_grammar("root ::= \"\\q\""), std::runtime_error);
  // Rule names [a-zA-Z0-9-]+, references before definitions, comments, multi-line groups.
  CHECK(accepts("# c\nroot ::= my-rule2 # tail\nmy-rule2 ::= \"x\"\n", "x"));
  CHECK_THROWS_AS(gbnf_grammar("root ::= my_rule\nmy_rule ::= \"x\""), std::runtime_error);
  CHECK(accepts("root ::= (\n  \"a\" |\n  \"b\"\n)", "b"));
  CHECK(accepts("root ::=\n  \"a\"", "a"));
  CHECK_THROWS_AS(gbnf_grammar("root ::= \"a\"\n  | \"b\""), std::runtime_error);  // newline ends a rule
  CHECK_THROWS_AS(gbnf_grammar("root ::= undefined"), std::runtime_error);
  CHECK_THROWS_AS(gbnf_grammar("start ::= \"a\""), std::runtime_error);  // no root
  CHECK_THROWS_AS(gbnf_grammar("root ::= \"a\"{3,2}"), std::runtime_error);
}

TEST_CASE("path grammar: exact both ways against strict parsing (generated, canonical, mutated)") {
  for (const bool reasoning : {false, true}) {
    CAPTURE(reasoning);
    gvla::path_form form;
    form.reasoning = reasoning;
    form.max_reasoning_chars = 300;  // the bound is a parameter; a small one is reached by the generator
    const std::string text = gvla::path_gbnf(form);
    const gbnf_grammar g(text);
    CHECK(g.rule_count() == (reasoning ? 8u : 7u));
    auto st = strict_settings(reasoning);
    st.form = form;
    auto strict = [&](const std::string& t) {
      auto r = gvla::parse_path(t, st);
      if (r)
        for (const auto& w : r->warnings)
          CHECK((w.kind == gvla::warning_kind::reasoning_block || w.kind == gvla::warning_kind::unopened_think));
      return r.has_value();
    };
    // Every canonical answer is admitted: 1..20 points, runs of 0..3 actions, every action, 1..3 decimals.
    std::mt19937 rng{7};
    std::size_t canon = 0;
    for (std::size_t points = 1; points <= 20; ++points)
      for (int k = 0; k < 25; ++k) {
        std::string a = canonical_path(rng, points);
        if (reasoning && k % 2) a = (k % 4 == 1 ? "<think>" : "") + std::string("a (thought)\n") + "</think>\n\n" + a;
        CHECK_MESSAGE(g.accepts(a), a);
        CHECK_MESSAGE(strict(a), a);
        ++canon;
      }
    CHECK(canon == 500);
    // 21 points, 4 actions in a row: outside both.
    std::string over = "<ans>[(0.1, 0.2, 0.3)";
    for (int i = 0; i < 20; ++i) over += ", (0.1, 0.2, 0.3)";
    over += "]</ans>";
    CHECK_FALSE(g.accepts(over));
    CHECK(gvla::parse_path(over, st).error().code == gvla::parse_errc::too_many_items);
    CHECK(gvla::parse_path(over).has_value());  // tolerant: the validator counts points
    const std::string run4 = "<ans>[<action>Grasp</action>, <action>Grasp</action>, <action>Grasp</action>, "
                             "<action>Grasp</action>, (0.1, 0.2, 0.3)]</ans>";
    CHECK_FALSE(g.accepts(run4));
    CHECK_FALSE(strict(run4));
    // Generated and mutated: strict == membership.
    const auto a = check_exact(g, strict, 2000, 5, reasoning ? 11u : 12u);
    MESSAGE(std::string(reasoning ? "path grammar (reasoning)" : "path grammar"), ": ", a.generated, " generated + ", a.mutated,
            " mutated, agreement ", a.agree, "/", a.generated + a.mutated, ", in the language ", a.in_language);
    CHECK(a.generated + a.mutated >= 10000);
    CHECK(a.agree == a.generated + a.mutated);
    CHECK(a.in_language > a.generated + 200);  // some mutants stay in the language (both sides tested)
  }
}

TEST_CASE("path strict mode: the issue's examples and the error codes") {
  using gvla::parse_errc;
  const auto st = strict_settings();
  struct bad {
    std::string text;
    parse_errc code;
    std::size_t offset;
  };
  const std::vector<bad> cases{
      {"  <ans>[( -0.5 ,\t7.12345,1.5 ),\r\n(0.1,0.2,0.3)]</ans>\n", parse_errc::unexpected_character, 0},
      {"<ans>[( 0.5, 0.1, 0.1)]</ans>", parse_errc::bad_number, 7},
      {"<ans>[(-0.5, 0.1, 0.1)]</ans>", parse_errc::value_out_of_range, 7},
      {"<ans>[(0.5, 1.5, 0.1)]</ans>", parse_errc::value_out_of_range, 12},
      {"<ans>[(0.5, 0.1234, 0.1)]</ans>", parse_errc::bad_number, 12},
      {"<ans>[(0.5,\t0.1, 0.1)]</ans>", parse_errc::bad_number, 11},
      {"<ans>[(0.5, 0.1, 0.1)],\r\n</ans>", parse_errc::unexpected_character, 22},
      {"<ans>[(0.5, 0.1, 0.1)]</ans>\n", parse_errc::unexpected_character, 28},
      {"<ans>[(0.5, 0.1, 0.1),, (0.5, 0.1, 0.1)]</ans>", parse_errc::unexpected_character, 21},
      {"<ans>[<action>grasp</action>, (0.5, 0.1, 0.1)]</ans>", parse_errc::unknown_action, 14},
      {"<ans>[<action>Grasp</action>]</ans>", parse_errc::empty_answer, 28},
      {"<think>x</think><ans>[(0.5, 0.1, 0.1)]</ans>", parse_errc::unexpected_character, 1},
  };
  for (const auto& c : cases) {
    CAPTURE(c.text);
    auto r = gvla::parse_path(c.text, st);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == c.code);
    CHECK(r.error().offset == c.offset);
  }
  auto think = strict_settings(true);
  CHECK(gvla::parse_path("<think>x</think><ans>[(0.5, 0.1, 0.1)]</ans>", think));
  CHECK(gvla::parse_path("x</think>\n<ans>[(0.5, 0.1, 0.1)]</ans>", think));
  CHECK(gvla::parse_path("<ans>[(0.5, 0.1, 0.1)]</ans>", think));
  CHECK_FALSE(gvla::parse_path("<think>a<b</think><ans>[(0.5, 0.1, 0.1)]</ans>", think));
  CHECK_FALSE(gvla::parse_path("<think>x</think>\n\n\n<ans>[(0.5, 0.1, 0.1)]</ans>", think));
  CHECK_FALSE(gvla::parse_path("<think>\xFF</think><ans>[(0.5, 0.1, 0.1)]</ans>", think));
  think.form.max_reasoning_chars = 4;
  CHECK(gvla::parse_path("<think>\xC3\xA9\xC3\xA9\xC3\xA9\xC3\xA9</think><ans>[(0.5, 0.1, 0.1)]</ans>", think));
  auto long_think = gvla::parse_path("<think>abcde</think><ans>[(0.5, 0.1, 0.1)]</ans>", think);
  REQUIRE_FALSE(long_think);
  CHECK(long_think.error().code == parse_errc::too_large);
  // A smaller form: the grammar and strict mode follow it.
  gvla::path_form small;
  small.max_points = 2;
  small.max_action_run = 1;
  const gbnf_grammar g(gvla::path_gbnf(small));
  auto st_small = st;
  st_small.form = small;
  for (const char* t : {"<ans>[(0.1, 0.1, 0.1), (0.1, 0.1, 0.1)]</ans>", "<ans>[(0.1, 0.1, 0.1), (0.1, 0.1, 0.1), (0.1, 0.1, 0.1)]</ans>",
                        "<ans>[<action>Grasp</action>, (0.1, 0.1, 0.1), <action>Grasp</action>]</ans>",
                        "<ans>[<action>Grasp</action>, <action>Grasp</action>, (0.1, 0.1, 0.1)]</ans>"}) {
    CAPTURE(t);
    CHECK(g.accepts(t) == gvla::parse_path(t, st_small).has_value());
  }
}

TEST_CASE("JSON path GBNF: admits only schema-valid documents, and the canonical ones") {
  const gbnf_grammar g(gvla::path_json_gbnf());
  auto st = strict_settings();
  std::mt19937 rng{5};
  std::size_t admitted_mutants = 0, mutants = 0;
  for (int i = 0; i < 2000; ++i) {
    const std::string doc = g.generate(rng);
    auto r = gvla::parse_path_json(doc, st);
    REQUIRE_MESSAGE(r, std::string(doc + " : " + (r ? std::string() : r.error().what())));
    CHECK(gvla::point_count(r->steps) <= 20);
    for (int k = 0; k < 4; ++k) {
      std::string m = doc;
      gvla_test::mutate_text(m, rng);
      ++mutants;
      if (g.accepts(m)) {
        ++admitted_mutants;
        CHECK_MESSAGE(gvla::parse_path_json(m, st), m);
      }
    }
  }
  MESSAGE("JSON path GBNF: 2000 generated + ", mutants, " mutated, ", admitted_mutants,
          " mutants admitted, every admitted document strictly valid");
  // Canonical JSON answers (compact, values with up to 16 decimals) are admitted.
  for (std::size_t points = 1; points <= 20; ++points) {
    const std::string a = canonical_path(rng, points);
    auto p = gvla::parse_path(a, st);
    REQUIRE(p);
    std::string doc = gvla::to_answer_json(p->steps).dump();
    CHECK_MESSAGE(g.accepts(doc), doc);
  }
  CHECK(g.accepts("{\"steps\":[{\"point\": [0.1234567890123456, 1, 0]}]}"));
  CHECK_FALSE(g.accepts("{\"steps\":[{\"point\": [0.12345678901234567, 1, 0]}]}"));  // 17 decimals
  CHECK_FALSE(g.accepts("{\"steps\":[{\"point\": [708.129e28, 1, 0]}]}"));
  CHECK_FALSE(g.accepts("{\"steps\":[{\"point\": [1.5, 1, 0]}]}"));
}

TEST_CASE("JSON path answers: tolerated wrappers and exact errors") {
  auto ok = gvla::parse_path_json("<think>(0.9, 0.9, 0.9)</think>\n```json\n{\"steps\": [{\"point\": [0.1, 0.2, 0.3]}, "
                                  "{\"action\": \"Grasp\"}]}\n```");
  REQUIRE(ok);
  REQUIRE(ok->steps.size() == 2);
  CHECK(ok->steps[0].p_unit == Eigen::Vector3d(0.1, 0.2, 0.3));
  CHECK(ok->steps[1].action == gvla::gripper_action::grasp);
  CHECK(ok->warnings.size() == 2);
  struct bad {
    std::string text;
    gvla::parse_errc code;
    std::optional<std::size_t> index;
  };
  const std::vector<bad> cases{
      {"", gvla::parse_errc::empty_answer, {}},
      {"{\"steps\": [", gvla::parse_errc::unexpected_character, {}},
      {"[1, 2]", gvla::parse_errc::missing_field, {}},
      {"{\"steps\": {}}", gvla::parse_errc::bad_value, {}},
      {"{\"steps\": []}", gvla::parse_errc::empty_answer, {}},
      {"{\"steps\": [{\"point\": [0.1, 0.2]}]}", gvla::parse_errc::bad_tuple, 0u},
      {"{\"steps\": [{\"action\": \"Grasp\"}, {\"point\": [0.1, \"a\", 0.3]}]}", gvla::parse_errc::bad_number, 1u},
      {"{\"steps\": [{\"action\": \"grasp it\"}]}", gvla::parse_errc::unknown_action, 0u},
      {"{\"steps\": [{\"pose\": [0, 0, 0]}]}", gvla::parse_errc::missing_field, 0u},
      {std::string(20, '[') + std::string(20, ']'), gvla::parse_errc::too_deep, {}},
  };
  for (const auto& c : cases) {
    CAPTURE(c.text);
    auto r = gvla::parse_path_json(c.text);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == c.code);
    CHECK(r.error().index == c.index);
  }
  auto e = gvla::parse_path_json("  {\"steps\": [1,]}");
  REQUIRE_FALSE(e);
  CHECK(e.error().offset == 15u);  // the "]" after the comma
}

TEST_CASE("JSON answers with a number too large for a double are bad_number, not an exception") {
  // nlohmann-json throws out_of_range (406) for such literals even where parse errors are
  // reported; found by the path parser fuzz target.
  for (const char* text : {"88e850te", "{\"path\": [[1e999, 0.2, 0.3]]}"}) {
    CAPTURE(text);
    auto r = gvla::parse_path_json(text);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == gvla::parse_errc::bad_number);
  }
}

TEST_CASE("JSON schemas name the same vocabulary and the constraint helper fills the options") {
  const auto s = gvla::path_json_schema();
  const auto& names = s["properties"]["steps"]["items"]["anyOf"][1]["properties"]["action"]["enum"];
  CHECK(names == nlohmann::json({"Open Gripper", "Close Gripper", "Grasp"}));
  CHECK(s["properties"]["steps"]["items"]["anyOf"][0]["properties"]["point"]["minItems"] == 3);
  CHECK(s["properties"]["steps"]["maxItems"] == 83);
  const auto c = gvla::path_constraint(gvla::output_constraint::kind::gbnf);
  CHECK(c.text == gvla::path_gbnf());
  CHECK(c.gbnf.empty());
  const auto j = gvla::path_constraint(gvla::output_constraint::kind::json_schema);
  CHECK(nlohmann::json::parse(j.text) == s);
  CHECK(j.gbnf == gvla::path_json_gbnf());
  CHECK(gvla::path_constraint(gvla::output_constraint::kind::none).type == gvla::output_constraint::kind::none);
}

TEST_CASE("JSON path answers: a key the format does not name is ignored with a warning at its value") {
  const std::string text = R"({"steps": [{"point": [0.1, 0.2, 0.3], "note": "above"}, {"action": "Grasp"}], "Steps": []})";
  auto r = gvla::parse_path_json(text);
  REQUIRE(r);
  CHECK(r->steps.size() == 2);
  REQUIRE(r->warnings.size() == 2);
  for (const auto& w : r->warnings) CHECK(w.kind == gvla::warning_kind::unknown_key);
  std::set<std::size_t> at;
  for (const auto& w : r->warnings) at.insert(w.offset);
  CHECK(at == std::set<std::size_t>{text.find("\"above\""), text.rfind("[]")});  // at the values, as errors are
  gvla::path_parse_settings strict;
  strict.strict = true;
  CHECK(gvla::parse_path_json(text, strict).error().code == gvla::parse_errc::unexpected_character);
}

TEST_CASE("JSON path answers with a member name twice are bad_value at the second name") {
  using gvla::parse_errc;
  const std::string steps = "```json\n" + std::string(R"({"steps": [{"point": [0.1, 0.2, 0.3]}], "steps": [{"action": "Grasp"}]})") + "\n```";
  auto a = gvla::parse_path_json(steps);
  REQUIRE_FALSE(a);
  CHECK(a.error().code == parse_errc::bad_value);
  CHECK(a.error().offset == steps.rfind("\"steps\""));
  const std::string point = R"({"steps": [{"point": [0.1, 0.2, 0.3], "point": [0.4, 0.5, 0.6]}]})";
  auto b = gvla::parse_path_json(point);
  REQUIRE_FALSE(b);
  CHECK(b.error().code == parse_errc::bad_value);
  CHECK(b.error().offset == point.rfind("\"point\""));
}

TEST_CASE("JSON path answers: Grasp, a step with both keys, strict bounds, offsets at the offending value") {
  using gvla::parse_errc;
  auto g = gvla::parse_path_json(R"({"steps":[{"point":[0.1,0.2,0.3]},{"action":"Grasp"}]})");
  REQUIRE(g);
  REQUIRE(g->steps.size() == 2);
  CHECK(g->steps[1].action == gvla::gripper_action::grasp);
  CHECK(g->steps[1].offset == 34u);
  const std::string both = R"({"steps":[{"point":[0.1,0.2,0.3],"action":"Grasp"}]})";
  auto b = gvla::parse_path_json(both);
  REQUIRE_FALSE(b);
  CHECK(b.error().code == parse_errc::bad_value);
  CHECK(b.error().offset == both.find("\"Grasp\""));
  const std::string huge = R"({"steps": [{"point": [0.1, 6e70461905, 0.3]}]})";
  auto h = gvla::parse_path_json(huge);
  REQUIRE_FALSE(h);
  CHECK(h.error().code == parse_errc::bad_number);
  CHECK(h.error().offset == huge.find("6e7"));
  const std::string word = R"({"steps": [{"point": [0.1, "x", 0.3]}]})";
  CHECK(gvla::parse_path_json(word).error().offset == word.find("\"x\""));
  const std::string act = R"({"steps": [ {"action": "Grab"}]})";
  CHECK(gvla::parse_path_json(act).error().offset == act.find("\"Grab\""));
  auto st = strict_settings();
  const std::string out = R"({"steps": [{"point": [0.1, 708.129e28, 0.3]}]})";
  CHECK(gvla::parse_path_json(out).has_value());  // tolerant: the validator judges the range
  auto o = gvla::parse_path_json(out, st);
  REQUIRE_FALSE(o);
  CHECK(o.error().code == parse_errc::value_out_of_range);
  CHECK(o.error().offset == out.find("708"));
  const std::string extra = R"({"steps": [{"point": [0.1, 0.2, 0.3], "why": 1}]})";
  CHECK(gvla::parse_path_json(extra).has_value());
  CHECK(gvla::parse_path_json(extra, st).error().offset == extra.find("1}"));
  CHECK_FALSE(gvla::parse_path_json("<think>x</think>{\"steps\": [{\"action\": \"Grasp\"}]}", st));
  std::string many = R"({"steps": [)";
  for (int i = 0; i < 84; ++i) many += std::string(i ? "," : "") + R"({"action": "Grasp"})";
  many += "]}";
  CHECK(gvla::parse_path_json(many).has_value());
  CHECK(gvla::parse_path_json(many, st).error().code == parse_errc::too_many_items);
}
