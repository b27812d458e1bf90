// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/embedder.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <ostream>

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace {

double cosine(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return s;
}

std::uint64_t bits_hash(const std::vector<float>& v) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (float f : v) {
    std::uint32_t u;
    std::memcpy(&u, &f, 4);
    for (int k = 0; k < 4; ++k) {
      h ^= (u >> (8 * k)) & 0xFFu;
      h *= 0x100000001b3ull;
    }
  }
  return h;
}

}  // namespace

TEST_CASE("hashing_embedder: dimension, unit norm, zero for empty") {
  gvla::hashing_embedder e;
  CHECK(e.dimension() == 384);
  auto v = e.embed("put the red cube in the bowl").value();
  REQUIRE(v.size() == 384);
  double n = 0;
  for (float x : v) n += double(x) * x;
  CHECK(n == doctest::Approx(1.0).epsilon(1e-6));
  auto z = e.embed("  ,.;!  ").value();
  for (float x : z) CHECK(x == 0.0f);
  CHECK(e.embed("").value() == z);
  gvla::hashing_embedder small(gvla::hashing_embedder_settings{.dimension = 16});
  CHECK(small.embed("cube").value().size() == 16);
  CHECK_THROWS_AS(gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 0}), std::invalid_argument);
  std::vector<float> wrong(3);
  CHECK_THROWS_AS(e.embed_into("x", wrong), std::invalid_argument);
}

TEST_CASE("hashing_embedder is deterministic and case-insensitive") {
  gvla::hashing_embedder e;
  const auto a = e.embed("Pick up the RED cube").value();
  CHECK(a == e.embed("pick up the red cube").value());
  CHECK(a == gvla::hashing_embedder{}.embed("pick   up the red cube!").value());
  // Pinned: identical bits on every machine (integer hashing, double accumulation, one rounding).
  const auto h = bits_hash(e.embed("pick up the red cube").value());
  CHECK(h == 0x5df716b3ff7a4972ull);
  // A different seed gives a different hash family.
  gvla::hashing_embedder s1(gvla::hashing_embedder_settings{.seed = 1});
  CHECK(s1.embed("pick up the red cube").value() != a);
  // Word order matters through bigrams.
  CHECK(e.embed("cube red").value() != e.embed("red cube").value());
}

TEST_CASE("hashing_embedder ranks related texts closer") {
  gvla::hashing_embedder e;
  const auto q = e.embed("pick up the red cube").value();
  const auto near = e.embed("pick up the blue cube").value();
  const auto far = e.embed("open the drawer slowly").value();
  CHECK(cosine(q, near) > 0.5);
  CHECK(cosine(q, far) < 0.2);
  CHECK(cosine(q, near) > cosine(q, far));
  // Character n-grams relate inflections.
  CHECK(cosine(e.embed("cubes").value(), e.embed("cube").value()) > 0.2);
}

TEST_CASE("l2_normalise handles zero and non-finite") {
  std::vector<float> v{3.0f, 4.0f};
  CHECK(gvla::l2_normalise(v) == doctest::Approx(5.0));
  CHECK(v[0] == doctest::Approx(0.6f));
  CHECK(v[1] == doctest::Approx(0.8f));
  std::vector<float> z{0.0f, 0.0f};
  CHECK(gvla::l2_normalise(z) == 0.0);
  CHECK(z[0] == 0.0f);
  std::vector<float> big{3e38f, 3e38f};  // the norm overflows float but not double
  gvla::l2_normalise(big);
  CHECK(big[0] == doctest::Approx(0.70710678f));
}
