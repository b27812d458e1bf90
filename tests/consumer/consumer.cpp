// SPDX-License-Identifier: Apache-2.0
// A consumer of the installed / add_subdirectory'd package.
#include <gvla/gvla.hpp>  // every core header must be installed and self-contained

#include <cstdio>

int main() {
  auto K = gvla::pinhole::create(500.0, 500.0, 319.5, 239.5, 640, 480);
  auto ws = gvla::workspace::create({0, 0, 0}, {1, 1, 1});
  if (!K || !ws) return 1;
  const auto uv = K->project({0.0, 0.0, 1.0});
  std::printf("consumer ok: principal point %.1f %.1f\n", uv->x(), uv->y());
  return (uv && uv->x() == 319.5) ? 0 : 1;
}
