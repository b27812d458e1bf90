// SPDX-License-Identifier: Apache-2.0
// A type without segment(...) handed to segment_checked: the diagnostic names the requirement.
// expect: S must provide segment\(image_view<rgb8>, std::string_view\) -> result<std::vector<object_mask>>
#include "gvla/perception/refine.hpp"

struct not_a_segmenter {
  int segment(int) const { return 0; }
};

int main() {
  const gvla::image_view<gvla::rgb8> rgb;
  auto r = gvla::segment_checked(not_a_segmenter{}, rgb, "cube");
  return r ? 0 : 1;
}
