// SPDX-License-Identifier: Apache-2.0
// A refiner without the click history: the diagnostic names refine(...).
// expect: R must provide refine\(image_view<rgb8>, std::string_view, const object_mask&, std::span<const click>\) -> result<feedback>
#include "gvla/perception/refine.hpp"

#include <span>
#include <vector>

struct sam {
  gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8>, std::string_view) const { return {}; }
  gvla::result<gvla::object_mask> resegment(gvla::image_view<gvla::rgb8>, std::string_view, std::span<const gvla::click>,
                                        gvla::image_view<std::uint8_t>) const {
    return gvla::object_mask{};
  }
};
struct old_refiner {
  gvla::result<gvla::feedback> refine(gvla::image_view<gvla::rgb8>, std::string_view, const gvla::object_mask&) const {
    return gvla::feedback{};
  }
};

int main() {
  const gvla::image_view<gvla::rgb8> rgb;
  auto r = gvla::refine_segment(sam{}, old_refiner{}, rgb, "cube", gvla::object_mask{});
  return r ? 0 : 1;
}
