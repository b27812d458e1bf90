// SPDX-License-Identifier: Apache-2.0
// Headers every test file parses; precompiled once for all test executables
// (tests/CMakeLists.txt) to keep the suite's build time down on small CI machines.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <doctest/doctest.h>
#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

// The library itself (core target): most test files include a large part of it.
#include "gvla/gvla.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>
