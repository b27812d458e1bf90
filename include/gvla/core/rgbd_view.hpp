// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `rgbd_view`: a view of one registered RGB-D capture with its calibrated camera (non-owning).

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"

#include <string>

namespace gvla {

/// @brief A registered RGB-D frame. Does not own its pixels (see `image_view`).
///
/// `rgb` may be empty (depth-only frames); when present it must have the depth's size.
/// `depth` must have the size of `cam.intrinsics`.
template <class DepthT>
struct rgbd_view {
  image_view<rgb8> rgb{};
  depth_view<DepthT> depth{};
  camera cam{};

  /// @brief `core_errc::shape_mismatch` when the sizes disagree, `empty_input` when the depth is empty.
  [[nodiscard]] result<void> validate() const {
    if (depth.pixels().empty()) return make_error(core_errc::empty_input, "frame has no depth");
    if (depth.width() != cam.intrinsics.width || depth.height() != cam.intrinsics.height)
      return make_error(core_errc::shape_mismatch,
                        "depth is " + std::to_string(depth.width()) + "x" + std::to_string(depth.height()) +
                            " but the intrinsics say " + std::to_string(cam.intrinsics.width) + "x" +
                            std::to_string(cam.intrinsics.height));
    if (!rgb.empty()) {
      if (auto ok = check_same_shape(rgb, depth, "rgb and depth"); !ok) return ok;
    }
    return {};
  }
};

}  // namespace gvla
