// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: PLY parsing (ASCII and binary little-endian), and re-encoding what parsed.
#include "gvla/io/ply.hpp"

#include <cstddef>
#include <cstdint>
#include <span>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto c = gvla::io::parse_ply(std::span<const std::uint8_t>(data, size));
  if (!c) return 0;
  if (!c->consistent()) __builtin_trap();
  for (const auto& p : c->xyz)
    if (!p.allFinite()) __builtin_trap();
  if (c->size() > 100000) return 0;
  // A parsed cloud re-encodes and parses back to itself.
  for (const auto fmt : {gvla::io::ply_format::ascii, gvla::io::ply_format::binary_little_endian}) {
    auto back = gvla::io::parse_ply(gvla::io::encode_ply(*c, fmt));
    if (!back || back->xyz != c->xyz || back->rgb != c->rgb) __builtin_trap();
  }
  return 0;
}
