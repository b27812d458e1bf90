// SPDX-License-Identifier: Apache-2.0
#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <cmath>

using namespace gvla;

TEST_CASE("synthetic scene: exact invalid fraction, depth range, deterministic") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(160, 120, 7));
  const std::size_t total = 160u * 120u;
  CHECK(s.invalid_count == static_cast<std::size_t>(std::llround(0.05 * total)));
  std::size_t zeros = 0;
  float lo = 1e9f, hi = 0.0f;
  for (std::size_t i = 0; i < total; ++i) {
    const float d = s.depth.storage()[i];
    if (d == 0.0f) {
      ++zeros;
      CHECK(s.depth_mm.storage()[i] == 0);
    } else if (s.labels.storage()[i] == 0) {
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  }
  CHECK(zeros == s.invalid_count);
  CHECK(lo > 0.75f);
  CHECK(hi < 1.30f);
  const sim::scene t = sim::render(sim::scene_config::benchmark(160, 120, 7));
  CHECK(t.depth.storage() == s.depth.storage());
  CHECK(t.rgb.storage() == s.rgb.storage());
}

TEST_CASE("synthetic scene: true depth lies on the labelled surface") {
  const sim::scene s = sim::render(sim::scene_config::tabletop(128, 96));
  const auto& K = s.cam.intrinsics;
  std::size_t checked = 0;
  for (int v = 0; v < K.height; v += 3)
    for (int u = 0; u < K.width; u += 3) {
      const float z = s.depth_true(u, v);
      REQUIRE(std::isfinite(z));
      const Eigen::Vector3d p_world = s.cam.T_world_camera * K.unproject({double(u), double(v)}, z);
      const int label = s.labels(u, v);
      const double d = label == 0 ? std::abs(p_world.z()) : s.distance_to_object(std::size_t(label - 1), p_world);
      CHECK(d < 1e-6);
      ++checked;
    }
  CHECK(checked > 1000);
  // Every object is visible.
  for (std::size_t i = 0; i < s.config.objects.size(); ++i) {
    std::size_t n = 0;
    for (auto l : s.labels.storage()) n += (l == i + 1);
    CHECK_MESSAGE(n > 20, s.config.objects[i].label);
  }
}

TEST_CASE("synthetic scene: noise is about sigma") {
  const sim::scene s = sim::render(sim::scene_config::benchmark(200, 150, 3));
  double sum2 = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < s.depth.storage().size(); ++i) {
    const float d = s.depth.storage()[i];
    if (d > 0) {
      const double e = d - s.depth_true.storage()[i];
      sum2 += e * e;
      ++n;
    }
  }
  const double rms = std::sqrt(sum2 / double(n));
  CHECK(rms == doctest::Approx(0.001).epsilon(0.05));
}
