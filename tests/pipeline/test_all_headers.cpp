// SPDX-License-Identifier: Apache-2.0
// Every header of every target in one translation unit: two headers that define the same
// name differently (an ODR trap across areas) fail to compile here.
#include "gvla/gvla.hpp"

#include "gvla/io/camera_json.hpp"
#include "gvla/io/depth_file.hpp"
#include "gvla/io/file.hpp"
#include "gvla/io/frame.hpp"
#include "gvla/io/grasp_files.hpp"
#include "gvla/io/ply.hpp"
#include "gvla/io/png.hpp"
#include "gvla/collision/grasp_obstacles.hpp"
#include "gvla/collision/obstacles.hpp"
#include "gvla/collision/obstacles_json.hpp"
#include "gvla/collision/swept.hpp"
#include "gvla/backends/http_llm.hpp"
#include "gvla/backends/http_vision.hpp"

#include <doctest/doctest.h>

TEST_CASE("all headers compile together") { CHECK(gvla::max_image_side == 32768); }
