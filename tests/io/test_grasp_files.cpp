// SPDX-License-Identifier: Apache-2.0
#include "gvla/io/grasp_files.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

namespace {

const char* kHeader =
    "score,width_m,height_m,depth_m,r00,r01,r02,r10,r11,r12,r20,r21,r22,tx_m,ty_m,tz_m,object_id\n";
// Approach = camera +z (column 0 = (0,0,1)), closing = (0.6, 0.8, 0), height = (-0.8, 0.6, 0)... row-major.
const char* kRow1 = "0.3,0.05,0.02,0.02,0,0.6,-0.8,0,0.8,0.6,1,0,0,0.01,0.02,0.5,14\n";
const char* kRow2 = "0.1, 0.08 ,0.02,0.02,0,1,0,0,0,1,1,0,0,-0.1,0.0,0.6,-1\r\n";

std::vector<std::uint8_t> npy(const std::string& descr, const std::string& shape, std::size_t data_bytes,
                              const void* data, int major = 1) {
  std::string dict = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape + ", }";
  const std::size_t pre = major == 1 ? 10 : 12;
  while ((pre + dict.size() + 1) % 64 != 0) dict += ' ';
  dict += '\n';
  std::vector<std::uint8_t> b{0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<std::uint8_t>(major), 0};
  if (major == 1) {
    b.push_back(static_cast<std::uint8_t>(dict.size() & 0xFF));
    b.push_back(static_cast<std::uint8_t>(dict.size() >> 8));
  } else {
    for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(dict.size() >> (8 * i)));
  }
  b.insert(b.end(), dict.begin(), dict.end());
  const auto* d = static_cast<const std::uint8_t*>(data);
  b.insert(b.end(), d, d + data_bytes);
  return b;
}

std::vector<double> two_rows() {
  return {0.3, 0.05, 0.02, 0.02, 0, 0.6, -0.8, 0, 0.8, 0.6, 1, 0, 0, 0.01, 0.02, 0.5, 14,
          0.1, 0.08, 0.02, 0.02, 0, 1, 0, 0, 0, 1, 1, 0, 0, -0.1, 0.0, 0.6, -1};
}

}  // namespace

TEST_CASE("GraspNet CSV: good files with and without a header") {
  auto r = gvla::io::parse_graspnet_csv(std::string(kHeader) + kRow1 + "\n" + kRow2);
  REQUIRE(r.has_value());
  CHECK(r->rows() == 2);
  CHECK(r->header.size() == 17);
  CHECK(r->header.front() == "score");
  CHECK(r->values == two_rows());
  CHECK(r->object_id(0) == 14.0);
  CHECK(r->object_id(1) == -1.0);
  CHECK(r->row(1)[1] == 0.08);
  auto no_header = gvla::io::parse_graspnet_csv(std::string(kRow1) + kRow2);
  REQUIRE(no_header.has_value());
  CHECK(no_header->header.empty());
  CHECK(no_header->values == two_rows());
  // No trailing newline, exponent and '+' forms.
  auto exp = gvla::io::parse_graspnet_csv("3e-1,+5e-2,0.02,0.02,0,0.6,-0.8,0,0.8,0.6,1,0,0,0.01,0.02,0.5,14");
  REQUIRE(exp.has_value());
  CHECK(exp->values[0] == 0.3);
  CHECK(exp->values[1] == 0.05);
  // Empty file / header only: zero rows.
  CHECK(gvla::io::parse_graspnet_csv("").value().rows() == 0);
  CHECK(gvla::io::parse_graspnet_csv(kHeader).value().rows() == 0);
  CHECK(gvla::io::parse_graspnet_csv("\n\n  \n").value().rows() == 0);
}

TEST_CASE("GraspNet CSV rows convert to world candidates") {
  auto r = gvla::io::parse_graspnet_csv(std::string(kHeader) + kRow1);
  REQUIRE(r.has_value());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(1, 2, 3);
  auto c = gvla::io::graspnet_rows_to_candidates(*r, T);
  REQUIRE(c.has_value());
  REQUIRE(c->size() == 1);
  // GraspNet x (approach) = (0,0,1) becomes canonical z; TCP = t + depth * approach, then moved by T.
  CHECK(c->front().approach_world().isApprox(Eigen::Vector3d(0, 0, 1)));
  CHECK(c->front().closing_world().isApprox(Eigen::Vector3d(0.6, 0.8, 0)));
  CHECK(c->front().tcp_world().isApprox(Eigen::Vector3d(1.01, 2.02, 3.52)));
  CHECK(c->front().width_m == 0.05);
  CHECK(c->front().score == 0.3);
  // A non-orthonormal rotation is the conversion's error, with the row index.
  auto bad = gvla::io::parse_graspnet_csv(std::string(kRow1) + "0.3,0.05,0.02,0.02,0,2,0,0,0,1,1,0,0,0,0,0.5,1\n");
  REQUIRE(bad.has_value());
  auto e = gvla::io::graspnet_rows_to_candidates(*bad, T);
  CHECK(e.error().code == gvla::grasp_errc::not_orthonormal);
  CHECK(e.error().index == std::optional<std::size_t>{1});
}

TEST_CASE("GraspNet CSV: bad files are errors with specific codes") {
  // Truncated in the middle of the second row.
  const std::string full = std::string(kHeader) + kRow1 + kRow2;
  const std::string truncated = full.substr(0, full.size() - 20);
  auto t = gvla::io::parse_graspnet_csv(truncated);
  CHECK(t.error().code == gvla::grasp_errc::bad_row);
  CHECK(t.error().index == std::optional<std::size_t>{1});
  CHECK(t.error().offset == std::optional<std::size_t>{std::strlen(kHeader) + std::strlen(kRow1)});
  // Wrong column counts.
  CHECK(gvla::io::parse_graspnet_csv("1,2,3\n").error().code == gvla::grasp_errc::bad_row);
  auto more = gvla::io::parse_graspnet_csv(std::string(kRow1).substr(0, std::strlen(kRow1) - 1) + ",7\n");
  CHECK(more.error().code == gvla::grasp_errc::bad_row);
  CHECK(more.error().index == std::optional<std::size_t>{0});
  CHECK(gvla::io::parse_graspnet_csv("a,b,c\n").error().code == gvla::grasp_errc::bad_row);  // short header
  // Not a number / empty field / NaN / inf.
  std::string row = kRow1;
  // (A first line whose first field is not a number is a header; after a row it is a bad field.)
  auto bad_field = gvla::io::parse_graspnet_csv(std::string(kRow1) + row.replace(4, 4, "abcd"));
  CHECK(bad_field.error().code == gvla::grasp_errc::bad_row);
  CHECK(bad_field.error().index == std::optional<std::size_t>{1});
  CHECK(bad_field.error().offset == std::optional<std::size_t>{std::strlen(kRow1) + 4});
  CHECK(gvla::io::parse_graspnet_csv(",0.05,0.02,0.02,0,0.6,-0.8,0,0.8,0.6,1,0,0,0.01,0.02,0.5,14\n0,0\n")
            .error()
            .code == gvla::grasp_errc::bad_row);
  auto nan = gvla::io::parse_graspnet_csv(std::string(kRow1) + "nan,0.05,0.02,0.02,0,1,0,0,0,1,1,0,0,0,0,0.5,1\n");
  CHECK(nan.error().code == gvla::grasp_errc::bad_row);
  CHECK(nan.error().index == std::optional<std::size_t>{1});
  CHECK(nan.error().message.find("not finite") != std::string::npos);
  CHECK(gvla::io::parse_graspnet_csv("0.3,inf,0.02,0.02,0,1,0,0,0,1,1,0,0,0,0,0.5,1\n").error().code ==
        gvla::grasp_errc::bad_row);
  CHECK(gvla::io::parse_graspnet_csv("0.3,1e999,0.02,0.02,0,1,0,0,0,1,1,0,0,0,0,0.5,1\n").error().code ==
        gvla::grasp_errc::bad_row);
  CHECK(gvla::io::parse_graspnet_csv(std::string(kRow1) + "0.3 0.05,0.02,0.02,0,1,0,0,0,1,1,0,0,0,0,0.5,1,1\n").error().code ==
        gvla::grasp_errc::bad_row);
  // A huge header line.
  const std::string huge(gvla::io::max_csv_line_bytes + 10, 'h');
  CHECK(gvla::io::parse_graspnet_csv(huge + "\n" + kRow1).error().code == gvla::core_errc::bad_format);
  // Embedded NUL bytes are just bad fields.
  const std::string nul("0.3\0,1", 6);
  CHECK(gvla::io::parse_graspnet_csv(nul).error().code == gvla::grasp_errc::bad_row);
}

TEST_CASE("GraspNet NPY: good f8 / f4 files, versions 1 and 2, one-row shape") {
  const std::vector<double> d = two_rows();
  auto r = gvla::io::decode_graspnet_npy(npy("<f8", "(2, 17)", d.size() * 8, d.data()));
  REQUIRE(r.has_value());
  CHECK(r->rows() == 2);
  CHECK(r->values == d);
  auto v2 = gvla::io::decode_graspnet_npy(npy("<f8", "(2, 17)", d.size() * 8, d.data(), 2));
  REQUIRE(v2.has_value());
  CHECK(v2->values == d);
  std::vector<float> f(d.begin(), d.end());
  auto rf = gvla::io::decode_graspnet_npy(npy("<f4", "(2, 17)", f.size() * 4, f.data()));
  REQUIRE(rf.has_value());
  CHECK(rf->values[1] == static_cast<double>(0.05f));
  auto one = gvla::io::decode_graspnet_npy(npy("<f8", "(17,)", 17 * 8, d.data()));
  REQUIRE(one.has_value());
  CHECK(one->rows() == 1);
  auto zero = gvla::io::decode_graspnet_npy(npy("<f8", "(0, 17)", 0, d.data()));
  REQUIRE(zero.has_value());
  CHECK(zero->rows() == 0);
}

TEST_CASE("GraspNet NPY: bad files are errors with specific codes") {
  std::vector<double> d = two_rows();
  auto code = [](const std::vector<std::uint8_t>& b) { return gvla::io::decode_graspnet_npy(b).error().code; };
  // Truncated data, trailing data, truncated header.
  auto good = npy("<f8", "(2, 17)", d.size() * 8, d.data());
  CHECK(code(std::vector<std::uint8_t>(good.begin(), good.end() - 5)) == gvla::core_errc::bad_format);
  auto longer = good;
  longer.push_back(0);
  CHECK(code(longer) == gvla::core_errc::bad_format);
  CHECK(code(std::vector<std::uint8_t>(good.begin(), good.begin() + 40)) == gvla::core_errc::bad_format);
  CHECK(code(std::vector<std::uint8_t>(good.begin(), good.begin() + 5)) == gvla::core_errc::bad_format);
  // Wrong column count / rank.
  CHECK(code(npy("<f8", "(2, 16)", 32 * 8, d.data())) == gvla::grasp_errc::bad_row);
  CHECK(code(npy("<f8", "(34,)", 34 * 8, d.data())) == gvla::grasp_errc::bad_row);
  CHECK(code(npy("<f8", "(1, 2, 17)", 34 * 8, d.data())) == gvla::grasp_errc::bad_row);
  // Unsupported dtypes.
  CHECK(code(npy(">f8", "(2, 17)", d.size() * 8, d.data())) == gvla::core_errc::bad_format);
  CHECK(code(npy("<i8", "(2, 17)", d.size() * 8, d.data())) == gvla::core_errc::bad_format);
  // NaN and inf values, with the row.
  d[17 + 13] = std::numeric_limits<double>::quiet_NaN();
  auto e = gvla::io::decode_graspnet_npy(npy("<f8", "(2, 17)", d.size() * 8, d.data()));
  CHECK(e.error().code == gvla::grasp_errc::bad_row);
  CHECK(e.error().index == std::optional<std::size_t>{1});
  d[17 + 13] = std::numeric_limits<double>::infinity();
  CHECK(code(npy("<f8", "(2, 17)", d.size() * 8, d.data())) == gvla::grasp_errc::bad_row);
  // Huge header length and huge shapes.
  auto huge = good;
  huge[6] = 2;
  huge.insert(huge.begin() + 10, {0, 0});
  huge[8] = 0xFF;
  huge[9] = 0xFF;
  huge[10] = 0xFF;
  huge[11] = 0x7F;
  CHECK(code(huge) == gvla::core_errc::bad_format);
  CHECK(code(npy("<f8", "(99999999999, 17)", 0, d.data())) == gvla::core_errc::too_large);
  CHECK(!gvla::io::decode_graspnet_npy(npy("<f8", "(18446744073709551615, 17)", 0, d.data())).has_value());
  // Fortran order.
  auto fo = npy("<f8", "(2, 17)", d.size() * 8, d.data());
  const std::string needle = "False";
  auto it = std::search(fo.begin(), fo.end(), needle.begin(), needle.end());
  REQUIRE(it != fo.end());
  const std::string replacement = "True ";
  std::copy(replacement.begin(), replacement.end(), it);
  CHECK(code(fo) == gvla::core_errc::bad_format);
  // Not a .npy at all.
  const std::string csv = kRow1;
  CHECK(code(std::vector<std::uint8_t>(csv.begin(), csv.end())) == gvla::core_errc::bad_format);
}

TEST_CASE("GraspNet rows: an object_id that is not an integer is a bad row (no label could match it)") {
  for (const char* id : {"14.5", "-0.25", "1e12", "3e9"}) {
    CAPTURE(id);
    const std::string row = std::string("0.3,0.05,0.02,0.02,0,1,0,0,0,1,1,0,0,0,0,0.5,") + id + "\n";
    auto e = gvla::io::parse_graspnet_csv(std::string(kRow1) + row);
    REQUIRE_FALSE(e);
    CHECK(e.error().code == gvla::grasp_errc::bad_row);
    CHECK(e.error().index == std::optional<std::size_t>{1});
    CHECK(e.error().offset == std::string(kRow1).size() + row.rfind(',') + 1);
    CHECK(e.error().message.find("object_id") != std::string::npos);
  }
  for (const char* id : {"0", "-1", "87", "2147483648", "-2147483648", "14.0"}) {
    CAPTURE(id);
    CHECK(gvla::io::parse_graspnet_csv(std::string("0.3,0.05,0.02,0.02,0,1,0,0,0,1,1,0,0,0,0,0.5,") + id + "\n"));
  }
  std::vector<double> d = two_rows();
  d[17 + 16] = 2.5;
  auto e = gvla::io::decode_graspnet_npy(npy("<f8", "(2, 17)", d.size() * 8, d.data()));
  REQUIRE_FALSE(e);
  CHECK(e.error().code == gvla::grasp_errc::bad_row);
  CHECK(e.error().index == std::optional<std::size_t>{1});
  std::vector<float> f(d.begin(), d.end());
  f[17 + 16] = 7.0f;
  CHECK(gvla::io::decode_graspnet_npy(npy("<f4", "(2, 17)", f.size() * 4, f.data())));
  f[16] = 0.5f;
  CHECK(gvla::io::decode_graspnet_npy(npy("<f4", "(2, 17)", f.size() * 4, f.data())).error().code ==
        gvla::grasp_errc::bad_row);
}

TEST_CASE("grasp files on disk: CSV / NPY by extension, missing file") {
  const std::filesystem::path dir = std::filesystem::path(GVLA_TEST_BINARY_DIR) / "grasp_files_test";
  std::filesystem::create_directories(dir);
  const std::string csv = std::string(kHeader) + kRow1 + kRow2;
  REQUIRE(gvla::io::write_file_text(dir / "g.csv", csv).has_value());
  const std::vector<double> d = two_rows();
  const auto bytes = npy("<f8", "(2, 17)", d.size() * 8, d.data());
  REQUIRE(gvla::io::write_file_bytes(dir / "g.npy", bytes).has_value());
  auto a = gvla::io::read_graspnet_file(dir / "g.csv");
  auto b = gvla::io::read_graspnet_file(dir / "g.npy");
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  CHECK(a->values == b->values);
  CHECK(gvla::io::read_graspnet_file(dir / "missing.npy").error().code == gvla::core_errc::io_error);
  CHECK(gvla::io::read_graspnet_csv(dir / "missing.csv").error().code == gvla::core_errc::io_error);
}

TEST_CASE("GraspNet CSV: a first row that fails to parse is a bad row, not a header") {
  for (const char* first : {"1e400", "0x10", "-nan(x)", ".5e", "+"}) {
    CAPTURE(first);
    std::string row = kRow1;
    row.replace(0, row.find(','), first);
    auto r = gvla::io::parse_graspnet_csv(row + kRow2);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == gvla::grasp_errc::bad_row);
    CHECK(r.error().index == std::optional<std::size_t>{0});
  }
  // A real header still is one.
  auto h = gvla::io::parse_graspnet_csv(std::string(kHeader) + kRow1);
  REQUIRE(h.has_value());
  CHECK(h->rows() == 1);
}

namespace candidates_json_test {

const char* kIdentity = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";

std::string one(const std::string& fields) { return "[{" + fields + "}]"; }

void expect_bad(const std::string& text, gvla::core_errc code, std::optional<std::size_t> index = std::nullopt) {
  CAPTURE(text);
  auto r = gvla::io::parse_candidates_json(text);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::make_error_code(code));
  CHECK_FALSE(r.error().message.empty());
  if (index) CHECK(r.error().index == index);
}

}  // namespace candidates_json_test

TEST_CASE("parse_candidates_json: a bare array, defaults, and the pose kept as written") {
  using namespace candidates_json_test;
  const std::string text = std::string("[{\"T\": ") + kIdentity + ", \"width\": 0.04}, {\"T\": " +
                           "[[2,0,0,0.1],[0,1,0,0.2],[0,0,1,0.3],[0,0,0,1]], \"width\": 0.05, \"score\": 0.7, \"depth\": 0.02}]";
  auto r = gvla::io::parse_candidates_json(text);
  REQUIRE(r);
  CHECK_FALSE(r->convention);
  CHECK_FALSE(r->frame);
  REQUIRE(r->candidates.size() == 2);
  CHECK(r->candidates[0].width_m == 0.04);
  CHECK(r->candidates[0].score == 0.0);
  CHECK(r->candidates[0].depth_m == 0.0);
  // Not orthonormal: kept as written; the collision filter decides (invalid / re-orthonormalised).
  CHECK(r->candidates[1].T_world_grasp.matrix()(0, 0) == 2.0);
  CHECK(r->candidates[1].T_world_grasp.translation().isApprox(Eigen::Vector3d(0.1, 0.2, 0.3)));
  CHECK(r->candidates[1].score == 0.7);
  CHECK(r->candidates[1].depth_m == 0.02);
}

TEST_CASE("parse_candidates_json: the object form with convention and frame") {
  using namespace candidates_json_test;
  auto r = gvla::io::parse_candidates_json(std::string("{\"convention\": \"contact-graspnet\", \"frame\": \"camera\", "
                                                       "\"candidates\": [{\"T\": ") + kIdentity + ", \"width\": 0.01}]}");
  REQUIRE(r);
  CHECK(r->convention == gvla::grasp_convention::contact_graspnet);
  CHECK(r->frame == gvla::io::grasp_pose_frame::camera);
  CHECK(r->candidates.size() == 1);
  auto empty = gvla::io::parse_candidates_json(R"({"convention": "graspnet", "frame": "world", "candidates": []})");
  REQUIRE(empty);
  CHECK(empty->convention == gvla::grasp_convention::graspnet);
  CHECK(empty->frame == gvla::io::grasp_pose_frame::world);
  CHECK(empty->candidates.empty());
  CHECK(gvla::io::parse_grasp_convention("contact_graspnet") == gvla::grasp_convention::contact_graspnet);
  CHECK(gvla::io::parse_grasp_convention("canonical") == gvla::grasp_convention::canonical);
  CHECK_FALSE(gvla::io::parse_grasp_convention("GraspNet"));
}

TEST_CASE("parse_candidates_json: wrong types and missing fields are bad_format with the candidate index") {
  using namespace candidates_json_test;
  using gvla::core_errc;
  const std::string T = std::string("\"T\": ") + kIdentity;
  expect_bad("{}", core_errc::bad_format);                                      // no candidates
  expect_bad(R"({"candidates": {}})", core_errc::bad_format);                   // not an array
  expect_bad("42", core_errc::bad_format);
  expect_bad(R"("text")", core_errc::bad_format);
  expect_bad(R"({"convention": 3, "candidates": []})", core_errc::bad_format);
  expect_bad(R"({"convention": "openai", "candidates": []})", core_errc::bad_format);
  expect_bad(R"({"frame": "robot", "candidates": []})", core_errc::bad_format);
  expect_bad(R"({"frame": null, "candidates": []})", core_errc::bad_format);
  expect_bad("[" + std::string("{") + T + ", \"width\": 0.04}, 7]", core_errc::bad_format, 1);  // not an object
  expect_bad(one("\"width\": 0.04"), core_errc::bad_format, 0);                 // no T
  expect_bad(one(T), core_errc::bad_format, 0);                                 // no width
  expect_bad(one(T + ", \"width\": \"0.04\""), core_errc::bad_format, 0);
  expect_bad(one(T + ", \"width\": 0.04, \"score\": true"), core_errc::bad_format, 0);
  expect_bad(one(T + ", \"width\": 0.04, \"depth\": null"), core_errc::bad_format, 0);
  expect_bad(one("\"T\": [[1,0,0,0],[0,1,0,0],[0,0,1,0]], \"width\": 0.04"), core_errc::bad_format, 0);
  expect_bad(one("\"T\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0]], \"width\": 0.04"), core_errc::bad_format, 0);
  expect_bad(one("\"T\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,\"1\"]], \"width\": 0.04"), core_errc::bad_format, 0);
  expect_bad(one("\"T\": 1, \"width\": 0.04"), core_errc::bad_format, 0);
}

TEST_CASE("parse_candidates_json: an unknown key is bad_format, named (a typo must not change the frame or a default)") {
  using namespace candidates_json_test;
  using gvla::core_errc;
  const std::string T = std::string("\"T\": ") + kIdentity;
  expect_bad("{\"frme\": \"camera\", \"candidates\": [{" + T + ", \"width\": 0.04}]}", core_errc::bad_format);
  expect_bad("{\"candidates\": [], \"note\": 1}", core_errc::bad_format);
  expect_bad("[{" + T + ", \"width\": 0.04}, {" + T + ", \"width\": 0.04, \"depht\": 0.02}]", core_errc::bad_format, 1);
  expect_bad(one(T + ", \"width\": 0.04, \"x\": {}"), core_errc::bad_format, 0);
  auto r = gvla::io::parse_candidates_json("{\"frme\": \"camera\", \"candidates\": []}");
  REQUIRE_FALSE(r);
  CHECK(r.error().message.find("\"frme\"") != std::string::npos);
  auto c = gvla::io::parse_candidates_json(one(T + ", \"width\": 0.04, \"scroe\": 1"));
  REQUIRE_FALSE(c);
  CHECK(c.error().message.find("\"scroe\"") != std::string::npos);
  CHECK(c.error().index == 0);
}

TEST_CASE("parse_candidates_json: syntax, NaN, huge numbers and deep nesting give a code and a byte offset") {
  using namespace candidates_json_test;
  auto deep = gvla::io::parse_candidates_json(std::string(200000, '[') + std::string(200000, ']'));
  REQUIRE_FALSE(deep);
  CHECK(deep.error().code == gvla::make_error_code(gvla::core_errc::too_large));
  CHECK(deep.error().offset == std::size_t{16});  // the 17th '[' is over the depth limit of 16
  for (const char* t : {"[{\"T\": 1e400, \"width\": 0.04}]", "[{\"width\": NaN}]", "[{\"width\": -Infinity}]",
                        "[{\"width\": 0.04}", "[] []", ""}) {
    CAPTURE(t);
    auto r = gvla::io::parse_candidates_json(t);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == gvla::make_error_code(gvla::core_errc::bad_format));
    CHECK(r.error().offset.has_value());
  }
  auto off = gvla::io::parse_candidates_json("[{\"width\": 1e400}]");
  REQUIRE_FALSE(off);
  CHECK(off.error().offset.value() >= 11);
  CHECK(off.error().offset.value() <= 17);
  // The largest finite doubles are JSON numbers: accepted as written (the filter rejects the pose).
  auto big = gvla::io::parse_candidates_json(
      "[{\"T\": [[1e308,0,0,-1e308],[0,1,0,0],[0,0,1,0],[0,0,0,1]], \"width\": 4.9e-324}]");
  REQUIRE(big);
  CHECK(big->candidates[0].T_world_grasp.matrix()(0, 3) == -1e308);
  CHECK(big->candidates[0].width_m > 0.0);
}

TEST_CASE("read_candidates_json: missing file and the size limit") {
  auto r = gvla::io::read_candidates_json("/nonexistent/candidates.json");
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::make_error_code(gvla::core_errc::io_error));
  auto lim = gvla::io::candidates_json_limits();
  CHECK(lim.max_bytes == gvla::io::max_candidates_json_bytes);
  CHECK(lim.max_depth == 16);
}
