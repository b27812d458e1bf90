// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Internal: the fixed 64-bit string hash of the knowledge area (item ids in
/// `item.hpp`, the feature hashing of `embedder.hpp`). The same value on every machine
/// and run (no `std::hash`), so ids and embeddings are reproducible.

#include <cstdint>
#include <string_view>

namespace gvla::detail {

/// @brief 64-bit FNV-1a, fixed constants: the same value on every machine and run.
[[nodiscard]] constexpr std::uint64_t fnv1a64(std::string_view s,
                                              std::uint64_t h = 0xcbf29ce484222325ull) noexcept {
  for (unsigned char c : s) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}

/// @brief A strong finaliser (splitmix64) applied after FNV-1a for better low bits.
[[nodiscard]] constexpr std::uint64_t mix64(std::uint64_t x) noexcept {
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ull;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebull;
  x ^= x >> 31;
  return x;
}

}  // namespace gvla::detail
