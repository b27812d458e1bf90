// SPDX-License-Identifier: Apache-2.0
#pragma once
// Helpers of the io tests: a per-test temporary directory and byte helpers.

#include "gvla/core/result.hpp"

#include <cstdint>
#include <filesystem>
#include <random>
#include <span>
#include <string>
#include <system_error>
#include <vector>

namespace gvla::test {

/// A fresh directory under the system temp dir, removed at scope exit.
class temp_dir {
 public:
  explicit temp_dir(const std::string& tag) {
    std::mt19937 rng{std::random_device{}()};  // name only; test data is seeded separately
    path_ = std::filesystem::temp_directory_path() / ("gvla_io_" + tag + "_" + std::to_string(rng()));
    std::filesystem::create_directories(path_);
  }
  ~temp_dir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  temp_dir(const temp_dir&) = delete;
  temp_dir& operator=(const temp_dir&) = delete;
  [[nodiscard]] std::filesystem::path operator/(const std::string& name) const { return path_ / name; }
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

inline std::vector<std::uint8_t> bytes_of(const std::string& s) { return {s.begin(), s.end()}; }

template <class T>
bool has_code(const gvla::result<T>& r, gvla::core_errc c) {
  return !r.has_value() && r.error().code == c;
}

}  // namespace gvla::test
