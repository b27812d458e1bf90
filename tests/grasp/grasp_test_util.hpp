// SPDX-License-Identifier: Apache-2.0
#pragma once
// Shared helpers of the grasp tests (scenes and candidates with fixed seeds).

#include "gvla/grasp/grasp.hpp"
#include "gvla/grasp/gripper.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <random>
#include <vector>

namespace gvla::test {

/// A gripper with dyadic dimensions, so that every face coordinate is exact in binary.
inline parallel_jaw_gripper dyadic_gripper() {
  parallel_jaw_gripper g;
  g.max_opening_m = 0.125;
  g.finger_width_m = 0.015625;
  g.finger_length_m = 0.0625;
  g.finger_height_m = 0.03125;
  g.palm_thickness_m = 0.0078125;
  g.palm_height_m = 0.03125;
  g.corridor_length_m = 0.03125;
  g.corridor_height_m = 0.03125;
  return g;
}

inline grasp_candidate make_candidate(const Eigen::Matrix3d& R, const Eigen::Vector3d& tcp, double width,
                                      double score = 0.5) {
  grasp_candidate c;
  c.T_world_grasp.linear() = R;
  c.T_world_grasp.translation() = tcp;
  c.width_m = width;
  c.score = score;
  return c;
}

inline Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

/// All valid pixels of a rendered scene back-projected to the world; `labels_out` gets each point's label.
inline std::vector<Eigen::Vector3f> world_cloud(const sim::scene& s, std::vector<std::uint8_t>* labels_out = nullptr) {
  std::vector<Eigen::Vector3f> out;
  for (int v = 0; v < s.depth.height(); ++v)
    for (int u = 0; u < s.depth.width(); ++u) {
      const float d = s.depth(u, v);
      if (!(d > 0.0f)) continue;
      const Eigen::Vector3d p_camera = s.cam.intrinsics.unproject({double(u), double(v)}, d);
      out.push_back((s.cam.T_world_camera * p_camera).cast<float>());
      if (labels_out) labels_out->push_back(s.labels(u, v));
    }
  return out;
}

/// Candidates around the target box of `scene_config::benchmark` (object 0): TCPs near its
/// surface, approach directions mostly from above and the sides, random widths.
inline std::vector<grasp_candidate> candidates_around_target(const sim::scene& s, std::size_t n, std::uint32_t seed) {
  std::mt19937 rng{seed};
  std::uniform_real_distribution<double> u(-1.0, 1.0), uw(0.0, 0.08);
  const Eigen::Vector3d c = s.object_centre(0);
  const Eigen::Vector3d half = s.config.objects[0].size / 2.0;
  std::vector<grasp_candidate> out;
  out.reserve(n);
  // One draw per statement: the order in which a call's arguments are evaluated is
  // unspecified (GCC goes right to left, Clang left to right), and the candidates must be
  // the same with every compiler. This is the order GCC took.
  while (out.size() < n) {
    const double lz = u(rng), ly = u(rng), lx = u(rng);
    const Eigen::Vector3d local(lx * (half.x() + 0.05), ly * (half.y() + 0.05), lz * (half.z() + 0.05));
    const Eigen::Vector3d tcp = c + s.T_world_object(0).linear() * local;
    const double az = u(rng), ay = u(rng), ax = u(rng);
    Eigen::Vector3d approach(ax, ay, -std::abs(az) - 0.2);
    approach.normalize();
    Eigen::Vector3d closing = approach.unitOrthogonal();
    const double a = u(rng) * 3.14159;
    closing = Eigen::AngleAxisd(a, approach) * closing;
    Eigen::Matrix3d R;
    R.col(0) = closing;
    R.col(1) = approach.cross(closing);
    R.col(2) = approach;
    const double score = 0.5 + 0.5 * u(rng);
    const double width = uw(rng);
    out.push_back(make_candidate(R, tcp, width, score));
  }
  return out;
}

}  // namespace gvla::test
