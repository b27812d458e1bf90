// SPDX-License-Identifier: Apache-2.0
// A mask predictor answering object masks instead of scored masks: the diagnostic names predict(...).
// expect: Predictor must model gvla::mask_predictor: predict\(const mask_frame&, const mask_prompt&\)
#include "gvla/backends/fixed_locator.hpp"
#include "gvla/perception/locate_stage.hpp"

#include <vector>

struct sam_like {
  gvla::result<std::vector<gvla::object_mask>> predict(const gvla::mask_frame&, const gvla::mask_prompt&) const {
    return {};
  }
};

int main() {
  gvla::point_front_end<gvla::fixed_locator, sam_like> fe;
  return fe.locator.answer.objects.empty() ? 0 : 1;
}
