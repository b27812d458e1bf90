// SPDX-License-Identifier: Apache-2.0
// A proposer that returns something other than grasp candidates is rejected.
// expect: (return-type-requirement|grasp_proposer)
#include "gvla/grasp/concepts.hpp"

#include <vector>

struct returns_points {
  static constexpr gvla::grasp_convention convention = gvla::grasp_convention::canonical;
  gvla::result<std::vector<Eigen::Vector3d>> propose(const gvla::grasp_query&) const { return {}; }
};

template <gvla::grasp_proposer P>
void use(const P&) {}

int main() { use(returns_points{}); }
