// SPDX-License-Identifier: Apache-2.0
// The geometry kernels alone, no models: back-project a frame, sample points on a mask,
// lift them to 3D, crop the object out of the scene cloud and query a kd-tree, printing
// the numbers against the synthetic scene's exact truth.
#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/crop.hpp"
#include "gvla/geometry/kdtree.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/geometry/pixel_lookup.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <chrono>
#include <cstdio>

int main() {
  const gvla::sim::scene s = gvla::sim::render(gvla::sim::scene_config::tabletop(640, 480, 42));
  const auto depth = s.depth_view_mm();  // uint16 millimetres, depth scale 1000
  auto seconds = [t0 = std::chrono::steady_clock::now()]() mutable {
    const auto t = std::chrono::steady_clock::now();
    const double d = std::chrono::duration<double>(t - t0).count();
    t0 = t;
    return d * 1e3;
  };

  // 1. Back-project every valid pixel to a world-frame cloud.
  seconds();
  auto cloud = gvla::backproject(depth, s.cam, {.frame = gvla::cloud_frame::world});
  if (!cloud) return std::printf("backproject: %s\n", cloud.error().what().c_str()), 1;
  std::printf("back-projected %zu of %d pixels (%zu invalid) in %.2f ms\n", cloud->size(), 640 * 480, s.invalid_count,
              seconds());

  // 2. Sample 5 well-spread points on the green block's mask (instance label 1).
  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), 1};
  gvla::mask_sampling_options mopt;
  mopt.k = 5;
  auto px = gvla::sample_mask_points(depth, mask, s.cam.intrinsics, mopt);
  if (!px) return std::printf("sample: %s\n", px.error().what().c_str()), 1;
  std::vector<Eigen::Vector3f> points_world;
  for (const gvla::pixel& p : *px) {
    // 3. Lift each with the median depth of its 5x5 window (robust to holes and noise).
    auto p_camera = gvla::lookup_point(depth, s.cam.intrinsics, {double(p.x), double(p.y)});
    if (!p_camera) continue;
    const Eigen::Vector3d p_world = s.cam.T_world_camera * p_camera->cast<double>();
    points_world.push_back(p_world.cast<float>());
    std::printf("  pixel (%3d, %3d) -> world (%.4f, %.4f, %.4f) m, %.2f mm from the true block surface\n", p.x, p.y,
                p_world.x(), p_world.y(), p_world.z(), 1e3 * s.distance_to_object(0, p_world));
  }

  // 4. Crop the scene cloud to the points' range (2 cm margin).
  auto range = gvla::object_range(points_world, 0.02f);
  if (!range) return std::printf("range: %s\n", range.error().what().c_str()), 1;
  seconds();
  const gvla::point_cloud object = gvla::crop(*cloud, *range);
  std::printf("crop: %zu of %zu points inside [%.3f %.3f %.3f] - [%.3f %.3f %.3f] in %.2f ms\n", object.size(),
              cloud->size(), range->min().x(), range->min().y(), range->min().z(), range->max().x(), range->max().y(),
              range->max().z(), seconds());

  // 5. A kd-tree over the scene: neighbours of the block's true top centre.
  const gvla::kdtree tree(*cloud);
  std::printf("kd-tree over %zu points built in %.2f ms\n", tree.size(), seconds());
  const Eigen::Vector3f top(float(s.config.objects[0].xy.x()), float(s.config.objects[0].xy.y()),
                            float(s.config.objects[0].size.z()));
  std::vector<gvla::neighbor> hits;
  tree.radius(top, 0.01f, hits);
  const auto nn = tree.knn(top, 4);
  std::printf("within 1 cm of the block's top centre: %zu points; 4 nearest at", hits.size());
  for (const auto& n : nn) std::printf(" %.2f", 1e3 * n.distance);
  std::printf(" mm (%.3f ms)\n", seconds());
  return 0;
}
