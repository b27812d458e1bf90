// SPDX-License-Identifier: Apache-2.0
// libFuzzer: an HTTP answer body (chat completion, error object) of arbitrary bytes gives
// a completion or a coded error, never a crash, an exception or a recursive dump.
#include "gvla/backends/http_llm.hpp"

#include <cstdint>
#include <cstdlib>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view body(reinterpret_cast<const char*>(data), size);
  auto c = gvla::parse_chat_response(body);
  if (!c && c.error().code != gvla::backend_errc::bad_response) std::abort();
  if (!c && c.error().message.empty()) std::abort();
  return 0;
}
