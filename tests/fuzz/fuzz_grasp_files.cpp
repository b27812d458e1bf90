// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: the GraspNet CSV and NPY grasp-file readers, and the conversion of what
// they accept to canonical candidates. Every input must give a value or an error; never a
// crash, a hang or UB. Accepted rows must be 17 finite values each.
#include "gvla/io/grasp_files.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <string_view>

namespace {

void check_rows(const gvla::result<gvla::io::graspnet_rows>& r) {
  if (!r) return;
  if (r->values.size() % gvla::graspnet_row_size != 0) std::abort();
  for (const double v : r->values)
    if (!std::isfinite(v)) std::abort();
  auto c = gvla::io::graspnet_rows_to_candidates(*r, Eigen::Isometry3d::Identity());
  if (c && c->size() != r->rows()) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  check_rows(gvla::io::decode_graspnet_npy(bytes));
  check_rows(gvla::io::parse_graspnet_csv(std::string_view(reinterpret_cast<const char*>(data), size)));
  return 0;
}
