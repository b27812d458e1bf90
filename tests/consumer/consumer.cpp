// SPDX-License-Identifier: Apache-2.0
// A consumer of the installed / add_subdirectory'd package.
#ifdef GVLA_CONSUMER_CORE_ONLY
// add_subdirectory: the targets and include paths are what is checked; the umbrella's
// self-containedness is the find_package consumer's check (it compiles gvla.hpp).
#include <gvla/core/camera.hpp>
#include <gvla/core/workspace.hpp>
#else
#include <gvla/gvla.hpp>  // every core header must be installed and self-contained
#endif

#include <cstdio>

int main() {
  auto K = gvla::pinhole::create(500.0, 500.0, 319.5, 239.5, 640, 480);
  auto ws = gvla::workspace::create({0, 0, 0}, {1, 1, 1});
  if (!K || !ws) return 1;
  const auto uv = K->project({0.0, 0.0, 1.0});
  std::printf("consumer ok: principal point %.1f %.1f\n", uv->x(), uv->y());
  return (uv && uv->x() == 319.5) ? 0 : 1;
}
