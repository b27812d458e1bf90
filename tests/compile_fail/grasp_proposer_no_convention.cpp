// SPDX-License-Identifier: Apache-2.0
// A proposer that does not declare its convention is rejected by the concept.
// expect: grasp_proposer
#include "gvla/grasp/concepts.hpp"

#include <vector>

struct undeclared {
  gvla::result<std::vector<gvla::grasp_candidate>> propose(const gvla::grasp_query&) const { return {}; }
};

template <gvla::grasp_proposer P>
void use(const P&) {}

int main() { use(undeclared{}); }
