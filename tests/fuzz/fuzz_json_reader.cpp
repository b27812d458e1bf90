// SPDX-License-Identifier: Apache-2.0
// libFuzzer: the bounded JSON reader on arbitrary bytes never crashes, hangs or recurses;
// what it accepts is what nlohmann accepts (within the limits) and dumps back to the
// same document; every error has a code and an offset inside the text.
#include "gvla/text/json_reader.hpp"

#include <cstdint>
#include <cstdlib>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  gvla::text::json_limits lim;
  lim.max_depth = 32;
  lim.max_values = 4096;
  auto j = gvla::text::read_json(text, lim);
  if (!j) {
    if (!j.error().offset || *j.error().offset > size) std::abort();
    if (j.error().code != gvla::core_errc::bad_format && j.error().code != gvla::core_errc::too_large) std::abort();
    // A syntax error within the limits is a syntax error for nlohmann too.
    if (j.error().code == gvla::core_errc::bad_format && nlohmann::json::accept(text)) std::abort();
    return 0;
  }
  if (!nlohmann::json::accept(text)) std::abort();
  const auto again = gvla::text::read_json(j->dump(), lim);
  if (!again || *again != *j) std::abort();
  return 0;
}
