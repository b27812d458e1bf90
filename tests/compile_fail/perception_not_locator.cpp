// SPDX-License-Identifier: Apache-2.0
// A locator answering float points: the diagnostic names locate(...).
// expect: L must provide locate\(image_view<rgb8>, std::string_view\) -> result<std::vector<Eigen::Vector2d>>
#include "gvla/perception/zoom.hpp"

#include <vector>

struct float_locator {
  gvla::result<std::vector<Eigen::Vector2f>> locate(gvla::image_view<gvla::rgb8>, std::string_view) const { return {}; }
};

int main() {
  const gvla::image_view<gvla::rgb8> rgb;
  auto r = gvla::locate_and_zoom(float_locator{}, rgb, "cube");
  return r ? 0 : 1;
}
