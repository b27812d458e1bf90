// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/embedder.hpp"

#include "test_util.hpp"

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
  const gvla::hashing_embedder zero(gvla::hashing_embedder_settings{.dimension = 0});  // kept, not thrown
  REQUIRE_FALSE(zero.embed("x"));
  CHECK(zero.embed("x").error().code == gvla::knowledge_errc::invalid_settings);
  std::vector<float> wrong(3);
  CHECK_THROWS_AS((void)e.embed_into("x", wrong), std::invalid_argument);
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

TEST_CASE("hashing_embedder_settings::validate: every field, and embed / embed_into return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::knowledge_errc::invalid_settings;
  CHECK(gvla::hashing_embedder_settings{}.validate());
  gvla::hashing_embedder_settings s;
  std::string field;
  SUBCASE("dimension") {
    field = "hashing_embedder_settings::dimension";
    s.dimension = (std::size_t{1} << 20) + 1;
    check_setting_error(s.validate(), bad, field);
    s.dimension = 0;
  }
  SUBCASE("unigram_weight") {
    field = "hashing_embedder_settings::unigram_weight";
    s.unigram_weight = -1.0f;
  }
  SUBCASE("bigram_weight") {
    field = "hashing_embedder_settings::bigram_weight";
    s.bigram_weight = std::numeric_limits<float>::quiet_NaN();
  }
  SUBCASE("char_weight") {
    field = "hashing_embedder_settings::char_weight";
    s.char_weight = std::numeric_limits<float>::infinity();
  }
  SUBCASE("char_ngram and seed: any value") {
    s.char_ngram = 0;
    s.seed = ~std::uint64_t{0};
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    const gvla::hashing_embedder e(s);
    check_setting_error(e.embed("pick up the cube"), bad, field);
    std::vector<float> out(e.dimension() <= 4096 ? e.dimension() : 0, 7.0f);
    if (out.size() == e.dimension()) {
      check_setting_error(e.embed_into("cube", out), bad, field);
      for (float v : out) CHECK(v == 7.0f);  // untouched
    }
  }
}
