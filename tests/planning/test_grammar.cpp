// SPDX-License-Identifier: Apache-2.0
#include "gvla/planning/grammar.hpp"

#include <doctest/doctest.h>

#include <map>
#include <memory>
#include <random>
#include <stdexcept>

namespace {

// ---------------------------------------------------------------------------
// A small GBNF reader and random expander: rules `name ::= alt | alt`, elements
// "literal", [class] (ranges, no negation), rule names, ( groups ), postfix * + ?.
// ---------------------------------------------------------------------------
struct node;
using seq = std::vector<node>;
struct node {
  enum kind { lit, cls, ref, group } k{lit};
  std::string text;                            // lit: the string; cls: the expanded set; ref: the rule name
  std::shared_ptr<std::vector<seq>> alts;      // group
  char quant{0};                               // 0, '*', '+', '?'
};

class gbnf {
 public:
  explicit gbnf(std::string_view src) : s_(src) {
    while (skip_ws_nl(), p_ < s_.size()) {
      const std::string name = ident();
      skip_ws();
      expect("::=");
      rules_[name] = alternatives();
    }
    for (const auto& [n, r] : rules_) check_refs(r);
  }
  [[nodiscard]] std::string generate(std::mt19937& rng, int max_depth = 12) const {
    std::string out;
    expand_alts(rules_.at("root"), rng, out, 0, max_depth);
    return out;
  }
  [[nodiscard]] std::size_t rule_count() const { return rules_.size(); }

 private:
  void skip_ws() {
    while (p_ < s_.size() && (s_[p_] == ' ' || s_[p_] == '\t')) ++p_;
  }
  void skip_ws_nl() {
    while (p_ < s_.size()) {
      if (s_[p_] == '#') {
        while (p_ < s_.size() && s_[p_] != '\n') ++p_;
      } else if (s_[p_] == ' ' || s_[p_] == '\t' || s_[p_] == '\n') {
        ++p_;
      } else {
        break;
      }
    }
  }
  void expect(std::string_view t) {
    if (s_.substr(p_, t.size()) != t) throw std::runtime_error("gbnf: expected " + std::string(t) + " at " + std::to_string(p_));
    p_ += t.size();
  }
  std::string ident() {
    const std::size_t b = p_;
    while (p_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[p_])) || s_[p_] == '-' || s_[p_] == '_')) ++p_;
    if (p_ == b) throw std::runtime_error("gbnf: expected a rule name at " + std::to_string(p_));
    return std::string(s_.substr(b, p_ - b));
  }
  std::vector<seq> alternatives() {
    std::vector<seq> alts(1);
    while (true) {
      skip_ws();
      if (p_ >= s_.size() || s_[p_] == '\n' || s_[p_] == ')') break;
      if (s_[p_] == '|') {
        ++p_;
        alts.emplace_back();
        continue;
      }
      node n;
      if (s_[p_] == '"') {
        ++p_;
        n.k = node::lit;
        while (s_.at(p_) != '"') {
          if (s_[p_] == '\\') ++p_;
          n.text += s_.at(p_++);
        }
        ++p_;
      } else if (s_[p_] == '[') {
        ++p_;
        n.k = node::cls;
        while (s_.at(p_) != ']') {
          const char a = s_[p_++];
          if (s_.at(p_) == '-' && s_.at(p_ + 1) != ']') {
            const char b = s_[p_ + 1];
            for (char c = a; c <= b; ++c) n.text += c;
            p_ += 2;
          } else {
            n.text += a;
          }
        }
        ++p_;
      } else if (s_[p_] == '(') {
        ++p_;
        n.k = node::group;
        n.alts = std::make_shared<std::vector<seq>>(alternatives());
        expect(")");
      } else {
        n.k = node::ref;
        n.text = ident();
      }
      if (p_ < s_.size() && (s_[p_] == '*' || s_[p_] == '+' || s_[p_] == '?')) n.quant = s_[p_++];
      alts.back().push_back(std::move(n));
    }
    return alts;
  }
  void check_refs(const std::vector<seq>& alts) const {
    for (const auto& sq : alts)
      for (const auto& n : sq) {
        if (n.k == node::ref && !rules_.count(n.text)) throw std::runtime_error("gbnf: undefined rule " + n.text);
        if (n.k == node::group) check_refs(*n.alts);
      }
  }
  void expand_alts(const std::vector<seq>& alts, std::mt19937& rng, std::string& out, int depth, int max_depth) const {
    // Past the depth bound, the first alternative (the shortest by construction) is taken.
    const std::size_t pick = depth >= max_depth ? 0 : rng() % alts.size();
    for (const auto& n : alts[pick]) {
      int reps = 1;
      if (n.quant == '?') reps = depth >= max_depth ? 0 : static_cast<int>(rng() % 2);
      if (n.quant == '*') reps = depth >= max_depth ? 0 : static_cast<int>(rng() % 6);
      if (n.quant == '+') reps = depth >= max_depth ? 1 : 1 + static_cast<int>(rng() % 5);
      for (int r = 0; r < reps; ++r) {
        switch (n.k) {
          case node::lit: out += n.text; break;
          case node::cls: out += n.text[rng() % n.text.size()]; break;
          case node::ref: expand_alts(rules_.at(n.text), rng, out, depth + 1, max_depth); break;
          case node::group: expand_alts(*n.alts, rng, out, depth + 1, max_depth); break;
        }
      }
    }
  }
  std::string_view s_;
  std::size_t p_{0};
  std::map<std::string, std::vector<seq>> rules_;
};

/// A mutation that makes any canonical answer invalid; returns false when it does not apply.
bool mutate(std::string& s, int kind, std::mt19937& rng) {
  auto nth = [&](std::string_view what) -> std::size_t {
    std::vector<std::size_t> at;
    for (std::size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) at.push_back(p);
    return at.empty() ? std::string::npos : at[rng() % at.size()];
  };
  std::size_t p = 0;
  switch (kind) {
    case 0:  // drop the closing tag
      s.resize(s.rfind("</ans>"));
      return true;
    case 1:  // a letter inside a number
      if ((p = nth("0.")) == std::string::npos) return false;
      s.insert(p + 1, "x");
      return true;
    case 2:  // drop a closing parenthesis
      if ((p = nth(")")) == std::string::npos) return false;
      s.erase(p, 1);
      return true;
    case 3:  // an unknown action / a label-less object
      if ((p = nth("Grasp")) != std::string::npos) {
        s.replace(p, 5, "Graps");
        return true;
      }
      return false;
    case 4:  // drop the opening tag
      s.erase(0, 5);
      return true;
    default:  // drop the last number of a tuple (and its comma)
      if ((p = nth(")")) == std::string::npos) return false;
      {
        const std::size_t c = s.rfind(',', p);
        if (c == std::string::npos || s.rfind('(', p) > c) return false;
        s.erase(c, p - c);
      }
      return true;
  }
}

}  // namespace

TEST_CASE("path grammar: every random answer parses strictly without warnings; mutations are rejected") {
  const std::string g = gvla::path_gbnf();
  const gbnf grammar(g);
  CHECK(grammar.rule_count() == 6);
  CHECK(g.find("\"Close Gripper\"") != std::string::npos);
  std::mt19937 rng{42};
  gvla::path_parse_settings strict;
  strict.strict = true;
  std::size_t actions = 0, points = 0, rejected = 0, mutated = 0;
  for (int i = 0; i < 2000; ++i) {
    const std::string a = grammar.generate(rng);
    auto r = gvla::parse_path(a, strict);
    REQUIRE_MESSAGE(r, std::string(a + " : " + (r ? std::string() : r.error().what())));
    CHECK(r->warnings.empty());
    for (const auto& s : r->steps) (s.is_point() ? points : actions) += 1;
    // The canonical re-rendering and the JSON twin give the same steps.
    auto again = gvla::parse_path(gvla::to_answer_text(r->steps), strict);
    REQUIRE(again);
    REQUIRE(again->steps.size() == r->steps.size());
    auto j = gvla::parse_path_json(gvla::to_answer_json(r->steps).dump());
    REQUIRE(j);
    REQUIRE(j->steps.size() == r->steps.size());
    for (std::size_t k = 0; k < r->steps.size(); ++k) {
      CHECK(again->steps[k].same_as(r->steps[k]));
      CHECK(j->steps[k].same_as(r->steps[k]));
    }
    std::string m = a;
    if (mutate(m, static_cast<int>(rng() % 6), rng)) {
      ++mutated;
      auto bad = gvla::parse_path(m);
      CHECK_MESSAGE(!bad, m);
      rejected += bad ? 0 : 1;
    }
  }
  CHECK(points > 2000);
  CHECK(actions > 1000);
  CHECK(mutated > 1000);
  CHECK(rejected == mutated);
}

TEST_CASE("ASM grammar: every random answer parses without warnings; mutations are rejected") {
  const gbnf grammar(gvla::asm_gbnf());
  std::mt19937 rng{42};
  std::size_t mutated = 0, rejected = 0;
  for (int i = 0; i < 1000; ++i) {
    const std::string a = grammar.generate(rng);
    auto r = gvla::parse_asm_answer(a);
    REQUIRE_MESSAGE(r, std::string(a + " : " + (r ? std::string() : r.error().what())));
    CHECK_MESSAGE(r->warnings.empty(), a);
    for (const auto& o : r->objects) CHECK(o.points_n.size() >= 3);
    std::string m = a;
    const int kind = static_cast<int>(rng() % 6);
    if (kind != 3 && mutate(m, kind, rng)) {
      ++mutated;
      auto bad = gvla::parse_asm_answer(m);
      CHECK_MESSAGE(!bad, m);
      rejected += bad ? 0 : 1;
    }
  }
  CHECK(mutated > 500);
  CHECK(rejected == mutated);
}

TEST_CASE("JSON schemas name the same vocabulary and the constraint helper fills the options") {
  const auto s = gvla::path_json_schema();
  const auto& names = s["properties"]["steps"]["items"]["anyOf"][1]["properties"]["action"]["enum"];
  CHECK(names == nlohmann::json({"Open Gripper", "Close Gripper", "Grasp"}));
  CHECK(s["properties"]["steps"]["items"]["anyOf"][0]["properties"]["point"]["minItems"] == 3);
  CHECK(gvla::asm_json_schema()["properties"]["objects"]["items"]["properties"]["points"]["minItems"] == 3);
  const auto c = gvla::path_constraint(gvla::output_constraint::kind::gbnf);
  CHECK(c.text == gvla::path_gbnf());
  CHECK(nlohmann::json::parse(gvla::path_constraint(gvla::output_constraint::kind::json_schema).text) == s);
  CHECK(gvla::path_constraint(gvla::output_constraint::kind::none).type == gvla::output_constraint::kind::none);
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

TEST_CASE("JSON ASM answers") {
  auto ok = gvla::parse_asm_json("{\"objects\": [{\"label\": \"cube\", \"points\": [[0.1, 0.2], [0.2, 0.2], [0.3, 0.2]]}]}");
  REQUIRE(ok);
  REQUIRE(ok->objects.size() == 1);
  CHECK(ok->objects[0].label == "cube");
  CHECK(ok->objects[0].points_n[2] == Eigen::Vector2d(0.3, 0.2));
  auto a = gvla::parse_asm_json("{\"objects\": [{\"points\": [[0.1, 0.2], [0.2, 0.2], [0.3, 0.2]]}]}");
  CHECK(a.error().code == gvla::parse_errc::missing_label);
  auto b = gvla::parse_asm_json("{\"objects\": [{\"label\": \"c\", \"points\": [[0.1, 0.2], [0.2, 0.2]]}]}");
  CHECK(b.error().code == gvla::parse_errc::missing_field);
  auto c = gvla::parse_asm_json("{\"objects\": [{\"label\": \"c\", \"points\": [[0.1, 0.2], [0.2, 1.2], [0, 0]]}]}");
  CHECK(c.error().code == gvla::parse_errc::value_out_of_range);
  CHECK(c.error().index == 0u);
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
