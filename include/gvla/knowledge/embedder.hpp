// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `hashing_embedder`: a weight-free text embedder (signed feature hashing of
/// word unigrams, word bigrams and character n-grams), and vector helpers.

#include "gvla/knowledge/concepts.hpp"
#include "gvla/knowledge/detail/hash.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of `hashing_embedder`.
struct hashing_embedder_settings {
  std::size_t dimension{384};   ///< vector length, in [1, 2^20]
  float unigram_weight{1.0f};   ///< weight of each word (finite, >= 0)
  float bigram_weight{0.7f};    ///< weight of each pair of adjacent words (finite, >= 0)
  std::size_t char_ngram{3};    ///< length of the character n-grams (0 = none), bytes; any value
  float char_weight{0.35f};     ///< weight of each character n-gram of "^word$" (finite, >= 0)
  std::uint64_t seed{0};        ///< changes the hash family (0 = the documented default); any value

  /// @brief Nothing, or `knowledge_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = knowledge_errc::invalid_settings;
    if (dimension < 1 || dimension > (std::size_t{1} << 20))
      return setting_error(code, "hashing_embedder_settings::dimension", "must be in [1, 2^20]", dimension);
    const std::pair<const char*, float> weights[] = {{"hashing_embedder_settings::unigram_weight", unigram_weight},
                                                     {"hashing_embedder_settings::bigram_weight", bigram_weight},
                                                     {"hashing_embedder_settings::char_weight", char_weight}};
    for (const auto& [name, w] : weights)
      if (!(std::isfinite(w) && w >= 0.0f)) return setting_error(code, name, "must be finite and >= 0", w);
    return {};
  }
};

/// @brief Text -> `dimension` floats by signed feature hashing, L2-normalised.
///
/// Words are maximal runs of ASCII letters/digits and non-ASCII bytes (so UTF-8 words
/// stay whole), ASCII-lowercased. Each feature (word, adjacent word pair, character
/// n-gram of the word framed as "^word$") is hashed with 64-bit FNV-1a + a splitmix64
/// finaliser; the low bits pick the index, the top bit the sign. The result depends
/// only on the bytes of the text and the settings: the same on every machine and run
/// (no `std::hash`, no locale). Empty / punctuation-only text gives the zero vector.
///
/// Thread-safety: `embed` is const and may be called concurrently.
///
/// Example:
/// ```
/// gvla::hashing_embedder e;                // 384-d
/// auto v = e.embed("put the red cube in the bowl").value();
/// ```
class hashing_embedder {
 public:
  hashing_embedder() = default;
  /// Keeps `s` as given: bad settings are the `invalid_settings` error of `embed` /
  /// `embed_into` (and of a bank built on this embedder), never an exception.
  explicit hashing_embedder(hashing_embedder_settings s) : settings_(s) {}

  [[nodiscard]] std::size_t dimension() const noexcept { return settings_.dimension; }
  [[nodiscard]] const hashing_embedder_settings& settings() const noexcept { return settings_; }

  /// @brief Embeds `text`. Fails only for bad settings (`knowledge_errc::invalid_settings`).
  [[nodiscard]] result<std::vector<float>> embed(std::string_view text) const {
    if (auto ok = settings_.validate(); !ok) return forward_error(ok.error());
    std::vector<float> out(settings_.dimension, 0.0f);
    if (auto ok = embed_into(text, out); !ok) return forward_error(ok.error());
    return out;
  }

  /// @brief Embeds into a caller buffer of `dimension()` floats (no allocation beyond a
  /// scratch accumulator).
  /// @pre `out.size() == dimension()` (else `std::invalid_argument`)
  /// @return nothing, or `knowledge_errc::invalid_settings` (`settings().validate()`; `out` untouched).
  [[nodiscard]] result<void> embed_into(std::string_view text, std::span<float> out) const {
    if (auto ok = settings_.validate(); !ok) return forward_error(ok.error());
    if (out.size() != settings_.dimension) throw std::invalid_argument("hashing_embedder: output size mismatch");
    std::vector<double> acc(settings_.dimension, 0.0);
    const std::uint64_t base = detail::fnv1a64(std::string_view("gvla.hash.v1"), 0xcbf29ce484222325ull ^ settings_.seed);
    const std::uint64_t uni = detail::fnv1a64("w:", base);
    const std::uint64_t bi = detail::fnv1a64("b:", base);
    const std::uint64_t ch = detail::fnv1a64("c:", base);
    std::string prev;
    std::string word;
    std::size_t i = 0;
    const std::size_t n = text.size();
    while (i < n) {
      while (i < n && !word_byte(text[i])) ++i;
      if (i >= n) break;
      word.clear();
      while (i < n && word_byte(text[i])) word.push_back(lower(text[i++]));
      add(acc, detail::mix64(detail::fnv1a64(word, uni)), settings_.unigram_weight);
      if (!prev.empty()) {
        std::uint64_t h = detail::fnv1a64(prev, bi);
        h = detail::fnv1a64(" ", h);
        add(acc, detail::mix64(detail::fnv1a64(word, h)), settings_.bigram_weight);
      }
      const std::size_t g = settings_.char_ngram;
      if (g > 0) {
        const std::string framed = "^" + word + "$";
        if (framed.size() <= g) {
          add(acc, detail::mix64(detail::fnv1a64(framed, ch)), settings_.char_weight);
        } else {
          for (std::size_t k = 0; k + g <= framed.size(); ++k)
            add(acc, detail::mix64(detail::fnv1a64(std::string_view(framed).substr(k, g), ch)), settings_.char_weight);
        }
      }
      prev.swap(word);
    }
    double ss = 0.0;
    for (double v : acc) ss += v * v;
    const double inv = ss > 0.0 ? 1.0 / std::sqrt(ss) : 0.0;
    for (std::size_t k = 0; k < acc.size(); ++k) out[k] = static_cast<float>(acc[k] * inv);
    return {};
  }

 private:
  [[nodiscard]] static constexpr bool word_byte(char c) noexcept {
    const auto u = static_cast<unsigned char>(c);
    return u >= 0x80 || (u >= '0' && u <= '9') || (u >= 'a' && u <= 'z') || (u >= 'A' && u <= 'Z');
  }
  [[nodiscard]] static constexpr char lower(char c) noexcept { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }
  void add(std::vector<double>& acc, std::uint64_t h, float w) const noexcept {
    const std::size_t idx = static_cast<std::size_t>((h & 0x7fffffffffffffffull) % settings_.dimension);
    acc[idx] += (h >> 63) ? -static_cast<double>(w) : static_cast<double>(w);
  }

  hashing_embedder_settings settings_{};
};

static_assert(embedder<hashing_embedder>, "hashing_embedder must model embedder");

/// @brief L2-normalises `v` in place (accumulating in double).
/// @return the norm before normalising; a zero (or non-finite) norm leaves `v` all zero.
inline double l2_normalise(std::span<float> v) noexcept {
  double ss = 0.0;
  for (float x : v) ss += static_cast<double>(x) * static_cast<double>(x);
  const double norm = std::sqrt(ss);
  if (!(norm > 0.0) || !std::isfinite(norm)) {
    for (float& x : v) x = 0.0f;
    return std::isfinite(norm) ? norm : 0.0;
  }
  const double inv = 1.0 / norm;
  for (float& x : v) x = static_cast<float>(static_cast<double>(x) * inv);
  return norm;
}

}  // namespace gvla
