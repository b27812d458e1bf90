// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief A parametric parallel-jaw gripper: two finger boxes, a palm box and an optional
/// approach corridor, all in the canonical grasp frame (z approach, x closing, y = z × x,
/// origin at the TCP between the fingertips; see `gvla/grasp/grasp.hpp`).
///
/// Geometry for an opening `w` (all lengths metres; `wf` finger width along x, `L` finger
/// length along z, `hf` finger height along y, `P` palm thickness, `C` corridor length):
///
/// ```
///            x (closing) ->
///   z = 0      |<-wf->|<------ w ------>|<-wf->|      fingertips (TCP at the middle)
///              |finger|    (between)    |finger|
///   z = -L     +------+-----------------+------+
///              |            palm               |      -L-P < z <= -L
///   z = -L-P   +-------------------------------+
///              |          corridor             |      -L-P-C < z <= -L-P (optional)
///   z = -L-P-C +-------------------------------+
/// ```
///
/// **Inside / outside rules.** A world point `p` (float) is taken to the grasp frame in
/// double, `q = R_world_grasp^T * (p - tcp_world)`, and tested with these inequalities (the
/// code is `detail::gripper_limits::classify` / `between_fingers`; `hp`, `hc` are the palm
/// and corridor heights along y):
///
/// | part | y (height) | z (approach) | x (closing) |
/// |---|---|---|---|
/// | finger (either) | `\|q_y\| < hf/2` | `-L < q_z < 0` | `w/2 < \|q_x\| < w/2 + wf` |
/// | palm | `\|q_y\| < hp/2` | `-L-P < q_z <= -L` | `\|q_x\| < w/2 + wf` |
/// | corridor (`C > 0`) | `\|q_y\| < hc/2` | `-L-P-C < q_z <= -L-P` | `\|q_x\| < w/2 + wf` |
/// | between the fingers | `\|q_y\| < hf/2` | `-L < q_z < 0` | `\|q_x\| < w/2` |
///
/// So a finger is open on every face; the palm is closed on its face towards the fingers
/// (`q_z = -L` is palm) and open elsewhere; the corridor is closed on its face towards the
/// palm (`q_z = -L-P` is corridor) and open elsewhere. The z ranges do not overlap, so the
/// four regions are disjoint and a point is in at most one part. A point on a finger's
/// inner face (`|q_x| = w/2`) is neither in the finger nor between the fingers; a point at
/// the fingertips' plane (`q_z = 0`) is in nothing. "Between the fingers" is the closing
/// region of the empty-grasp rule (object points there make a grasp non-empty), not a
/// collision part.
///
/// The same rules in the GraspNet frame (x approach, y closing, z height, depth `d` from
/// the TCP to the fingertips, see grasp.hpp) read with `q_z -> q_x - d`, `q_x -> q_y`,
/// `q_y -> q_z`: e.g. a finger is `|q_z| < hf/2`, `d - L < q_x < d`, `w/2 < |q_y| < w/2 + wf`.
///
/// Defaults: the Franka Panda hand's maximum opening (0.08 m) and TCP offset (0.1034 m from
/// the hand base); fingers 0.01 (width) x 0.06 (length) x 0.02 (height), palm 0.01 thick,
/// corridor 0.03 long (the GraspNet gripper model's sizes). Every dimension is a plain
/// public member.

#include "gvla/grasp/grasp.hpp"

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>

namespace gvla {

/// @brief The parts of the gripper model.
enum class gripper_part : std::uint8_t {
  none,       ///< not in the gripper
  finger,     ///< either finger
  palm,       ///< the palm behind the fingers
  corridor,   ///< the optional approach corridor behind the palm (the hand body / wrist)
};

[[nodiscard]] constexpr std::string_view to_string(gripper_part p) noexcept {
  switch (p) {
    case gripper_part::none: return "none";
    case gripper_part::finger: return "finger";
    case gripper_part::palm: return "palm";
    case gripper_part::corridor: return "corridor";
  }
  return "none";
}

/// @brief One box of the gripper model in the grasp frame, for building the same model
/// elsewhere (e.g. as FCL boxes).
struct gripper_box {
  gripper_part part{gripper_part::none};
  int side{0};  ///< fingers: -1 on the -x side, +1 on the +x side; 0 otherwise
  Eigen::Vector3d centre_grasp{Eigen::Vector3d::Zero()};        ///< box centre, grasp frame, metres
  Eigen::Matrix3d R_grasp_box{Eigen::Matrix3d::Identity()};     ///< box axes in the grasp frame (identity here)
  Eigen::Vector3d half_extents_m{Eigen::Vector3d::Zero()};      ///< half sizes along the box axes, metres
};

/// @brief Up to four boxes: finger -x, finger +x, palm, then the corridor when present.
struct gripper_boxes {
  std::array<gripper_box, 4> items{};
  std::size_t count{0};
  [[nodiscard]] const gripper_box* begin() const noexcept { return items.data(); }
  [[nodiscard]] const gripper_box* end() const noexcept { return items.data() + count; }
  [[nodiscard]] std::size_t size() const noexcept { return count; }
  [[nodiscard]] const gripper_box& operator[](std::size_t i) const noexcept { return items[i]; }
};

namespace detail {

/// @brief The gripper's region limits for one opening, precomputed once per candidate.
/// The single source of truth of the inside test (see the file doc).
struct gripper_limits {
  double half_w{0};      ///< w / 2
  double outer{0};       ///< w / 2 + wf
  double half_hf{0};     ///< finger height / 2
  double half_hp{0};     ///< palm height / 2
  double half_hc{0};     ///< corridor height / 2
  double z_finger{0};    ///< -L
  double z_palm{0};      ///< -(L + P)
  double z_corridor{0};  ///< -(L + P + C)
  bool corridor{false};

  /// @brief Which part holds `q` (grasp frame), by the convention of the file doc.
  [[nodiscard]] gripper_part classify(double x, double y, double z) const noexcept {
    const double ax = std::abs(x), ay = std::abs(y);
    if (z < 0.0 && z > z_finger) {
      return (ay < half_hf && ax > half_w && ax < outer) ? gripper_part::finger : gripper_part::none;
    }
    if (z <= z_finger && z > z_palm) return (ay < half_hp && ax < outer) ? gripper_part::palm : gripper_part::none;
    if (corridor && z <= z_palm && z > z_corridor)
      return (ay < half_hc && ax < outer) ? gripper_part::corridor : gripper_part::none;
    return gripper_part::none;
  }
  /// @brief True when `q` is between the fingers (the closing region).
  [[nodiscard]] bool between_fingers(double x, double y, double z) const noexcept {
    return z < 0.0 && z > z_finger && std::abs(y) < half_hf && std::abs(x) < half_w;
  }
};

}  // namespace detail

/// @brief A parametric parallel-jaw gripper (defaults: Franka Panda opening and TCP
/// offset, GraspNet finger and palm sizes). All lengths metres, grasp frame axes as
/// in the file doc. Plain data: thread-safe to share.
struct parallel_jaw_gripper {
  double max_opening_m{0.08};         ///< largest opening between the finger pads (Panda: 0.08)
  double finger_width_m{0.01};        ///< finger size along the closing axis x
  double finger_length_m{0.06};       ///< finger size along the approach axis z (from the tip back)
  double finger_height_m{0.02};       ///< finger size along y
  double palm_thickness_m{0.01};      ///< palm size along z, behind the fingers
  double palm_height_m{0.02};         ///< palm size along y (its x size spans both fingers)
  double corridor_length_m{0.03};     ///< approach corridor along z behind the palm; 0 disables it
  double corridor_height_m{0.02};     ///< corridor size along y (its x size spans both fingers)
  double tcp_from_hand_base_m{contact_graspnet_tcp_offset_m};  ///< hand base to TCP along z (Panda: 0.1034)

  /// @brief The Franka Panda hand with the defaults above.
  [[nodiscard]] static parallel_jaw_gripper panda() noexcept { return {}; }

  /// @brief `grasp_errc::invalid_gripper` unless every dimension is finite, the opening,
  /// finger sizes, palm sizes are > 0, the corridor length is >= 0 (and its height > 0
  /// when the length is > 0) and the TCP offset is >= 0.
  /// The message names the field ("parallel_jaw_gripper::finger_width_m must be ..., got -1").
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = grasp_errc::invalid_gripper;
    auto pos = [](double v) { return std::isfinite(v) && v > 0.0; };
    const std::pair<const char*, double> positive[] = {
        {"parallel_jaw_gripper::max_opening_m", max_opening_m},
        {"parallel_jaw_gripper::finger_width_m", finger_width_m},
        {"parallel_jaw_gripper::finger_length_m", finger_length_m},
        {"parallel_jaw_gripper::finger_height_m", finger_height_m},
        {"parallel_jaw_gripper::palm_thickness_m", palm_thickness_m},
        {"parallel_jaw_gripper::palm_height_m", palm_height_m}};
    for (const auto& [name, v] : positive)
      if (!pos(v)) return setting_error(code, name, "must be finite and > 0", v);
    if (!(std::isfinite(corridor_length_m) && corridor_length_m >= 0.0))
      return setting_error(code, "parallel_jaw_gripper::corridor_length_m", "must be finite and >= 0", corridor_length_m);
    if (corridor_length_m > 0.0 && !pos(corridor_height_m))
      return setting_error(code, "parallel_jaw_gripper::corridor_height_m",
                           "must be finite and > 0 when corridor_length_m > 0", corridor_height_m);
    if (!(std::isfinite(tcp_from_hand_base_m) && tcp_from_hand_base_m >= 0.0))
      return setting_error(code, "parallel_jaw_gripper::tcp_from_hand_base_m", "must be finite and >= 0",
                           tcp_from_hand_base_m);
    return {};
  }

  [[nodiscard]] bool has_corridor() const noexcept { return corridor_length_m > 0.0; }

  /// @brief Total length of the model along -z from the fingertips (fingers + palm + corridor).
  [[nodiscard]] double depth_extent_m() const noexcept {
    return finger_length_m + palm_thickness_m + corridor_length_m;
  }

  /// @brief The boxes of the model for an opening (grasp frame): finger -x, finger +x,
  /// palm, then the corridor when `has_corridor()`. Faces follow the file doc's convention
  /// (the boxes themselves are closed solids; only the point test distinguishes faces).
  /// @param width_m the opening, metres
  /// @pre `validate()` succeeded and `0 <= width_m <= max_opening_m` (the filter checks).
  [[nodiscard]] gripper_boxes boxes(double width_m) const noexcept {
    gripper_boxes b;
    const double hw = 0.5 * width_m, outer = hw + finger_width_m;
    const double L = finger_length_m, P = palm_thickness_m, C = corridor_length_m;
    for (int side : {-1, 1}) {
      gripper_box& f = b.items[b.count++];
      f.part = gripper_part::finger;
      f.side = side;
      f.centre_grasp = Eigen::Vector3d(side * (hw + 0.5 * finger_width_m), 0.0, -0.5 * L);
      f.half_extents_m = Eigen::Vector3d(0.5 * finger_width_m, 0.5 * finger_height_m, 0.5 * L);
    }
    gripper_box& p = b.items[b.count++];
    p.part = gripper_part::palm;
    p.centre_grasp = Eigen::Vector3d(0.0, 0.0, -L - 0.5 * P);
    p.half_extents_m = Eigen::Vector3d(outer, 0.5 * palm_height_m, 0.5 * P);
    if (has_corridor()) {
      gripper_box& c = b.items[b.count++];
      c.part = gripper_part::corridor;
      c.centre_grasp = Eigen::Vector3d(0.0, 0.0, -L - P - 0.5 * C);
      c.half_extents_m = Eigen::Vector3d(outer, 0.5 * corridor_height_m, 0.5 * C);
    }
    return b;
  }

  /// @brief The closing region between the fingers for an opening (grasp frame).
  [[nodiscard]] gripper_box closing_region(double width_m) const noexcept {
    gripper_box r;
    r.part = gripper_part::none;
    r.centre_grasp = Eigen::Vector3d(0.0, 0.0, -0.5 * finger_length_m);
    r.half_extents_m = Eigen::Vector3d(0.5 * width_m, 0.5 * finger_height_m, 0.5 * finger_length_m);
    return r;
  }

  /// @brief Which part holds the grasp-frame point `q_grasp` for an opening (the exact
  /// test of the file doc; the collision filter uses the same code).
  template <class D>
  [[nodiscard]] gripper_part part_at(const Eigen::MatrixBase<D>& q_grasp, double width_m) const noexcept {
    const Eigen::Vector3d q = q_grasp.template cast<double>();
    return limits(width_m).classify(q.x(), q.y(), q.z());
  }

  /// @brief True when `q_grasp` lies strictly between the finger pads (see the file doc).
  template <class D>
  [[nodiscard]] bool between_fingers(const Eigen::MatrixBase<D>& q_grasp, double width_m) const noexcept {
    const Eigen::Vector3d q = q_grasp.template cast<double>();
    return limits(width_m).between_fingers(q.x(), q.y(), q.z());
  }

  /// @brief The precomputed limits for an opening (internal, used by the filter).
  [[nodiscard]] detail::gripper_limits limits(double width_m) const noexcept {
    detail::gripper_limits l;
    l.half_w = 0.5 * width_m;
    l.outer = l.half_w + finger_width_m;
    l.half_hf = 0.5 * finger_height_m;
    l.half_hp = 0.5 * palm_height_m;
    l.half_hc = 0.5 * corridor_height_m;
    l.z_finger = -finger_length_m;
    l.z_palm = -(finger_length_m + palm_thickness_m);
    l.z_corridor = -(finger_length_m + palm_thickness_m + corridor_length_m);
    l.corridor = has_corridor();
    return l;
  }

  /// @brief The hand-base pose for a canonical candidate (world): the TCP moved back by
  /// `tcp_from_hand_base_m` along the approach.
  [[nodiscard]] Eigen::Isometry3d T_world_hand(const grasp_candidate& c) const {
    Eigen::Isometry3d T = c.T_world_grasp;
    T.translation() -= tcp_from_hand_base_m * c.approach_world();
    return T;
  }
};

}  // namespace gvla
