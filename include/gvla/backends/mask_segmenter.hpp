// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `given_mask_segmenter`: a `segmenter` that answers with masks the caller already
/// has — a dataset's instance labels, a SAM run done elsewhere, a mask drawn by hand — so
/// that the rest of the pipeline (lift, plan, grasp) runs on the user's own segmentation.
///
/// It ignores the instruction: the masks, labels and roles are the caller's. Each mask must
/// have the frame's size (the perceive stage checks it: `core_errc::shape_mismatch`).
/// Thread-safety: `segment` is const and reads only; concurrent calls are safe.

#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/object_mask.hpp"

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief A segmenter over given masks (see the file doc).
struct given_mask_segmenter {
  std::vector<object_mask> masks;

  /// @brief Adds the pixels of `labels` equal to `value` as one object.
  /// @return `perception_errc::empty_mask` when no pixel has that label.
  template <class L>
  [[nodiscard]] result<void> add_label(image_view<L> labels, L value, std::string name, object_role role) {
    object_mask m;
    m.label = std::move(name);
    m.role = role;
    m.score = 1.0;
    m.mask = image<std::uint8_t>(labels.width(), labels.height(), 0);
    std::size_t n = 0;
    for (int y = 0; y < labels.height(); ++y)
      for (int x = 0; x < labels.width(); ++x)
        if (labels(x, y) == value) {
          m.mask(x, y) = 255;
          ++n;
        }
    if (n == 0)
      return make_error(perception_errc::empty_mask, "no pixel of the mask has the label " + std::to_string(value));
    masks.push_back(std::move(m));
    return {};
  }

  /// @return the masks, or `perception_errc::no_segments` when there is none.
  [[nodiscard]] result<std::vector<object_mask>> segment(image_view<rgb8>, std::string_view) const {
    if (masks.empty()) return make_error(perception_errc::no_segments, "no mask was given");
    return masks;
  }
};

static_assert(segmenter<given_mask_segmenter>, "given_mask_segmenter must model gvla::segmenter");

}  // namespace gvla
