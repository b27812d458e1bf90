// SPDX-License-Identifier: Apache-2.0
#include "gvla/core/cloud.hpp"

#include <doctest/doctest.h>

#include <ostream>

#include <array>
#include <memory>
#include <utility>
#include <span>
#include <vector>

using namespace gvla;

namespace {

const std::vector<Eigen::Vector3f> ref = {{1, 2, 3}, {-4, 5.5f, 6}, {0.125f, -8, 9}};

template <class C>
void check_cloud(const C& c) {
  static_assert(point_cloud_like<C>);
  REQUIRE(traits::size(c) == ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) CHECK(traits::point(c, i) == ref[i]);
  if constexpr (traits::has_packed_xyz<C>) {
    const float* d = traits::data(c);
    REQUIRE(d != nullptr);
    for (std::size_t i = 0; i < ref.size(); ++i)
      for (int k = 0; k < 3; ++k) CHECK(d[3 * i + static_cast<std::size_t>(k)] == ref[i][k]);
  }
}

}  // namespace

TEST_CASE("cloud traits: every shipped specialisation reads the same points") {
  point_cloud pc;
  pc.xyz = ref;
  check_cloud(pc);
  check_cloud(ref);
  std::vector<Eigen::Vector3d> vd;
  for (const auto& p : ref) vd.push_back(p.cast<double>());
  check_cloud(vd);
  check_cloud(std::span<const Eigen::Vector3f>(ref));
  std::vector<Eigen::Vector3f> mut = ref;
  check_cloud(std::span<Eigen::Vector3f>(mut));
  check_cloud(std::span<const Eigen::Vector3f, 3>(ref.data(), 3));
  Eigen::Matrix3Xf m(3, 3);
  for (int i = 0; i < 3; ++i) m.col(i) = ref[static_cast<std::size_t>(i)];
  check_cloud(m);
  check_cloud(Eigen::Map<const Eigen::Matrix3Xf>(m.data(), 3, 3));
  check_cloud(pc.matrix());
  const Eigen::Matrix3Xd md = m.cast<double>();
  check_cloud(md);

  static_assert(traits::has_packed_xyz<point_cloud>);
  static_assert(traits::has_packed_xyz<std::vector<Eigen::Vector3f>>);
  static_assert(traits::has_packed_xyz<Eigen::Matrix3Xf>);
  static_assert(!traits::has_packed_xyz<std::vector<Eigen::Vector3d>>);
  static_assert(!traits::has_packed_xyz<Eigen::Matrix3Xd>);
  static_assert(!point_cloud_like<std::vector<float>>);
  static_assert(!point_cloud_like<Eigen::MatrixXf>);
  static_assert(!point_cloud_like<int>);
}

TEST_CASE("cloud traits: empty clouds give size 0 and a null data pointer") {
  CHECK(traits::size(point_cloud{}) == 0);
  CHECK(traits::data(point_cloud{}) == nullptr);
  CHECK(traits::data(std::vector<Eigen::Vector3f>{}) == nullptr);
  CHECK(traits::data(std::span<const Eigen::Vector3f>{}) == nullptr);
  CHECK(traits::data(Eigen::Matrix3Xf(3, 0)) == nullptr);
  CHECK(traits::size(Eigen::Matrix3Xd(3, 0)) == 0);
  const point_cloud e;
  CHECK(e.matrix().cols() == 0);
  CHECK(traits::data(e.matrix()) == nullptr);
}

TEST_CASE("index_vector: values given are kept; only value-less growth is left unwritten") {
  index_vector v{7, 8};
  v.resize(5, 9u);  // with a value: filled
  CHECK(v == index_vector{7, 8, 9, 9, 9});
  v.resize(1);  // shrinking keeps the front
  CHECK(v == index_vector{7});
  v.resize(4);  // value-less growth: the old element is kept, the new ones are then written
  CHECK(v[0] == 7u);
  for (std::size_t i = 1; i < v.size(); ++i) v[i] = static_cast<std::uint32_t>(10 * i);
  v.push_back(40);
  v.insert(v.begin(), 1u);
  CHECK(v == index_vector{1, 7, 10, 20, 30, 40});
  // Reads as a span and copies to a std::vector.
  const std::span<const std::uint32_t> sp = v;
  CHECK(sp.size() == 6);
  CHECK(std::vector<std::uint32_t>(v.begin(), v.end()) == std::vector<std::uint32_t>{1, 7, 10, 20, 30, 40});
  // Copy, move and swap keep the elements (the allocator is stateless).
  index_vector w = v;
  index_vector m = std::move(w);
  CHECK(m == v);
  index_vector e;
  e.swap(m);
  CHECK(e == v);
  CHECK(m.empty());
  CHECK(std::allocator_traits<index_vector::allocator_type>::is_always_equal::value);
}

TEST_CASE("point_cloud: channels, consistency, select, matrix, clear") {
  point_cloud pc;
  pc.xyz = ref;
  CHECK(pc.size() == 3);
  CHECK_FALSE(pc.empty());
  CHECK_FALSE(pc.has_rgb());
  CHECK_FALSE(pc.has_pixel_index());
  CHECK(pc.consistent());
  pc.rgb = {{1, 1, 1}, {2, 2, 2}};
  CHECK_FALSE(pc.consistent());
  pc.rgb.push_back({3, 3, 3});
  CHECK(pc.consistent());
  pc.pixel_index = {10, 20};
  CHECK_FALSE(pc.consistent());
  pc.pixel_index.push_back(30);
  CHECK(pc.consistent());

  const std::array<std::uint32_t, 3> idx = {2, 0, 2};
  const point_cloud s = pc.select(idx);
  REQUIRE(s.size() == 3);
  CHECK(s.xyz[0] == ref[2]);
  CHECK(s.xyz[1] == ref[0]);
  CHECK(s.xyz[2] == ref[2]);
  CHECK(s.rgb == std::vector<rgb8>{{3, 3, 3}, {1, 1, 1}, {3, 3, 3}});
  CHECK(s.pixel_index == index_vector{30, 10, 30});
  CHECK(s.consistent());
  CHECK(pc.select({}).empty());

  point_cloud bare;
  bare.xyz = ref;
  const point_cloud b = bare.select(std::array<std::uint32_t, 1>{1});
  CHECK(b.xyz == std::vector<Eigen::Vector3f>{ref[1]});
  CHECK(b.rgb.empty());
  CHECK(b.pixel_index.empty());

  const auto M = pc.matrix();
  CHECK(M.cols() == 3);
  CHECK(M(1, 1) == 5.5f);
  CHECK(M.col(2) == ref[2]);
  CHECK(M.data() == pc.xyz.front().data());  // no copy
  pc.clear();
  CHECK(pc.empty());
  CHECK(pc.rgb.empty());
  CHECK(pc.pixel_index.empty());
  CHECK(no_pixel == 0xFFFFFFFFu);
}
