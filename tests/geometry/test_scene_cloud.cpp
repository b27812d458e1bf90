// SPDX-License-Identifier: Apache-2.0
#include "gvla/geometry/scene_cloud.hpp"

#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;

TEST_CASE("scene_cloud: strided views equal the strided back-projection exactly") {
  const auto s = sim::render(sim::scene_config::tabletop(160, 120, 5));
  for (const auto* name : {"f32", "u16"}) {
    CAPTURE(name);
    const bool u16 = std::string_view(name) == "u16";
    auto scene = u16 ? scene_cloud::create(s.depth_view_mm(), s.cam) : scene_cloud::create(s.depth_view_m(), s.cam);
    REQUIRE(scene.has_value());
    CHECK(scene->width() == 160);
    CHECK(scene->height() == 120);
    for (int stride : {1, 2, 3, 7}) {
      CAPTURE(stride);
      backproject_options o{.min_depth = 0.05f, .max_depth = 5.0f, .stride = stride, .roi = {}, .frame = cloud_frame::world};
      const auto ref = u16 ? backproject(s.depth_view_mm(), s.cam, o) : backproject(s.depth_view_m(), s.cam, o);
      REQUIRE(ref.has_value());
      const auto got = scene->strided(stride);
      REQUIRE(got.size() == ref->size());
      bool same = true;
      for (std::size_t i = 0; i < got.size(); ++i) same = same && got[i] == ref->xyz[i];
      CHECK(same);
    }
  }
}

TEST_CASE("scene_cloud: points under a mask equal the masked back-projection exactly") {
  const auto s = sim::render(sim::scene_config::tabletop(200, 150, 9));
  auto scene = scene_cloud::create(s.depth_view_m(), s.cam);
  REQUIRE(scene.has_value());
  for (std::uint8_t label = 0; label <= 4; ++label) {
    CAPTURE(int(label));
    const label_mask<std::uint8_t> m{s.labels.view(), label};
    backproject_options o{.min_depth = 0.05f, .max_depth = 5.0f, .stride = 1, .roi = {}, .frame = cloud_frame::world};
    const auto ref = backproject(s.depth_view_m(), m, s.cam, o);
    REQUIRE(ref.has_value());
    const auto got = scene->under(m);
    REQUIRE(got.has_value());
    REQUIRE(got->size() == ref->size());
    CHECK(got->xyz == ref->xyz);
    CHECK(got->pixel_index == ref->pixel_index);
  }
}

namespace {
/// A mask known only through operator() (the pixel-by-pixel path of `under`).
struct scene_cloud_any_mask {
  gvla::image_view<std::uint8_t> px;
  [[nodiscard]] bool operator()(int x, int y) const noexcept { return px(x, y) != 0; }
  [[nodiscard]] int width() const noexcept { return px.width(); }
  [[nodiscard]] int height() const noexcept { return px.height(); }
};
}  // namespace

TEST_CASE("scene_cloud: a binary mask (runs, padded rows) gives the points of the pixel-by-pixel path") {
  const auto s = sim::render(sim::scene_config::tabletop(203, 151, 4));
  auto scene = scene_cloud::create(s.depth_view_m(), s.cam);
  REQUIRE(scene.has_value());
  // A mask with padded rows (stride 211 bytes): random runs and single pixels, a full
  // row, an empty row and set pixels at both ends of rows.
  const int W = 203, H = 151, stride = 211;
  std::vector<std::uint8_t> buf(static_cast<std::size_t>(stride) * H, 0xAB);  // padding is garbage
  std::mt19937 rng{5};
  std::uniform_int_distribution<int> coin(0, 9);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      std::uint8_t v = coin(rng) < 3 ? std::uint8_t{255} : std::uint8_t{0};
      if (y == 10) v = 1;
      if (y == 11) v = 0;
      if (x == 0 || x == W - 1) v = y % 2 == 0 ? 7 : 0;
      buf[static_cast<std::size_t>(y) * stride + static_cast<std::size_t>(x)] = v;
    }
  const image_view<std::uint8_t> view(buf.data(), W, H, stride);
  const auto got = scene->under(binary_mask{view});
  const auto ref = scene->under(scene_cloud_any_mask{view});
  REQUIRE(got.has_value());
  REQUIRE(ref.has_value());
  CHECK(got->size() > 0);
  CHECK(got->xyz == ref->xyz);
  CHECK(got->pixel_index == ref->pixel_index);
}

TEST_CASE("scene_cloud: bad input") {
  const auto s = sim::render(sim::scene_config::tabletop(64, 48, 1));
  SUBCASE("a mask of another size") {
    auto scene = scene_cloud::create(s.depth_view_m(), s.cam);
    REQUIRE(scene.has_value());
    const image<std::uint8_t> m(32, 48, 1);
    const auto r = scene->under(binary_mask{m.view()});
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == core_errc::shape_mismatch);
  }
  SUBCASE("a bad depth range names the field") {
    for (const auto& range : {scene_depth_range{-1.0f, 5.0f}, scene_depth_range{1.0f, 0.5f},
                              scene_depth_range{std::numeric_limits<float>::quiet_NaN(), 5.0f},
                              scene_depth_range{0.1f, std::numeric_limits<float>::quiet_NaN()}}) {
      const auto r = scene_cloud::create(s.depth_view_m(), s.cam, range);
      REQUIRE_FALSE(r.has_value());
      CHECK(r.error().message.find("scene_depth_range::") != std::string::npos);
    }
  }
  SUBCASE("depth and intrinsics disagree") {
    camera cam = s.cam;
    cam.intrinsics.width = 32;
    const auto r = scene_cloud::create(s.depth_view_m(), cam);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == core_errc::shape_mismatch);
  }
  SUBCASE("all-invalid depth gives an empty scene, not an error") {
    const image<float> zero(64, 48, 0.0f);
    const auto r = scene_cloud::create(depth_view<float>(zero.view()), s.cam);
    REQUIRE(r.has_value());
    CHECK(r->empty());
    CHECK(r->strided(2).empty());
    const image<std::uint8_t> m(64, 48, 1);
    CHECK(r->under(binary_mask{m.view()})->empty());
  }
}

TEST_CASE("scene_cloud: points under a mask within bounds that hold it equal those of the whole mask") {
  const auto s = sim::render(sim::scene_config::tabletop(203, 151, 6));
  auto scene = scene_cloud::create(s.depth_view_m(), s.cam);
  REQUIRE(scene.has_value());
  for (std::uint8_t label = 1; label <= 6; ++label) {
    CAPTURE(int(label));
    const label_mask<std::uint8_t> m{s.labels.view(), label};
    const scene_cloud_any_mask any{s.labels.view()};
    int x0 = 203, x1 = -1, y0 = 151, y1 = -1;
    for (int y = 0; y < 151; ++y)
      for (int x = 0; x < 203; ++x)
        if (m(x, y)) {
          x0 = std::min(x0, x);
          x1 = std::max(x1, x);
          y0 = std::min(y0, y);
          y1 = std::max(y1, y);
        }
    if (x1 < 0) continue;
    const auto ref = scene->under(m);
    REQUIRE(ref.has_value());
    const pixel_roi tight{x0, y0, x1 - x0 + 1, y1 - y0 + 1};
    const pixel_roi loose{std::max(0, x0 - 4), std::max(0, y0 - 3), std::min(203, x1 + 6) - std::max(0, x0 - 4),
                          std::min(151, y1 + 2) - std::max(0, y0 - 3)};
    for (const pixel_roi& b : {tight, loose, pixel_roi{0, 0, 203, 151}}) {
      const auto got = scene->under(m, b);
      REQUIRE(got.has_value());
      CHECK(got->xyz == ref->xyz);
      CHECK(got->pixel_index == ref->pixel_index);
    }
    // The pixel-by-pixel path: every labelled pixel inside the bounds, the same as without them.
    const auto all = scene->under(any);
    const auto all_in = scene->under(any, pixel_roi{0, 0, 203, 151});
    REQUIRE(all.has_value());
    REQUIRE(all_in.has_value());
    CHECK(all->pixel_index == all_in->pixel_index);
  }
  SUBCASE("bounds not inside the frame; empty bounds") {
    const label_mask<std::uint8_t> m{s.labels.view(), 1};
    for (const pixel_roi& b : {pixel_roi{-1, 0, 5, 5}, pixel_roi{200, 0, 4, 5}, pixel_roi{0, 150, 5, 2}}) {
      const auto r = scene->under(m, b);
      REQUIRE_FALSE(r.has_value());
      CHECK(r.error().code == core_errc::out_of_range);
    }
    const auto e = scene->under(m, pixel_roi{10, 10, 0, 0});
    REQUIRE(e.has_value());
    CHECK(e->empty());
  }
}

TEST_CASE("scene_cloud: a scene built at a stride holds the strided back-projection, and its views follow it") {
  const auto s = sim::render(sim::scene_config::tabletop(203, 151, 7));
  const backproject_options base{.min_depth = 0.05f, .max_depth = 5.0f, .stride = 1, .roi = {}, .frame = cloud_frame::world};
  auto bp = [&](int stride) {
    backproject_options o = base;
    o.stride = stride;
    return backproject(s.depth_view_mm(), s.cam, o).value();
  };
  for (int k : {1, 2, 3}) {
    CAPTURE(k);
    const auto scene = scene_cloud::create(s.depth_view_mm(), s.cam, {}, k);
    REQUIRE(scene.has_value());
    CHECK(scene->stride() == k);
    CHECK(scene->range().min_depth == 0.05f);
    CHECK(scene->cam().intrinsics.width == 203);
    const auto ref = bp(k);
    CHECK(scene->points().xyz == ref.xyz);
    CHECK(scene->points().pixel_index == ref.pixel_index);
    CHECK(scene->strided(k) == ref.xyz);
    CHECK(scene->strided(1) == ref.xyz);
    // A multiple of the stride: that stride's back-projection.
    CHECK(scene->strided(2 * k) == bp(2 * k).xyz);
  }
  // Another stride: the stored points at multiples of it (both strides' multiples).
  const auto two = scene_cloud::create(s.depth_view_mm(), s.cam, {}, 2).value();
  CHECK(two.strided(3) == bp(6).xyz);
  // Under a mask: the stored points under it.
  const label_mask<std::uint8_t> m{s.labels.view(), 1};
  const auto under = two.under(m).value();
  const auto all = scene_cloud::create(s.depth_view_mm(), s.cam).value().under(m).value();
  index_vector even;
  for (const std::uint32_t p : all.pixel_index)
    if ((p % 203) % 2 == 0 && (p / 203) % 2 == 0) even.push_back(p);
  CHECK(under.pixel_index == even);
  for (int bad : {0, -1, 65}) {
    CAPTURE(bad);
    const auto r = scene_cloud::create(s.depth_view_mm(), s.cam, {}, bad);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == core_errc::invalid_argument);
  }
}

TEST_CASE("scene_cloud: points_seeing holds every stored point inside the box, in order (brute-force oracle)") {
  const auto s = sim::render(sim::scene_config::tabletop(240, 180, 8));
  for (int k : {1, 2}) {
    CAPTURE(k);
    const auto scene = scene_cloud::create(s.depth_view_m(), s.cam, {}, k).value();
    const auto& xyz = scene.points().xyz;
    std::mt19937 rng{11};
    std::uniform_int_distribution<std::size_t> pick(0, xyz.size() - 1);
    std::uniform_real_distribution<double> half(0.0, 0.15);
    std::size_t narrowed = 0;
    std::vector<Eigen::Vector3f> reused(7, Eigen::Vector3f::Constant(-1.0f));
    for (int t = 0; t < 300; ++t) {
      // Boxes about scene points (a point exactly on a face when the box is a point).
      const Eigen::Vector3d c = xyz[pick(rng)].cast<double>();
      Eigen::Vector3d h(half(rng), half(rng), half(rng));
      if (t % 10 == 0) h.setZero();
      const Eigen::AlignedBox3d box(c - h, c + h);
      const auto seen = scene.points_seeing(box);
      // The into form gives the same points, into a buffer that held others (the last window).
      scene.points_seeing_into(box, reused);
      CHECK(reused == seen);
      // In the scene's order, and a superset of the box's points.
      std::vector<Eigen::Vector3f> inside;
      for (const auto& p : xyz)
        if (box.contains(p.cast<double>())) inside.push_back(p);
      std::size_t j = 0, k2 = 0;
      for (std::size_t i = 0; i < xyz.size() && j < seen.size(); ++i)
        if (xyz[i] == seen[j]) ++j;
      CHECK(j == seen.size());  // a subsequence of the scene
      for (std::size_t i = 0; i < seen.size() && k2 < inside.size(); ++i)
        if (seen[i] == inside[k2]) ++k2;
      CHECK(k2 == inside.size());  // holds every point inside the box
      narrowed += seen.size() < xyz.size() / 4 ? 1 : 0;
    }
    CHECK(narrowed > 200);  // the window does narrow the scene
    CHECK(scene.points_seeing(Eigen::AlignedBox3d{}).empty());  // an empty box
    scene.points_seeing_into(Eigen::AlignedBox3d{}, reused);
    CHECK(reused.empty());
    // A box reaching behind the camera, or not finite: every point.
    const Eigen::Vector3d eye = s.cam.T_world_camera.translation();
    CHECK(scene.points_seeing(Eigen::AlignedBox3d(eye - Eigen::Vector3d::Constant(0.1), eye + Eigen::Vector3d::Constant(0.1))) ==
          xyz);
    const double inf = std::numeric_limits<double>::infinity();
    CHECK(scene.points_seeing(Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-inf), Eigen::Vector3d::Constant(inf))) == xyz);
    scene.points_seeing_into(Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-inf), Eigen::Vector3d::Constant(inf)), reused);
    CHECK(reused == xyz);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    CHECK(scene.points_seeing(Eigen::AlignedBox3d(Eigen::Vector3d(nan, 0.0, 0.0), Eigen::Vector3d(0.1, 0.1, nan))) == xyz);
  }
}

TEST_CASE("scene_cloud: recreate gives what create gives, reusing the storage; on an error it is left empty") {
  const auto a = sim::render(sim::scene_config::tabletop(160, 120, 5));
  const auto b = sim::render(sim::scene_config::tabletop(160, 120, 8));
  const auto small = sim::render(sim::scene_config::tabletop(64, 48, 2));
  const auto same = [](const scene_cloud& x, const scene_cloud& y) {
    if (x.size() != y.size() || x.width() != y.width() || x.height() != y.height() || x.stride() != y.stride()) return false;
    for (std::size_t i = 0; i < x.size(); ++i)
      if (x.points().xyz[i] != y.points().xyz[i] || x.points().pixel_index[i] != y.points().pixel_index[i]) return false;
    // The row offsets, through a view that reads them: every stored point of every row.
    return x.strided(x.stride()).size() == y.strided(y.stride()).size() &&
           x.points_seeing(Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-10), Eigen::Vector3d::Constant(10))).size() ==
               y.points_seeing(Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-10), Eigen::Vector3d::Constant(10))).size();
  };
  scene_cloud kept;
  CHECK(kept.storage_bytes() == 0);
  for (int stride : {1, 2, 3}) {
    CAPTURE(stride);
    for (const auto* s : {&a, &b, &small, &a}) {
      REQUIRE(kept.recreate(s->depth_view_m(), s->cam, {}, stride).has_value());
      const auto fresh = scene_cloud::create(s->depth_view_m(), s->cam, {}, stride);
      REQUIRE(fresh.has_value());
      CHECK(same(kept, *fresh));
      REQUIRE(kept.recreate(s->depth_view_mm(), s->cam, {}, stride).has_value());
      CHECK(same(kept, *scene_cloud::create(s->depth_view_mm(), s->cam, {}, stride)));
    }
  }
  // The storage of the largest frame is kept and reused: no allocation once it has been seen.
  const std::size_t bytes = kept.storage_bytes();
  CHECK(bytes >= 160u * 120u * 16u);
  const Eigen::Vector3f* storage = kept.points().xyz.data();
  REQUIRE(kept.recreate(b.depth_view_m(), b.cam).has_value());
  CHECK(kept.points().xyz.data() == storage);
  CHECK(kept.storage_bytes() == bytes);
  SUBCASE("a bad stride or range, and a camera of another size, leave it empty") {
    CHECK(kept.recreate(a.depth_view_m(), a.cam, {}, 0).error().code == core_errc::invalid_argument);
    CHECK(kept.empty());
    CHECK(kept.width() == 0);
    REQUIRE(kept.recreate(a.depth_view_m(), a.cam).has_value());
    CHECK(kept.recreate(a.depth_view_m(), a.cam, scene_depth_range{1.0f, 0.5f}).error().code == core_errc::invalid_argument);
    CHECK(kept.empty());
    REQUIRE(kept.recreate(a.depth_view_m(), a.cam).has_value());
    camera cam = a.cam;
    cam.intrinsics.width = 32;
    CHECK(kept.recreate(a.depth_view_m(), cam).error().code == core_errc::shape_mismatch);
    CHECK(kept.empty());
    CHECK(kept.height() == 0);
    CHECK(kept.strided(2).empty());
    // And it is usable again after.
    REQUIRE(kept.recreate(a.depth_view_m(), a.cam).has_value());
    CHECK(same(kept, *scene_cloud::create(a.depth_view_m(), a.cam)));
  }
}
