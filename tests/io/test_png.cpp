// SPDX-License-Identifier: Apache-2.0
#include "gvla/io/png.hpp"

#include "io/io_test_util.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <filesystem>
#include <random>
#include <span>

using namespace gvla;
using gvla::test::has_code;

namespace {

// A PNG with arbitrary IHDR fields and raw (unfiltered-with-prefix) scanlines, built from the
// encoder's own chunk helpers so that CRCs are valid.
std::vector<std::uint8_t> craft_png(std::uint32_t w, std::uint32_t h, int bit_depth, int color_type,
                                    const std::vector<std::uint8_t>& scanlines,
                                    const std::vector<std::uint8_t>& plte = {}) {
  std::vector<std::uint8_t> out(io::detail::png_signature.begin(), io::detail::png_signature.end());
  std::vector<std::uint8_t> ihdr;
  io::detail::store_be32(ihdr, w);
  io::detail::store_be32(ihdr, h);
  ihdr.insert(ihdr.end(), {static_cast<std::uint8_t>(bit_depth), static_cast<std::uint8_t>(color_type), 0, 0, 0});
  io::detail::png_chunk(out, "IHDR", ihdr);
  if (!plte.empty()) io::detail::png_chunk(out, "PLTE", plte);
  io::detail::png_chunk(out, "IDAT", io::detail::zlib_stored(scanlines));
  io::detail::png_chunk(out, "IEND", {});
  return out;
}

image<rgb8> random_rgb(int w, int h, std::mt19937& rng) {
  image<rgb8> img(w, h);
  for (auto& p : img.storage())
    p = rgb8{static_cast<std::uint8_t>(rng()), static_cast<std::uint8_t>(rng()), static_cast<std::uint8_t>(rng())};
  return img;
}

}  // namespace

TEST_CASE("png: RGB8 round trip is exact, odd sizes and strided views") {
  std::mt19937 rng{42};
  const image<rgb8> img = random_rgb(7, 5, rng);
  auto bytes = io::encode_png(img.view());
  REQUIRE(bytes);
  auto info = io::decode_png_info(*bytes);
  REQUIRE(info);
  CHECK(info->width == 7);
  CHECK(info->height == 5);
  CHECK(info->bit_depth == 8);
  CHECK(info->color_type == 2);
  CHECK(info->describe() == "8-bit RGB");
  auto back = io::decode_png_rgb8(*bytes);
  REQUIRE(back);
  CHECK(back->width() == 7);
  CHECK(back->height() == 5);
  CHECK(back->storage() == img.storage());

  // A sub-view (row stride larger than the row) encodes only its pixels.
  const image_view<rgb8> sub = img.view().sub(2, 1, 3, 3);
  auto sb = io::encode_png(sub);
  REQUIRE(sb);
  auto sback = io::decode_png_rgb8(*sb);
  REQUIRE(sback);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x) CHECK((*sback)(x, y) == img(2 + x, 1 + y));
}

TEST_CASE("png: gray8 and gray16 round trips keep every value") {
  image<std::uint8_t> g8(9, 4);
  for (std::size_t i = 0; i < g8.storage().size(); ++i) g8.storage()[i] = static_cast<std::uint8_t>(i * 7);
  auto b8 = io::encode_png(g8.view());
  REQUIRE(b8);
  auto r8 = io::decode_png_gray8(*b8);
  REQUIRE(r8);
  CHECK(r8->storage() == g8.storage());

  image<std::uint16_t> g16(5, 3);
  const std::uint16_t vals[] = {0, 1, 255, 256, 1000, 4095, 65535, 32768, 12345};
  for (std::size_t i = 0; i < g16.storage().size(); ++i) g16.storage()[i] = vals[i % 9];
  auto b16 = io::encode_png(g16.view());
  REQUIRE(b16);
  auto info = io::decode_png_info(*b16);
  REQUIRE(info);
  CHECK(info->bit_depth == 16);
  CHECK(info->color_type == 0);
  auto r16 = io::decode_png_gray16(*b16);
  REQUIRE(r16);
  CHECK(r16->storage() == g16.storage());
  CHECK((*r16)(4, 0) == 1000);

  gvla::test::temp_dir dir("png");
  REQUIRE(io::write_png(dir / "d.png", g16.view()));
  auto f16 = io::read_png_gray16(dir / "d.png");
  REQUIRE(f16);
  CHECK(f16->storage() == g16.storage());
  REQUIRE(io::write_png(dir / "m.png", g8.view()));
  CHECK(io::read_png_gray8(dir / "m.png")->storage() == g8.storage());
  std::mt19937 rng{42};
  const image<rgb8> c = random_rgb(3, 2, rng);
  REQUIRE(io::write_png(dir / "c.png", c.view()));
  CHECK(io::read_png_rgb8(dir / "c.png")->storage() == c.storage());
  auto fi = io::read_png_info(dir / "c.png");
  REQUIRE(fi);
  CHECK(fi->channels() == 3);
}

TEST_CASE("png: bit depth and colour type mismatches are errors, never rescaled") {
  image<std::uint8_t> g8(4, 4, 200);
  image<std::uint16_t> g16(4, 4, 1000);
  const auto p8 = io::encode_png(g8.view()).value();
  const auto p16 = io::encode_png(g16.view()).value();
  std::mt19937 rng{42};
  const auto prgb = io::encode_png(random_rgb(4, 4, rng).view()).value();

  auto a = io::decode_png_gray16(p8);  // 8-bit where 16-bit depth is expected
  REQUIRE(has_code(a, core_errc::bad_format));
  CHECK(a.error().message.find("8-bit gray") != std::string::npos);
  CHECK(a.error().message.find("not rescaled") != std::string::npos);
  auto b = io::decode_png_gray8(p16);
  REQUIRE(has_code(b, core_errc::bad_format));
  CHECK(b.error().message.find("16-bit gray") != std::string::npos);
  CHECK(has_code(io::decode_png_gray8(prgb), core_errc::bad_format));
  CHECK(has_code(io::decode_png_gray16(prgb), core_errc::bad_format));
  CHECK(has_code(io::decode_png_rgb8(p8), core_errc::bad_format));
  CHECK(has_code(io::decode_png_rgb8(p16), core_errc::bad_format));
  CHECK(has_code(io::decode_png_rgb8(p16, {.drop_alpha = true, .expand_gray = true}), core_errc::bad_format));

  // Gray accepted as RGB only when asked.
  auto g = io::decode_png_rgb8(p8, {.drop_alpha = false, .expand_gray = true});
  REQUIRE(g);
  CHECK((*g)(3, 3) == rgb8{200, 200, 200});

  // RGBA: only with drop_alpha.
  std::vector<std::uint8_t> rgba_px = {10, 20, 30, 40, 50, 60, 70, 80};
  std::vector<std::uint8_t> rgba;
  REQUIRE(stbi_write_png_to_func(&io::detail::append_bytes, &rgba, 2, 1, 4, rgba_px.data(), 8));
  auto na = io::decode_png_rgb8(rgba);
  REQUIRE(has_code(na, core_errc::bad_format));
  CHECK(na.error().message.find("drop_alpha") != std::string::npos);
  auto da = io::decode_png_rgb8(rgba, {.drop_alpha = true, .expand_gray = false});
  REQUIRE(da);
  CHECK((*da)(0, 0) == rgb8{10, 20, 30});
  CHECK((*da)(1, 0) == rgb8{50, 60, 70});
  CHECK(has_code(io::decode_png_gray8(rgba), core_errc::bad_format));

  // 16-bit RGB is refused as colour (no silent 16 -> 8 bit conversion).
  std::vector<std::uint8_t> sl16(1 + 6 * 2, 0);
  CHECK(has_code(io::decode_png_rgb8(craft_png(2, 1, 16, 2, sl16)), core_errc::bad_format));
}

TEST_CASE("png: crafted formats: 1-bit masks, 2-bit gray, palette") {
  // 1-bit gray, 10 x 2: row 0 = 1010101010, row 1 = all set.
  std::vector<std::uint8_t> sl = {0, 0b10101010, 0b10000000, 0, 0xFF, 0xC0};
  auto m = io::decode_png_gray8(craft_png(10, 2, 1, 0, sl));
  REQUIRE(m);
  CHECK((*m)(0, 0) == 255);
  CHECK((*m)(1, 0) == 0);
  CHECK((*m)(8, 0) == 255);
  CHECK((*m)(9, 0) == 0);
  for (int x = 0; x < 10; ++x) CHECK((*m)(x, 1) == 255);

  // 2-bit gray would be rescaled by the decoder: refused.
  std::vector<std::uint8_t> sl2 = {0, 0b00011011};
  CHECK(has_code(io::decode_png_gray8(craft_png(4, 1, 2, 0, sl2)), core_errc::bad_format));

  // Palette: read as RGB colours; refused as gray.
  std::vector<std::uint8_t> plte = {1, 2, 3, 200, 100, 50};
  std::vector<std::uint8_t> slp = {0, 1, 0};
  const auto pal = craft_png(2, 1, 8, 3, slp, plte);
  auto c = io::decode_png_rgb8(pal);
  REQUIRE(c);
  CHECK((*c)(0, 0) == rgb8{200, 100, 50});
  CHECK((*c)(1, 0) == rgb8{1, 2, 3});
  CHECK(has_code(io::decode_png_gray8(pal), core_errc::bad_format));

  // An invalid bit depth for the colour type.
  CHECK(has_code(io::decode_png_info(craft_png(2, 1, 4, 2, slp)), core_errc::bad_format));
  // Zero width.
  CHECK(has_code(io::decode_png_info(craft_png(0, 1, 8, 0, {0})), core_errc::bad_format));
  // Image data that does not decode (too short for the IHDR size).
  auto short_data = io::decode_png_gray8(craft_png(50, 50, 8, 0, {0, 1, 2}));
  CHECK(has_code(short_data, core_errc::bad_format));
}

TEST_CASE("png: every truncation is bad_format; corruption is caught by the CRC") {
  image<std::uint16_t> g16(6, 5);
  for (std::size_t i = 0; i < g16.storage().size(); ++i) g16.storage()[i] = static_cast<std::uint16_t>(i * 977);
  const auto full = io::encode_png(g16.view()).value();
  for (std::size_t n = 0; n < full.size(); ++n) {
    const std::span<const std::uint8_t> cut(full.data(), n);
    auto r = io::decode_png_gray16(cut);
    INFO("cut at " << n);
    CHECK(has_code(r, core_errc::bad_format));
  }
  std::mt19937 rng{42};
  const auto rgb = io::encode_png(random_rgb(8, 8, rng).view()).value();
  for (std::size_t n = 0; n < rgb.size(); n += 3) {
    INFO("cut at " << n);
    CHECK(has_code(io::decode_png_rgb8(std::span<const std::uint8_t>(rgb.data(), n)), core_errc::bad_format));
  }
  // Flip one byte inside the IDAT payload.
  auto bad = full;
  bad[8 + 25 + 8 + 5] ^= 0x40;
  auto r = io::decode_png_gray16(bad);
  REQUIRE(has_code(r, core_errc::bad_format));
  CHECK(r.error().message.find("CRC") != std::string::npos);
  // Not a PNG at all.
  auto sig = io::decode_png_rgb8(gvla::test::bytes_of("GIF89a........................"));
  REQUIRE(has_code(sig, core_errc::bad_format));
  CHECK(sig.error().offset == 0u);
  // A second IHDR, and no IDAT.
  std::vector<std::uint8_t> two(io::detail::png_signature.begin(), io::detail::png_signature.end());
  std::vector<std::uint8_t> ihdr;
  io::detail::store_be32(ihdr, 1);
  io::detail::store_be32(ihdr, 1);
  ihdr.insert(ihdr.end(), {8, 0, 0, 0, 0});
  io::detail::png_chunk(two, "IHDR", ihdr);
  auto no_idat = two;
  io::detail::png_chunk(no_idat, "IEND", {});
  CHECK(has_code(io::decode_png_gray8(no_idat), core_errc::bad_format));
  io::detail::png_chunk(two, "IHDR", ihdr);
  io::detail::png_chunk(two, "IEND", {});
  CHECK(has_code(io::decode_png_gray8(two), core_errc::bad_format));
}

TEST_CASE("png: absurd sizes are too_large before any decoding") {
  // Side above max_image_side.
  CHECK(has_code(io::decode_png_gray8(craft_png(40000, 1, 8, 0, {0})), core_errc::too_large));
  CHECK(has_code(io::decode_png_gray8(craft_png(1, 0x7FFFFFF0u, 8, 0, {0})), core_errc::too_large));
  // Sides within the limit but a decoded size above max_decoded_bytes (20000 x 20000 x 3).
  auto big = io::decode_png_rgb8(craft_png(20000, 20000, 8, 2, {0, 0, 0, 0}));
  REQUIRE(has_code(big, core_errc::too_large));
  CHECK(big.error().message.find("max_decoded_bytes") != std::string::npos);
  CHECK(has_code(io::decode_png_gray16(craft_png(30000, 30000, 16, 0, {0, 0, 0})), core_errc::too_large));
}

TEST_CASE("png: file and encoder errors") {
  CHECK(has_code(io::read_png_rgb8("/nonexistent/dir/x.png"), core_errc::io_error));
  CHECK(has_code(io::read_png_gray8("/nonexistent/dir/x.png"), core_errc::io_error));
  CHECK(has_code(io::read_png_gray16("/nonexistent/dir/x.png"), core_errc::io_error));
  CHECK(has_code(io::read_png_info("/nonexistent/dir/x.png"), core_errc::io_error));
  image<std::uint8_t> g(2, 2, 1);
  CHECK(has_code(io::write_png("/nonexistent/dir/x.png", g.view()), core_errc::io_error));
  CHECK(has_code(io::encode_png(image_view<std::uint8_t>()), core_errc::empty_input));
  CHECK(has_code(io::encode_png(image_view<std::uint16_t>()), core_errc::empty_input));
  CHECK(has_code(io::encode_png(image_view<rgb8>()), core_errc::empty_input));
  gvla::test::temp_dir dir("png_dir");
  CHECK(has_code(io::read_png_rgb8(dir.path()), core_errc::io_error));  // a directory
  // A file that is not a whole PNG: the decoder's error, led by the file's name (a frame
  // reads several PNGs, and the message says which one is bad).
  const auto bytes = io::encode_png(g.view());
  REQUIRE(bytes);
  const std::filesystem::path cut = dir / "cut.png";
  REQUIRE(io::write_file_bytes(cut, std::span<const std::uint8_t>(bytes->data(), 30)));
  const auto named = [&](const auto& r) {
    return !r && r.error().code == core_errc::bad_format && r.error().message.rfind("'" + cut.string() + "': ", 0) == 0;
  };
  CHECK(named(io::read_png_gray8(cut)));
  CHECK(named(io::read_png_gray16(cut)));
  CHECK(named(io::read_png_rgb8(cut)));
  CHECK(named(io::read_png_info(cut)));
}

TEST_CASE("png_rgb_options::validate: every combination of the two flags is valid") {
  for (bool a : {false, true})
    for (bool g : {false, true}) CHECK(io::png_rgb_options{a, g}.validate());
}
