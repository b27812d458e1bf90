// SPDX-License-Identifier: Apache-2.0
// C1 (c): a file that includes only the geometry headers.
#include <gvla/geometry/backproject.hpp>
#include <gvla/geometry/crop.hpp>
#include <gvla/geometry/fps.hpp>
#include <gvla/geometry/kdtree.hpp>
#include <gvla/geometry/mask_sampling.hpp>
#include <gvla/geometry/pixel_lookup.hpp>
#include <gvla/geometry/scene_cloud.hpp>

int main() { return 0; }
