// SPDX-License-Identifier: Apache-2.0
#pragma once

// A GBNF reader, recogniser and random expander for the tests, written to llama.cpp's
// grammar semantics (grammars/README.md of llama.cpp and its parser's behaviour):
//  - rules `name ::= alternatives`, one per line; names are [a-zA-Z0-9-]+ (no '_');
//    `root` is required; every referenced rule must be defined;
//  - elements: "literal" and [class] with the escapes \n \t \r \\ \" \[ \] \xNN \uNNNN
//    \UNNNNNNNN (others are errors); classes with ranges a-z and negation [^...];
//    `.` (any character); rule references; ( groups ) that may span lines;
//  - postfix * + ? {m} {m,} {m,n}; alternation |; comments # to the end of the line;
//  - outside parentheses a newline ends the rule (after `::=` and `|` a newline is allowed);
//  - matching is over Unicode code points of UTF-8 text; invalid UTF-8 matches nothing.
// The recogniser answers membership of the WHOLE text in the language of `root`, by
// memoised sets of end positions (exact for any grammar without left recursion).
// Test code only: throws std::runtime_error on a malformed grammar.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

namespace gvla_test {

class gbnf_grammar {
 public:
  struct alts;
  struct element {
    enum kind { literal, char_class, any, rule_ref, group } k{literal};
    std::u32string text;                                 // literal
    std::vector<std::pair<char32_t, char32_t>> ranges;   // char_class
    bool negated{false};                                 // char_class
    std::string name;                                    // rule_ref
    std::shared_ptr<alts> sub;                           // group; rule_ref (resolved)
    std::size_t min{1}, max{1};                          // repetition; max == npos: unbounded
    std::size_t id{0};                                   // dense index, for the recogniser's memo
  };
  struct alts {
    std::vector<std::vector<element>> seqs;
  };
  static constexpr std::size_t unbounded = static_cast<std::size_t>(-1);

  explicit gbnf_grammar(std::string_view src) : s_(src) {
    skip_space(true);
    while (p_ < s_.size()) {
      const std::string name = rule_name();
      skip_space(false);
      if (s_.substr(p_, 3) != "::=") fail("expected ::=");
      p_ += 3;
      skip_space(true);
      auto a = std::make_shared<alts>(alternatives(false));
      if (std::find(defined_.begin(), defined_.end(), name) != defined_.end()) fail("rule defined twice: " + name);
      if (rules_.count(name)) *rules_[name] = std::move(*a);  // referenced earlier: fill in place
      else rules_[name] = a;
      defined_.push_back(name);
      if (p_ < s_.size() && s_[p_] == '\r') ++p_;
      if (p_ < s_.size() && s_[p_] != '\n') fail("expected a newline or the end after a rule");
      skip_space(true);
    }
    for (const auto& [n, r] : rules_)
      if (std::find(defined_.begin(), defined_.end(), n) == defined_.end()) throw std::runtime_error("gbnf: undefined rule " + n);
    if (!rules_.count("root")) throw std::runtime_error("gbnf: no root rule");
  }

  [[nodiscard]] std::size_t rule_count() const { return defined_.size(); }

  /// Whole-text membership in the language of `root`.
  [[nodiscard]] bool accepts(std::string_view utf8) const {
    std::u32string t;
    if (!decode(utf8, t)) return false;
    matcher m{t, std::vector<std::int32_t>(elements_ * (t.size() + 1), -1), {}};
    for (std::size_t e : m.match_alts(*rules_.at("root"), 0))
      if (e == t.size()) return true;
    return false;
  }

  /// A random member of the language (repetitions uniform in [min, min(max, min + cap)],
  /// at the bound max once in `bound_every`; characters of negated classes and `.` drawn from a pool).
  [[nodiscard]] std::string generate(std::mt19937& rng, std::size_t cap = 6, unsigned bound_every = 8) const {
    std::u32string out;
    expand(*rules_.at("root"), rng, out, cap, bound_every, 0);
    return encode(out);
  }

  static std::string encode(const std::u32string& s) {
    std::string o;
    for (char32_t c : s) {
      if (c < 0x80) {
        o += static_cast<char>(c);
      } else if (c < 0x800) {
        o += static_cast<char>(0xC0 | (c >> 6));
        o += static_cast<char>(0x80 | (c & 0x3F));
      } else if (c < 0x10000) {
        o += static_cast<char>(0xE0 | (c >> 12));
        o += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
        o += static_cast<char>(0x80 | (c & 0x3F));
      } else {
        o += static_cast<char>(0xF0 | (c >> 18));
        o += static_cast<char>(0x80 | ((c >> 12) & 0x3F));
        o += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
        o += static_cast<char>(0x80 | (c & 0x3F));
      }
    }
    return o;
  }

  static bool decode(std::string_view s, std::u32string& out) {
    for (std::size_t i = 0; i < s.size();) {
      const auto c = static_cast<unsigned char>(s[i]);
      const std::size_t len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
      if (len == 0 || i + len > s.size()) return false;
      char32_t cp = len == 1 ? c : (c & (0xFFu >> (len + 1)));
      for (std::size_t k = 1; k < len; ++k) {
        const auto d = static_cast<unsigned char>(s[i + k]);
        if ((d & 0xC0) != 0x80) return false;
        cp = (cp << 6) | (d & 0x3Fu);
      }
      static constexpr char32_t least[] = {0, 0, 0x80, 0x800, 0x10000};
      if (cp < least[len] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
      out.push_back(cp);
      i += len;
    }
    return true;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error("gbnf: " + what + " at byte " + std::to_string(p_));
  }
  static bool word_char(char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-';
  }
  void skip_space(bool newline_ok) {
    while (p_ < s_.size()) {
      const char c = s_[p_];
      if (c == '#') {
        while (p_ < s_.size() && s_[p_] != '\n' && s_[p_] != '\r') ++p_;
      } else if (c == ' ' || c == '\t' || (newline_ok && (c == '\n' || c == '\r'))) {
        ++p_;
      } else {
        break;
      }
    }
  }
  std::string rule_name() {
    const std::size_t b = p_;
    while (p_ < s_.size() && word_char(s_[p_])) ++p_;
    if (p_ == b) fail("expected a rule name");
    return std::string(s_.substr(b, p_ - b));
  }
  std::size_t hex(std::size_t digits) {
    std::size_t v = 0;
    for (std::size_t k = 0; k < digits; ++k, ++p_) {
      if (p_ >= s_.size()) fail("unexpected end in an escape");
      const char c = s_[p_];
      int d = (c >= '0' && c <= '9') ? c - '0' : (c >= 'a' && c <= 'f') ? c - 'a' + 10 : (c >= 'A' && c <= 'F') ? c - 'A' + 10 : -1;
      if (d < 0) fail("expected a hex digit");
      v = v * 16 + static_cast<std::size_t>(d);
    }
    return v;
  }
  // One (possibly escaped) character of a literal or a class, as a code point.
  char32_t one_char() {
    if (p_ >= s_.size()) fail("unexpected end");
    if (s_[p_] == '\\') {
      ++p_;
      if (p_ >= s_.size()) fail("unexpected end after '\\'");
      const char e = s_[p_++];
      switch (e) {
        case 'x': return static_cast<char32_t>(hex(2));
        case 'u': return static_cast<char32_t>(hex(4));
        case 'U': return static_cast<char32_t>(hex(8));
        case 't': return U'\t';
        case 'r': return U'\r';
        case 'n': return U'\n';
        case '\\': case '"': case '[': case ']': return static_cast<char32_t>(e);
        default: fail(std::string("unknown escape \\") + e);
      }
    }
    std::u32string cp;
    const auto c = static_cast<unsigned char>(s_[p_]);
    const std::size_t len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : 4;
    if (!decode(s_.substr(p_, len), cp) || cp.size() != 1) fail("invalid UTF-8 in the grammar");
    p_ += len;
    return cp[0];
  }
  alts alternatives(bool nested) {
    alts a;
    a.seqs.push_back(sequence(nested));
    while (p_ < s_.size() && s_[p_] == '|') {
      ++p_;
      skip_space(true);
      a.seqs.push_back(sequence(nested));
    }
    return a;
  }
  std::vector<element> sequence(bool nested) {
    std::vector<element> seq;
    while (p_ < s_.size()) {
      const char c = s_[p_];
      element e;
      if (c == '"') {
        ++p_;
        e.k = element::literal;
        while (true) {
          if (p_ >= s_.size()) fail("unterminated literal");
          if (s_[p_] == '"') break;
          e.text += one_char();
        }
        ++p_;
      } else if (c == '[') {
        ++p_;
        e.k = element::char_class;
        if (p_ < s_.size() && s_[p_] == '^') {
          e.negated = true;
          ++p_;
        }
        while (true) {
          if (p_ >= s_.size()) fail("unterminated character class");
          if (s_[p_] == ']') break;
          const char32_t lo = one_char();
          char32_t hi = lo;
          if (p_ + 1 < s_.size() && s_[p_] == '-' && s_[p_ + 1] != ']') {
            ++p_;
            hi = one_char();
          }
          e.ranges.emplace_back(lo, hi);
        }
        ++p_;
      } else if (c == '.') {
        ++p_;
        e.k = element::any;
      } else if (c == '(') {
        ++p_;
        skip_space(true);
        e.k = element::group;
        e.sub = std::make_shared<alts>(alternatives(true));
        if (p_ >= s_.size() || s_[p_] != ')') fail("expected ')'");
        ++p_;
      } else if (word_char(c)) {
        e.k = element::rule_ref;
        e.name = rule_name();
        auto& r = rules_[e.name];
        if (!r) r = std::make_shared<alts>();
        e.sub = r;
      } else {
        break;  // '|', ')', newline, end: the caller decides
      }
      skip_space(nested);
      if (p_ < s_.size() && (s_[p_] == '*' || s_[p_] == '+' || s_[p_] == '?')) {
        e.min = s_[p_] == '+' ? 1 : 0;
        e.max = s_[p_] == '?' ? 1 : unbounded;
        ++p_;
        skip_space(nested);
      } else if (p_ < s_.size() && s_[p_] == '{') {
        ++p_;
        skip_space(nested);
        e.min = number();
        skip_space(nested);
        e.max = e.min;
        if (p_ < s_.size() && s_[p_] == ',') {
          ++p_;
          skip_space(nested);
          e.max = (p_ < s_.size() && s_[p_] >= '0' && s_[p_] <= '9') ? number() : unbounded;
          skip_space(nested);
        }
        if (p_ >= s_.size() || s_[p_] != '}') fail("expected '}'");
        if (e.max < e.min) fail("repetition with max < min");
        ++p_;
        skip_space(nested);
      }
      e.id = elements_++;
      seq.push_back(std::move(e));
    }
    return seq;
  }
  std::size_t number() {
    const std::size_t b = p_;
    std::size_t v = 0;
    while (p_ < s_.size() && s_[p_] >= '0' && s_[p_] <= '9') v = v * 10 + static_cast<std::size_t>(s_[p_++] - '0');
    if (p_ == b) fail("expected a number");
    return v;
  }

  struct matcher {
    const std::u32string& t;
    std::vector<std::int32_t> where;            // [element id * (size + 1) + position] -> index into `store`, or -1
    std::deque<std::vector<std::size_t>> store;  // end positions (a deque: references stay valid)

    static void add(std::vector<std::size_t>& v, std::size_t x) {
      if (std::find(v.begin(), v.end(), x) == v.end()) v.push_back(x);
    }
    bool terminal_at(const element& e, std::size_t p) const {
      if (p >= t.size()) return false;
      if (e.k == element::any) return true;
      bool in = false;
      for (const auto& [lo, hi] : e.ranges) in = in || (t[p] >= lo && t[p] <= hi);
      return in != e.negated;
    }
    void match_once(const element& e, std::size_t pos, std::vector<std::size_t>& out) {
      switch (e.k) {
        case element::literal:
          if (pos + e.text.size() <= t.size() && t.compare(pos, e.text.size(), e.text) == 0) out.push_back(pos + e.text.size());
          break;
        case element::char_class:
        case element::any:
          if (terminal_at(e, pos)) out.push_back(pos + 1);
          break;
        case element::rule_ref:
        case element::group: out = match_alts(*e.sub, pos); break;
      }
    }
    const std::vector<std::size_t>& match_element(const element& e, std::size_t pos) {
      const std::size_t slot = e.id * (t.size() + 1) + pos;
      if (where[slot] >= 0) return store[static_cast<std::size_t>(where[slot])];
      std::vector<std::size_t> result;
      if (e.k == element::char_class || e.k == element::any) {
        // One character per repetition: the ends are consecutive positions.
        std::size_t p = pos, k = 0;
        if (e.min == 0) result.push_back(pos);
        while (k < e.max && terminal_at(e, p)) {
          ++p;
          ++k;
          if (k >= e.min) result.push_back(p);
        }
      } else {
        // Literals, groups and rules: small end sets, plain vectors with linear search.
        std::vector<std::size_t> frontier{pos}, next, once;
        auto has = [](const std::vector<std::size_t>& v, std::size_t x) { return std::find(v.begin(), v.end(), x) != v.end(); };
        if (e.min == 0) result.push_back(pos);
        for (std::size_t k = 1; k <= e.max && !frontier.empty(); ++k) {
          next.clear();
          for (std::size_t p : frontier) {
            once.clear();
            match_once(e, p, once);
            for (std::size_t q : once)
              // Past the minimum, a position reached before adds nothing new (fewer repetitions left).
              if ((k < e.min || !has(result, q)) && !has(next, q)) next.push_back(q);
          }
          if (k >= e.min) result.insert(result.end(), next.begin(), next.end());
          std::swap(frontier, next);
        }
      }
      where[slot] = static_cast<std::int32_t>(store.size());
      store.push_back(std::move(result));
      return store.back();
    }
    std::vector<std::size_t> match_alts(const alts& a, std::size_t pos) {
      std::vector<std::size_t> out, cur, next;
      for (const auto& seq : a.seqs) {
        cur.assign(1, pos);
        for (const auto& e : seq) {
          next.clear();
          for (std::size_t p : cur)
            for (std::size_t q : match_element(e, p)) add(next, q);
          std::swap(cur, next);
          if (cur.empty()) break;
        }
        for (std::size_t q : cur) add(out, q);
      }
      return out;
    }
  };

  void expand(const alts& a, std::mt19937& rng, std::u32string& out, std::size_t cap, unsigned bound_every, int depth) const {
    if (a.seqs.empty()) return;
    if (depth > 64) throw std::runtime_error("gbnf: expansion too deep");
    const auto& seq = a.seqs[rng() % a.seqs.size()];
    for (const auto& e : seq) {
      std::size_t hi = e.max == unbounded ? e.min + cap : std::min(e.max, e.min + cap);
      std::size_t reps = e.min + rng() % (hi - e.min + 1);
      if (e.max != unbounded && rng() % bound_every == 0) reps = e.max;  // reach the bound now and then
      for (std::size_t r = 0; r < reps; ++r) {
        switch (e.k) {
          case element::literal: out += e.text; break;
          case element::char_class:
          case element::any: out += pick(e, rng); break;
          case element::rule_ref:
          case element::group: expand(*e.sub, rng, out, cap, bound_every, depth + 1); break;
        }
      }
    }
  }
  static char32_t pick(const element& e, std::mt19937& rng) {
    if (e.k == element::char_class && !e.negated) {
      const auto& [lo, hi] = e.ranges[rng() % e.ranges.size()];
      return lo + static_cast<char32_t>(rng() % (hi - lo + 1));
    }
    static constexpr char32_t pool[] = {U'a', U'Z', U'7', U' ', U'\n', U'\t', U'(', U',', U'.', U'>', U'/',
                                        U'"', U'\u00E9', U'\u4E2D', U'\u27E8', U'\U0001F600', U'<', U']'};
    for (int tries = 0; tries < 100; ++tries) {
      const char32_t c = pool[rng() % std::size(pool)];
      bool in = false;
      for (const auto& [lo, hi] : e.ranges) in = in || (c >= lo && c <= hi);
      if (e.k == element::any || !in) return c;
    }
    throw std::runtime_error("gbnf: no character for a negated class");
  }

  std::string_view s_;
  std::size_t p_{0};
  std::map<std::string, std::shared_ptr<alts>> rules_;
  std::vector<std::string> defined_;
  std::size_t elements_{0};
};

/// One random edit of `s` (seeded): insert / delete / replace a character from an
/// alphabet of the answers' own characters and their near misses, delete or duplicate a
/// span (which also pushes repetitions past their bounds), swap neighbours, or replace
/// a number with another shape. Mutants may stay in the language; the tests compare.
inline void mutate_text(std::string& s, std::mt19937& rng) {
  static const std::vector<std::string> alphabet{
      " ", ",", "(", ")", "[", "]", "{", "}", "0", "1", "5", "9", ".", "-", "+", "\t", "\n", "\r", "<", ">", "/",
      "a", "A", "z", "_", "e", "E", "\"", ":", "'", "\xC3\xA9", "\xEF\xBC\x8C", "\xE2\x9F\xA8", "#", "\\"};
  static const std::vector<std::string> numbers{"1.5",  "0.1234", "-0.1", "0",    ".5",    "1.0001", "0.",
                                                "2.0",  "1e-1",   "0.10", "1.00", "0.999", "1",      "00.1",
                                                "0.0",  "1.000",  "0.5e0", "10",  "0.12345678901234567"};
  auto at = [&](std::size_t n) { return n == 0 ? std::size_t{0} : static_cast<std::size_t>(rng() % n); };
  switch (rng() % 8) {
    case 0: s.insert(at(s.size() + 1), alphabet[at(alphabet.size())]); break;
    case 1:
      if (!s.empty()) s.erase(at(s.size()), 1);
      break;
    case 2:
      if (!s.empty()) s.replace(at(s.size()), 1, alphabet[at(alphabet.size())]);
      break;
    case 3: {
      if (s.empty()) break;
      const std::size_t b = at(s.size()), n = 1 + at(std::min<std::size_t>(40, s.size() - b));
      s.erase(b, n);
      break;
    }
    case 4: {
      if (s.empty()) break;
      const std::size_t b = at(s.size()), n = 1 + at(std::min<std::size_t>(300, s.size() - b));
      const std::string span = s.substr(b, n);
      for (std::size_t r = 0, times = 1 + at(30); r < times; ++r) s.insert(b, span);
      break;
    }
    case 5:
      if (s.size() >= 2) {
        const std::size_t b = at(s.size() - 1);
        std::swap(s[b], s[b + 1]);
      }
      break;
    default: {
      // Replace a number token (a digit run with its dot) by another shape.
      std::vector<std::size_t> starts;
      for (std::size_t i = 0; i < s.size(); ++i)
        if (s[i] >= '0' && s[i] <= '9' && (i == 0 || !((s[i - 1] >= '0' && s[i - 1] <= '9') || s[i - 1] == '.'))) starts.push_back(i);
      if (starts.empty()) break;
      const std::size_t b = starts[at(starts.size())];
      std::size_t e = b;
      while (e < s.size() && ((s[e] >= '0' && s[e] <= '9') || s[e] == '.')) ++e;
      s.replace(b, e - b, numbers[at(numbers.size())]);
      break;
    }
  }
}

}  // namespace gvla_test
