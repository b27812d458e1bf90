// SPDX-License-Identifier: Apache-2.0
#include "gvla/core/image.hpp"

#include <doctest/doctest.h>

#include <ostream>

#include <cmath>
#include <limits>
#include <vector>

using namespace gvla;

TEST_CASE("image_view: packed and strided addressing") {
  std::vector<std::uint16_t> buf(5 * 4);
  for (std::size_t i = 0; i < buf.size(); ++i) buf[i] = static_cast<std::uint16_t>(i);
  const image_view<std::uint16_t> v(buf.data(), 5, 4);
  CHECK(v.width() == 5);
  CHECK(v.height() == 4);
  CHECK(v.size() == 20);
  CHECK(v.is_packed());
  CHECK(v.row_stride_bytes() == 10);
  CHECK(v(0, 0) == 0);
  CHECK(v(4, 0) == 4);
  CHECK(v(0, 1) == 5);
  CHECK(v(4, 3) == 19);
  CHECK(v.row(2)[3] == 13);
  CHECK(v.contains(4, 3));
  CHECK_FALSE(v.contains(5, 0));
  CHECK_FALSE(v.contains(0, 4));
  CHECK_FALSE(v.contains(-1, 0));

  // A 3-wide view over rows of 5 (row padding).
  const image_view<std::uint16_t> s(buf.data() + 1, 3, 4, 10);
  CHECK_FALSE(s.is_packed());
  CHECK(s(0, 0) == 1);
  CHECK(s(2, 3) == 18);

  const auto sub = v.sub(1, 2, 3, 2);
  CHECK(sub.width() == 3);
  CHECK(sub.height() == 2);
  CHECK(sub.row_stride_bytes() == 10);
  CHECK(sub(0, 0) == 11);
  CHECK(sub(2, 1) == 18);
  const auto subsub = sub.sub(1, 1, 2, 1);
  CHECK(subsub(0, 0) == 17);
  CHECK(subsub(1, 0) == 18);
  const auto empty = v.sub(5, 4, 0, 0);
  CHECK(empty.empty());
  CHECK(image_view<float>().empty());
}

TEST_CASE("image_view::create validates the shape") {
  std::vector<float> buf(12);
  auto ok = image_view<float>::create(buf, 4, 3);
  REQUIRE(ok);
  CHECK(ok->is_packed());
  auto strided = image_view<float>::create(buf, 3, 3, 16);
  REQUIRE(strided);
  CHECK(strided->row_stride_bytes() == 16);
  // The last row needs only width elements: 2 rows of stride 16 bytes + 3 floats = 28 <= 48.
  CHECK(image_view<float>::create(std::span<const float>(buf.data(), 7), 3, 2, 16));
  CHECK(image_view<float>::create(std::span<const float>(buf.data(), 6), 3, 2, 16).error().code ==
        core_errc::shape_mismatch);
  CHECK(image_view<float>::create(buf, 4, 4).error().code == core_errc::shape_mismatch);
  CHECK(image_view<float>::create(buf, -1, 3).error().code == core_errc::invalid_argument);
  CHECK(image_view<float>::create(buf, 3, -1).error().code == core_errc::invalid_argument);
  CHECK(image_view<float>::create(buf, max_image_side + 1, 0).error().code == core_errc::too_large);
  CHECK(image_view<float>::create(buf, 1, max_image_side + 1).error().code == core_errc::too_large);
  CHECK(image_view<float>::create(buf, 4, 3, 8).error().code == core_errc::invalid_argument);   // stride < row
  CHECK(image_view<float>::create(buf, 2, 3, 10).error().code == core_errc::invalid_argument);  // not a multiple
  auto zero = image_view<float>::create({}, 0, 0);
  REQUIRE(zero);
  CHECK(zero->empty());
  CHECK(image_view<float>::create({}, 5, 0));
}

TEST_CASE("depth_view: units and invalid values") {
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> f = {1.5f, 0.0f, -1.0f, std::nanf(""), inf, 0.25f};
  const depth_view<float> d(image_view<float>(f.data(), 3, 2));
  CHECK(d.depth_scale() == 1.0f);
  CHECK(d.metres(0, 0) == 1.5f);
  CHECK(std::isnan(d.metres(1, 0)));
  CHECK(std::isnan(d.metres(2, 0)));
  CHECK(std::isnan(d.metres(0, 1)));
  CHECK(std::isnan(d.metres(1, 1)));
  CHECK(d.metres(2, 1) == 0.25f);
  std::vector<std::uint16_t> u = {0, 1000, 65535, 1};
  const depth_view<std::uint16_t> mm(image_view<std::uint16_t>(u.data(), 2, 2), 1000.0f);
  CHECK(std::isnan(mm.metres(0, 0)));
  CHECK(mm.metres(1, 0) == 1.0f);
  CHECK(mm.metres(0, 1) == 65.535f);
  CHECK(mm.metres(1, 1) == 0.001f);
  CHECK(mm.width() == 2);
  const image_view<std::uint16_t> uv(u.data(), 2, 2);
  CHECK(depth_view<std::uint16_t>::create(uv, 0.0f).error().code == core_errc::invalid_argument);
  CHECK(depth_view<std::uint16_t>::create(uv, -1.0f).error().code == core_errc::invalid_argument);
  CHECK(depth_view<std::uint16_t>::create(uv, std::nanf("")).error().code == core_errc::invalid_argument);
  CHECK(depth_view<std::uint16_t>::create(uv, inf).error().code == core_errc::invalid_argument);
  auto ok = depth_view<std::uint16_t>::create(uv, 4000.0f);
  REQUIRE(ok);
  CHECK(ok->metres(1, 0) == 0.25f);
  // Float depth with a scale: stored value / scale.
  const depth_view<float> scaled(image_view<float>(f.data(), 3, 2), 2.0f);
  CHECK(scaled.metres(0, 0) == 0.75f);
}

TEST_CASE("masks, check_same_shape and the owning image") {
  std::vector<std::uint8_t> m = {0, 1, 255, 0, 7, 7};
  const binary_mask bm{image_view<std::uint8_t>(m.data(), 3, 2)};
  CHECK_FALSE(bm(0, 0));
  CHECK(bm(1, 0));
  CHECK(bm(2, 0));
  CHECK(bm(1, 1));
  const label_mask<std::uint8_t> lm{image_view<std::uint8_t>(m.data(), 3, 2), 7};
  CHECK_FALSE(lm(1, 0));
  CHECK(lm(1, 1));
  CHECK(lm(2, 1));
  std::vector<std::uint16_t> l16 = {300, 301};
  const label_mask<std::uint16_t> l{image_view<std::uint16_t>(l16.data(), 2, 1), 301};
  CHECK_FALSE(l(0, 0));
  CHECK(l(1, 0));
  static_assert(mask_like<binary_mask>);
  static_assert(mask_like<label_mask<std::uint16_t>>);
  static_assert(mask_like<image_view<std::uint8_t>>);  // a raw byte view is a mask too (non-zero = set)
  static_assert(!mask_like<std::vector<std::uint8_t>>);
  static_assert(is_depth_pixel_v<float> && is_depth_pixel_v<std::uint16_t> && !is_depth_pixel_v<double>);

  CHECK(check_same_shape(bm, lm));
  auto bad = check_same_shape(bm, l, "mask and labels");
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code == core_errc::shape_mismatch);
  CHECK(bad.error().message == "mask and labels differ in size: 3x2 vs 2x1");

  image<rgb8> img(4, 3, rgb8{1, 2, 3});
  CHECK(img.width() == 4);
  CHECK_FALSE(img.empty());
  img(3, 2) = rgb8{9, 9, 9};
  const auto v = img.view();
  CHECK(v.is_packed());
  CHECK(v(3, 2) == rgb8{9, 9, 9});
  CHECK(v(0, 0) == rgb8{1, 2, 3});
  CHECK(img.storage().size() == 12);
  const image<rgb8> copy = img;
  img(0, 0) = rgb8{};
  CHECK(copy(0, 0) == rgb8{1, 2, 3});
  CHECK(image<float>().empty());
}
