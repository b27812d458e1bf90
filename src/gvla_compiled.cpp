// SPDX-License-Identifier: Apache-2.0
// gvla::compiled: gvla's non-template functions, compiled once (see gvla/core/config.hpp).
// Built with GVLA_SEPARATE_COMPILATION (from the target) and GVLA_BUILDING_LIBRARY (here),
// so the headers below carry their bodies and define each function exactly once.
#define GVLA_BUILDING_LIBRARY
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/sim/synthetic_scene.hpp"
