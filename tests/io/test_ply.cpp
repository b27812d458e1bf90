// SPDX-License-Identifier: Apache-2.0
#include "gvla/io/ply.hpp"

#include "io/io_test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <random>
#include <stdexcept>

using namespace gvla;
using gvla::test::bytes_of;
using gvla::test::has_code;

namespace {

point_cloud random_cloud(std::size_t n, bool with_rgb, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  point_cloud c;
  for (std::size_t i = 0; i < n; ++i) {
    c.xyz.emplace_back(u(rng), u(rng), u(rng));
    if (with_rgb)
      c.rgb.push_back(rgb8{static_cast<std::uint8_t>(rng()), static_cast<std::uint8_t>(rng()),
                           static_cast<std::uint8_t>(rng())});
  }
  c.xyz.emplace_back(1e-30f, -3.4e38f, 0.1f);  // extreme values round-trip too
  if (with_rgb) c.rgb.push_back(rgb8{0, 255, 1});
  return c;
}

std::vector<std::uint8_t> binary_ply(const std::string& header, const std::vector<std::uint8_t>& body) {
  auto out = bytes_of(header);
  out.insert(out.end(), body.begin(), body.end());
  return out;
}

}  // namespace

TEST_CASE_TEMPLATE("ply: round trips are exact (with and without colour)", F, std::integral_constant<int, 0>,
                   std::integral_constant<int, 1>) {
  const io::ply_format fmt = F::value == 0 ? io::ply_format::ascii : io::ply_format::binary_little_endian;
  std::mt19937 rng{42};
  for (const bool with_rgb : {false, true}) {
    const point_cloud c = random_cloud(200, with_rgb, rng);
    auto back = io::parse_ply(io::encode_ply(c, fmt));
    REQUIRE(back);
    CHECK(back->xyz == c.xyz);
    CHECK(back->rgb == c.rgb);
    CHECK(back->pixel_index.empty());
  }
  // Empty cloud.
  auto e = io::parse_ply(io::encode_ply(point_cloud{}, fmt));
  REQUIRE(e);
  CHECK(e->empty());
  // Through a file.
  gvla::test::temp_dir dir("ply");
  const point_cloud c = random_cloud(10, true, rng);
  REQUIRE(io::write_ply(dir / "c.ply", c, fmt));
  auto f = io::read_ply(dir / "c.ply");
  REQUIRE(f);
  CHECK(f->xyz == c.xyz);
}

TEST_CASE("ply: any cloud type is written through the traits") {
  std::vector<Eigen::Vector3d> vd = {{1.5, 2.5, -3.5}, {0.125, 0, 1e3}};
  auto a = io::parse_ply(io::encode_ply(vd, io::ply_format::ascii));
  REQUIRE(a);
  REQUIRE(a->size() == 2);
  CHECK(a->xyz[0] == Eigen::Vector3f(1.5f, 2.5f, -3.5f));
  Eigen::Matrix3Xf m(3, 2);
  m << 1, 2, 3, 4, 5, 6;
  const std::vector<rgb8> cols = {{1, 2, 3}, {4, 5, 6}};
  auto b = io::parse_ply(io::encode_ply(m, io::ply_format::binary_little_endian, cols));
  REQUIRE(b);
  CHECK(b->xyz[1] == Eigen::Vector3f(2, 4, 6));
  CHECK(b->rgb == cols);
  CHECK_THROWS_AS((void)io::encode_ply(m, io::ply_format::ascii, std::span<const rgb8>(cols.data(), 1)),
                  std::invalid_argument);
  point_cloud bad;
  bad.xyz.resize(2);
  bad.rgb.resize(1);
  CHECK_THROWS_AS((void)io::encode_ply(bad, io::ply_format::ascii), std::invalid_argument);
}

TEST_CASE("ply: write_ply refuses a non-finite point (read_ply would refuse the file), writing nothing") {
  gvla::test::temp_dir dir("ply_nonfinite");
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  for (const float bad : {nan, inf, -inf})
    for (const auto format : {io::ply_format::ascii, io::ply_format::binary_little_endian}) {
      point_cloud c;
      c.xyz = {{0, 0, 1}, {0.5f, 0.5f, 1}, {0, bad, 1}};
      const auto path = dir / "bad.ply";
      const auto r = io::write_ply(path, c, format);
      REQUIRE_FALSE(r);
      CHECK(r.error().code == make_error_code(core_errc::invalid_argument));
      CHECK(r.error().index == std::size_t{2});
      CHECK_FALSE(std::filesystem::exists(path));
      const std::vector<Eigen::Vector3f> v = {{bad, 0, 0}};
      CHECK_FALSE(io::write_ply(path, v, format));
      CHECK_FALSE(std::filesystem::exists(path));
    }
}

TEST_CASE("ply: foreign files: doubles, extra properties, faces before and after, CRLF, comments") {
  const std::string ascii =
      "ply\r\nformat ascii 1.0\r\ncomment from a scanner\r\nobj_info x\r\n"
      "element camera 1\r\nproperty float view_x\r\nproperty list uchar int junk\r\n"
      "element vertex 2\r\nproperty double x\r\nproperty double y\r\nproperty double z\r\n"
      "property float nx\r\nproperty uchar red\r\nproperty uchar green\r\nproperty uchar blue\r\nproperty uchar alpha\r\n"
      "property list uchar int idx\r\n"
      "element face 1\r\nproperty list uchar int vertex_indices\r\nend_header\r\n"
      "7 2 1 2 3\r\n"
      "0.5 -1.25 2 0.1 10 20 30 255 2 5 6\r\n"
      "  1e-3\t2 3 0 0 0 0 0 0\r\n"
      "3 0 1 2\r\n";
  auto a = io::parse_ply(bytes_of(ascii));
  REQUIRE(a);
  REQUIRE(a->size() == 2);
  CHECK(a->xyz[0] == Eigen::Vector3f(0.5f, -1.25f, 2.0f));
  CHECK(a->xyz[1] == Eigen::Vector3f(1e-3f, 2.0f, 3.0f));
  CHECK(a->rgb[0] == rgb8{10, 20, 30});
  CHECK(a->rgb[1] == rgb8{0, 0, 0});

  // The same layout in binary.
  std::vector<std::uint8_t> body;
  io::detail::store_le_f32(body, 1.0f);  // camera view_x
  body.push_back(1);                      // junk list: 1 int
  io::detail::store_le32(body, 99);
  auto put_f64 = [&](double d) {
    std::uint64_t u;
    std::memcpy(&u, &d, 8);
    for (int i = 0; i < 8; ++i) body.push_back(static_cast<std::uint8_t>(u >> (8 * i)));
  };
  put_f64(0.25);
  put_f64(-8.0);
  put_f64(1.0 / 3.0);
  io::detail::store_le_f32(body, 0.5f);
  body.insert(body.end(), {9, 8, 7, 255});
  body.push_back(0);  // empty idx list
  body.insert(body.end(), {3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0});  // face
  const std::string header =
      "ply\nformat binary_little_endian 1.0\n"
      "element camera 1\nproperty float view_x\nproperty list uchar int junk\n"
      "element vertex 1\nproperty float64 x\nproperty float64 y\nproperty float64 z\nproperty float32 nx\n"
      "property uint8 red\nproperty uint8 green\nproperty uint8 blue\nproperty uchar alpha\n"
      "property list uchar int idx\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  auto b = io::parse_ply(binary_ply(header, body));
  REQUIRE(b);
  REQUIRE(b->size() == 1);
  CHECK(b->xyz[0] == Eigen::Vector3f(0.25f, -8.0f, static_cast<float>(1.0 / 3.0)));
  CHECK(b->rgb[0] == rgb8{9, 8, 7});
}

TEST_CASE("ply: every truncation is bad_format (ASCII and binary)") {
  std::mt19937 rng{42};
  const point_cloud c = random_cloud(6, true, rng);
  for (const auto fmt : {io::ply_format::ascii, io::ply_format::binary_little_endian}) {
    const auto full = io::encode_ply(c, fmt);
    for (std::size_t n = 0; n < full.size(); ++n) {
      INFO("format " << int(fmt) << " cut at " << n);
      auto r = io::parse_ply(std::span<const std::uint8_t>(full.data(), n));
      CHECK(has_code(r, core_errc::bad_format));
    }
  }
}

TEST_CASE("ply: lying headers and malformed files have specific errors") {
  const std::string xyz = "property float x\nproperty float y\nproperty float z\n";
  // Absurd counts: refused before any allocation.
  for (const char* count : {"1000000000", "18446744073709551615", "4611686018427387904"}) {
    INFO(count);
    const std::string h = std::string("ply\nformat binary_little_endian 1.0\nelement vertex ") + count + "\n" + xyz +
                          "end_header\n";
    auto r = io::parse_ply(binary_ply(h, std::vector<std::uint8_t>(24, 0)));
    REQUIRE(has_code(r, core_errc::bad_format));
    CHECK(r.error().message.find("lying header") != std::string::npos);
    auto ra = io::parse_ply(bytes_of(std::string("ply\nformat ascii 1.0\nelement vertex ") + count + "\n" + xyz +
                                     "end_header\n1 2 3\n"));
    CHECK(has_code(ra, core_errc::bad_format));
  }
  const std::string af = "ply\nformat ascii 1.0\n";
  struct bad_case {
    std::string text;
    const char* why;
  };
  const bad_case cases[] = {
      {"", "empty"},
      {"plyx\nformat ascii 1.0\nend_header\n", "bad magic"},
      {"ply\nformat binary_big_endian 1.0\nelement vertex 0\n" + xyz + "end_header\n", "big endian"},
      {"ply\nformat ascii 2.0\nelement vertex 0\n" + xyz + "end_header\n", "version"},
      {"ply\nformat foo 1.0\nend_header\n", "unknown format"},
      {"ply\nelement vertex 0\n" + xyz + "end_header\n", "no format"},
      {af + "element vertex -1\n" + xyz + "end_header\n", "negative count"},
      {af + "element vertex 1x\n" + xyz + "end_header\n", "bad count"},
      {af + "element vertex\n" + xyz + "end_header\n", "short element"},
      {af + "property float x\nend_header\n", "property before element"},
      {af + "element vertex 0\nproperty half x\nend_header\n", "unknown type"},
      {af + "element vertex 0\nproperty list float int x\nend_header\n", "float list count"},
      {af + "element vertex 0\nproperty float\nend_header\n", "short property"},
      {af + "element vertex 0\n" + xyz + "banana\nend_header\n", "unknown keyword"},
      {af + "element face 0\nproperty list uchar int v\nend_header\n", "no vertex element"},
      {af + "element vertex 0\nproperty float x\nproperty float y\nend_header\n", "no z"},
      {af + "element vertex 0\nproperty int x\nproperty float y\nproperty float z\nend_header\n", "int x"},
      {af + "element vertex 0\n" + xyz + "property float x\nend_header\n", "duplicate x"},
      {af + "element vertex 0\nproperty list uchar float x\nproperty float y\nproperty float z\nend_header\n",
       "list x"},
      {af + "element vertex 0\n" + xyz + "property uchar red\nproperty uchar green\nend_header\n", "partial rgb"},
      {af + "element vertex 0\n" + xyz + "property float red\nproperty float green\nproperty float blue\nend_header\n",
       "float rgb"},
      {af + "element vertex 1\n" + xyz + "end_header\n1 2\n", "short line"},
      {af + "element vertex 1\n" + xyz + "end_header\n1 2 3 4\n", "extra values"},
      {af + "element vertex 1\n" + xyz + "end_header\n1 2 zz\n", "non-number"},
      {af + "element vertex 1\n" + xyz + "end_header\n1 2 3.0.0\n", "malformed number"},
      {af + "element vertex 1\n" + xyz + "end_header\n1 nan 3\n", "nan"},
      {af + "element vertex 1\n" + xyz + "end_header\n1 2 1e39\n", "overflows float"},
      {af + "element vertex 1\n" + xyz + "property uchar red\nproperty uchar green\nproperty uchar blue\n" +
           "end_header\n1 2 3 256 0 0\n",
       "colour 256"},
      {af + "element vertex 1\n" + xyz + "property uchar red\nproperty uchar green\nproperty uchar blue\n" +
           "end_header\n1 2 3 1.5 0 0\n",
       "colour 1.5"},
      {af + "element vertex 1\n" + xyz + "property list uchar int l\nend_header\n1 2 3 5 1 2\n", "list count lies"},
      {af + "element vertex 1\n" + xyz + "property list uchar int l\nend_header\n1 2 3 -1\n", "negative list"},
      {"ply\nformat ascii 1.0\ncomment " + std::string(70000, 'x') + "\nend_header\n", "long header"},
      {"ply\nformat ascii 1.0\ncomment " + std::string(70000, 'x'), "long header without newline"},
  };
  for (const auto& c : cases) {
    INFO(c.why);
    CHECK(has_code(io::parse_ply(bytes_of(c.text)), core_errc::bad_format));
  }
  // Non-finite coordinates name the vertex.
  auto nf = io::parse_ply(bytes_of(af + "element vertex 3\n" + xyz + "end_header\n1 2 3\n4 5 6\n7 inf 9\n"));
  REQUIRE(has_code(nf, core_errc::bad_format));
  CHECK(nf.error().index == 2u);
  std::vector<std::uint8_t> body;
  io::detail::store_le_f32(body, 1.0f);
  io::detail::store_le_f32(body, std::numeric_limits<float>::quiet_NaN());
  io::detail::store_le_f32(body, 1.0f);
  auto nb = io::parse_ply(binary_ply("ply\nformat binary_little_endian 1.0\nelement vertex 1\n" + xyz + "end_header\n", body));
  REQUIRE(has_code(nb, core_errc::bad_format));
  CHECK(nb.error().index == 0u);
  // Binary list whose count runs past the end.
  std::vector<std::uint8_t> lb(12, 0);
  lb.push_back(200);
  auto lr = io::parse_ply(binary_ply(
      "ply\nformat binary_little_endian 1.0\nelement vertex 1\n" + xyz + "property list uchar int l\nend_header\n", lb));
  CHECK(has_code(lr, core_errc::bad_format));
  // Zero-property elements with absurd counts do not hang.
  auto zp = io::parse_ply(bytes_of("ply\nformat binary_little_endian 1.0\nelement junk 18446744073709551615\n"
                                   "element vertex 0\n" + xyz + "end_header\n"));
  CHECK(zp);
  CHECK(has_code(io::read_ply("/nonexistent/x.ply"), core_errc::io_error));
  CHECK(has_code(io::write_ply("/nonexistent/dir/x.ply", point_cloud{}), core_errc::io_error));
}
