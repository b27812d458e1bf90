// SPDX-License-Identifier: Apache-2.0
#pragma once
// Shared helpers of the planning tests: short path-step constructors.

#include "gvla/planning/path.hpp"

namespace gvla::test {

inline path_step P(double x, double y, double z) { return path_step::point({x, y, z}); }
inline path_step A(gripper_action a) { return path_step::act(a); }

}  // namespace gvla::test
