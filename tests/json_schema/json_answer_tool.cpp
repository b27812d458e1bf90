// SPDX-License-Identifier: Apache-2.0
// Test helper for check_schemas.py: prints gvla's JSON schemas, and gvla's verdicts on
// JSON answers (one JSON-encoded document per input line -> "strict tolerant" as 1/0).
//   json_answer_tool schema path|asm
//   json_answer_tool check path|asm  < lines
#include "gvla/perception/asm_grammar.hpp"
#include "gvla/planning/grammar.hpp"

#include <iostream>
#include <string>

int main(int argc, char** argv) {
  if (argc != 3) return 2;
  const std::string mode = argv[1], which = argv[2];
  if (which != "path" && which != "asm") return 2;
  if (mode == "schema") {
    std::cout << (which == "path" ? gvla::path_json_schema() : gvla::asm_json_schema()).dump() << "\n";
    return 0;
  }
  if (mode != "check") return 2;
  std::string line;
  while (std::getline(std::cin, line)) {
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_string()) return 3;
    const std::string doc = j.get<std::string>();
    bool strict = false, tolerant = false;
    if (which == "path") {
      gvla::path_parse_settings st;
      tolerant = gvla::parse_path_json(doc, st).has_value();
      st.strict = true;
      strict = gvla::parse_path_json(doc, st).has_value();
    } else {
      gvla::asm_parse_options st;
      tolerant = gvla::parse_asm_json(doc, st).has_value();
      st.strict = true;
      strict = gvla::parse_asm_json(doc, st).has_value();
    }
    std::cout << strict << ' ' << tolerant << '\n';
  }
  return 0;
}
