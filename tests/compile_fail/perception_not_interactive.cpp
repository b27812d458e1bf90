// SPDX-License-Identifier: Apache-2.0
// A plain segmenter cannot be refined with clicks: the diagnostic names resegment(...).
// expect: S must provide resegment\(image_view<rgb8>, std::string_view, std::span<const click>, image_view<std::uint8_t>\) -> result<object_mask>
#include "gvla/perception/refine.hpp"

#include <vector>

struct plain_segmenter {
  gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8>, std::string_view) const { return {}; }
};

int main() {
  const gvla::image_view<gvla::rgb8> rgb;
  auto r = gvla::refine_segment(plain_segmenter{}, gvla::no_refiner{}, rgb, "cube", gvla::object_mask{});
  return r ? 0 : 1;
}
