// SPDX-License-Identifier: Apache-2.0
#include "gvla/io/depth_file.hpp"

#include "io/io_test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>

using namespace gvla;
using gvla::test::has_code;

namespace {

// A .npy file with the given header dict text, version and data bytes.
std::vector<std::uint8_t> craft_npy(const std::string& dict, std::size_t data_bytes, int major = 1) {
  std::vector<std::uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<std::uint8_t>(major), 0};
  if (major == 1) io::detail::store_le16(out, static_cast<std::uint16_t>(dict.size()));
  else io::detail::store_le32(out, static_cast<std::uint32_t>(dict.size()));
  out.insert(out.end(), dict.begin(), dict.end());
  for (std::size_t i = 0; i < data_bytes; ++i) out.push_back(static_cast<std::uint8_t>(i));
  return out;
}

image<float> sample_depth(int w, int h) {
  image<float> d(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) d(x, y) = 0.5f + 0.001f * static_cast<float>(x) + 0.01f * static_cast<float>(y);
  d(1, 1) = 0.0f;
  d(2, 0) = std::numeric_limits<float>::quiet_NaN();
  return d;
}

}  // namespace

TEST_CASE("npy: float32 and uint16 round trips; the data starts at byte 128") {
  const image<float> d = sample_depth(516 / 43, 386 / 97);  // 12 x 3
  const auto bytes = io::encode_npy(d.view());
  auto h = io::parse_npy_header(bytes);
  REQUIRE(h);
  CHECK(h->descr == "<f4");
  CHECK_FALSE(h->fortran_order);
  CHECK(h->shape == std::vector<std::uint64_t>{3, 12});
  CHECK(h->data_offset == 128);
  CHECK(h->version_major == 1);
  auto back = io::decode_npy_f32(bytes);
  REQUIRE(back);
  CHECK(back->width() == 12);
  CHECK(back->height() == 3);
  for (std::size_t i = 0; i < d.storage().size(); ++i) {
    if (std::isnan(d.storage()[i])) CHECK(std::isnan(back->storage()[i]));
    else CHECK(back->storage()[i] == d.storage()[i]);
  }
  image<std::uint16_t> u(4, 2);
  for (std::size_t i = 0; i < u.storage().size(); ++i) u.storage()[i] = static_cast<std::uint16_t>(i * 9000);
  gvla::test::temp_dir dir("npy");
  REQUIRE(io::write_npy(dir / "u.npy", u.view()));
  auto ub = io::read_npy_u16(dir / "u.npy");
  REQUIRE(ub);
  CHECK(ub->storage() == u.storage());
  REQUIRE(io::write_npy(dir / "f.npy", d.view()));
  CHECK(io::read_npy_f32(dir / "f.npy")->width() == 12);
  CHECK(io::read_npy_header(dir / "f.npy")->shape.size() == 2);
}

TEST_CASE("npy: (H, W, 1), version 2.0, double quotes, any key order") {
  auto a = io::decode_npy_f32(craft_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, 1), }\n", 24));
  REQUIRE(a);
  CHECK(a->width() == 3);
  CHECK(a->height() == 2);
  // Byte pattern 0..23: the first float is bytes 00 01 02 03 (little-endian).
  const std::uint8_t b0[4] = {0, 1, 2, 3};
  float f0;
  std::memcpy(&f0, b0, 4);
  CHECK(std::memcmp(&(*a)(0, 0), &f0, 4) == 0);
  auto b = io::decode_npy_u16(craft_npy("{\"shape\": (1, 2), \"fortran_order\": False, \"descr\": \"<u2\"}", 4, 2));
  REQUIRE(b);
  CHECK((*b)(0, 0) == 0x0100);
  CHECK((*b)(1, 0) == 0x0302);
  auto c = io::parse_npy_header(craft_npy("{'descr':'<u2','fortran_order':True,'shape':(2L,2L)}", 8, 3));
  REQUIRE(c);
  CHECK(c->fortran_order);
  CHECK(c->version_major == 3);
}

TEST_CASE("npy: dtype, order, shape and size errors have specific codes") {
  const std::string ok_tail = "'fortran_order': False, 'shape': (2, 2), }";
  auto dt = io::decode_npy_f32(craft_npy("{'descr': '<u2', " + ok_tail, 8));
  REQUIRE(has_code(dt, core_errc::bad_format));
  CHECK(dt.error().message.find("'<u2'") != std::string::npos);
  CHECK(has_code(io::decode_npy_u16(craft_npy("{'descr': '<f4', " + ok_tail, 16)), core_errc::bad_format));
  CHECK(has_code(io::decode_npy_f32(craft_npy("{'descr': '>f4', " + ok_tail, 16)), core_errc::bad_format));
  CHECK(has_code(io::decode_npy_f32(craft_npy("{'descr': '<f8', " + ok_tail, 32)), core_errc::bad_format));
  CHECK(has_code(io::decode_npy_f32(craft_npy("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }", 16)),
                 core_errc::bad_format));
  auto sh = io::decode_npy_f32(craft_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2, 3), }", 48));
  REQUIRE(has_code(sh, core_errc::shape_mismatch));
  CHECK(sh.error().message.find("(2, 2, 3)") != std::string::npos);
  CHECK(has_code(io::decode_npy_f32(craft_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }", 16)),
                 core_errc::shape_mismatch));
  CHECK(has_code(io::decode_npy_f32(craft_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (), }", 4)),
                 core_errc::shape_mismatch));
  CHECK(has_code(io::decode_npy_f32(craft_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (0, 5), }", 0)),
                 core_errc::empty_input));
  CHECK(has_code(io::decode_npy_f32(craft_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (40000, 2), }", 0)),
                 core_errc::too_large));
  CHECK(has_code(io::decode_npy_f32(craft_npy(
                     "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999, 2), }", 0)),
                 core_errc::too_large));
  // The header lies about the size: fewer or more data bytes than it says.
  auto tr = io::decode_npy_f32(craft_npy("{'descr': '<f4', " + ok_tail, 15));
  REQUIRE(has_code(tr, core_errc::bad_format));
  CHECK(tr.error().message.find("truncated") != std::string::npos);
  auto tb = io::decode_npy_f32(craft_npy("{'descr': '<f4', " + ok_tail, 17));
  REQUIRE(has_code(tb, core_errc::bad_format));
  CHECK(tb.error().message.find("trailing") != std::string::npos);
}

TEST_CASE("npy: malformed headers are bad_format, with an offset") {
  const auto good = io::encode_npy(sample_depth(5, 4).view());
  for (std::size_t n = 0; n < good.size(); ++n) {
    INFO("cut at " << n);
    CHECK(has_code(io::decode_npy_f32(std::span<const std::uint8_t>(good.data(), n)), core_errc::bad_format));
  }
  auto magic = good;
  magic[1] = 'X';
  CHECK(has_code(io::parse_npy_header(magic), core_errc::bad_format));
  auto ver = good;
  ver[6] = 4;
  CHECK(has_code(io::parse_npy_header(ver), core_errc::bad_format));
  auto minor = good;
  minor[7] = 1;
  CHECK(has_code(io::parse_npy_header(minor), core_errc::bad_format));
  auto len = good;
  len[8] = 0xFF;
  len[9] = 0xFF;  // header length 65535 > file
  CHECK(has_code(io::parse_npy_header(len), core_errc::bad_format));
  std::vector<std::uint8_t> v2 = {0x93, 'N', 'U', 'M', 'P', 'Y', 2, 0, 0xFF, 0xFF, 0xFF, 0x7F};
  CHECK(has_code(io::parse_npy_header(v2), core_errc::bad_format));

  const char* bad_dicts[] = {
      "",
      "[]",
      "{'descr': '<f4', 'fortran_order': False}",                                 // no shape
      "{'descr': '<f4', 'shape': (1, 1)}",                                         // no fortran_order
      "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1), 'extra': 1}",     // unknown key
      "{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (1, 1)}", // duplicate
      "{'descr': '<f4', 'fortran_order': Maybe, 'shape': (1, 1)}",
      "{'descr': '<f4', 'fortran_order': False, 'shape': [1, 1]}",
      "{'descr': '<f4', 'fortran_order': False, 'shape': (1, -1)}",
      "{'descr': '<f4', 'fortran_order': False, 'shape': (1 1)}",
      "{'descr: '<f4', 'fortran_order': False, 'shape': (1, 1)}",
      "{'descr': '<f4' 'fortran_order': False, 'shape': (1, 1)}",
      "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1)} x",
      "{'de\\scr': '<f4', 'fortran_order': False, 'shape': (1, 1)}",
      "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1)",
      "{descr: '<f4'}",
  };
  for (const char* d : bad_dicts) {
    INFO(d);
    auto r = io::parse_npy_header(craft_npy(d, 4));
    REQUIRE(has_code(r, core_errc::bad_format));
    CHECK(r.error().offset.has_value());
  }
}

TEST_CASE("raw float32 depth: exact size required") {
  const image<float> d = sample_depth(6, 5);
  gvla::test::temp_dir dir("raw");
  REQUIRE(io::write_depth_f32_raw(dir / "d.bin", d.view()));
  auto back = io::read_depth_f32_raw(dir / "d.bin", 6, 5);
  REQUIRE(back);
  CHECK(back->width() == 6);
  CHECK((*back)(5, 4) == d(5, 4));
  CHECK((*back)(1, 1) == 0.0f);
  CHECK(std::isnan((*back)(2, 0)));
  auto wrong = io::read_depth_f32_raw(dir / "d.bin", 5, 6 + 1);
  REQUIRE(has_code(wrong, core_errc::shape_mismatch));
  CHECK(wrong.error().message.find("needs 140 bytes, the file holds 120") != std::string::npos);
  CHECK(has_code(io::read_depth_f32_raw(dir / "d.bin", 6, 4), core_errc::shape_mismatch));
  CHECK(has_code(io::read_depth_f32_raw(dir / "d.bin", 0, 5), core_errc::invalid_argument));
  CHECK(has_code(io::read_depth_f32_raw(dir / "d.bin", 6, -5), core_errc::invalid_argument));
  CHECK(has_code(io::read_depth_f32_raw(dir / "d.bin", 40000, 1), core_errc::too_large));
  CHECK(has_code(io::read_depth_f32_raw(dir / "missing.bin", 6, 5), core_errc::io_error));
  CHECK(has_code(io::read_npy_f32(dir / "missing.npy"), core_errc::io_error));
  CHECK(has_code(io::read_npy_u16(dir / "missing.npy"), core_errc::io_error));
  CHECK(has_code(io::read_npy_header(dir / "missing.npy"), core_errc::io_error));
  CHECK(has_code(io::write_npy("/nonexistent/dir/x.npy", d.view()), core_errc::io_error));
}
