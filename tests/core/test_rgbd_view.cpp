// SPDX-License-Identifier: Apache-2.0
#include "gvla/core/rgbd_view.hpp"

#include <doctest/doctest.h>

#include <ostream>

#include <vector>

using namespace gvla;

TEST_CASE_TEMPLATE("rgbd_view::validate", T, float, std::uint16_t) {
  std::vector<T> d(6 * 4, T{1});
  std::vector<rgb8> c(6 * 4);
  rgbd_view<T> f;
  if constexpr (std::is_same_v<T, float>) f.depth = depth_view<float>(image_view<float>(d.data(), 6, 4));
  else f.depth = depth_view<T>(image_view<T>(d.data(), 6, 4), 1000.0f);
  f.cam.intrinsics = pinhole::create(10, 10, 2.5, 1.5, 6, 4).value();
  CHECK(f.validate());  // depth-only frame
  f.rgb = image_view<rgb8>(c.data(), 6, 4);
  CHECK(f.validate());

  f.rgb = image_view<rgb8>(c.data(), 4, 6);
  auto r = f.validate();
  REQUIRE_FALSE(r);
  CHECK(r.error().code == core_errc::shape_mismatch);
  CHECK(r.error().message == "rgb and depth differ in size: 4x6 vs 6x4");

  f.rgb = {};
  f.cam.intrinsics = pinhole::create(10, 10, 2.5, 1.5, 6, 5).value();
  auto k = f.validate();
  REQUIRE_FALSE(k);
  CHECK(k.error().code == core_errc::shape_mismatch);
  CHECK(k.error().message == "depth is 6x4 but the intrinsics say 6x5");

  rgbd_view<T> empty;
  CHECK(empty.validate().error().code == core_errc::empty_input);
  if constexpr (std::is_same_v<T, float>) empty.depth = depth_view<float>(image_view<float>(d.data(), 0, 4));
  else empty.depth = depth_view<T>(image_view<T>(d.data(), 6, 0), 1000.0f);
  CHECK(empty.validate().error().code == core_errc::empty_input);
}
