// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief The C++ side of the binding-overhead measurement (bench_binding.py): the owning
/// `backproject(depth, cam)` (W1o) on the same synthetic frames the script makes, compiled
/// with the Python module's flags. Prints "<width>x<height> <dtype> <median ns>" per case.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/geometry/backproject.hpp"

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <vector>

namespace {

/// @brief z = 1 + ((7x + 13y) mod 100) / 1000 metres, 0 (a hole) where (x + y) % 17 == 0.
float synthetic_depth(int x, int y) {
  if ((x + y) % 17 == 0) return 0.0f;
  return 1.0f + static_cast<float>((7 * x + 13 * y) % 100) / 1000.0f;
}

template <class T, class Make>
void run(int W, int H, const char* name, float scale, Make make) {
  std::vector<T> px(static_cast<std::size_t>(W) * static_cast<std::size_t>(H));
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) px[static_cast<std::size_t>(y) * static_cast<std::size_t>(W) + static_cast<std::size_t>(x)] = make(x, y);
  const gvla::depth_view<T> depth(gvla::image_view<T>(px.data(), W, H), scale);
  gvla::camera cam;
  cam.intrinsics = gvla::pinhole::create(525.0, 525.0, (W - 1) / 2.0, (H - 1) / 2.0, W, H).value();
  std::vector<double> ns;
  std::size_t sink = 0;
  for (int rep = 0; rep < 300; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    auto pc = gvla::backproject(depth, cam);
    const auto t1 = std::chrono::steady_clock::now();
    sink += pc->size();
    ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
  }
  std::nth_element(ns.begin(), ns.begin() + static_cast<std::ptrdiff_t>(ns.size() / 2), ns.end());
  std::printf("%dx%d %s %.0f %zu\n", W, H, name, ns[ns.size() / 2], sink / 300);
}

}  // namespace

int main() {
  for (const auto& [W, H] : {std::pair{256, 256}, std::pair{640, 480}, std::pair{1024, 768}}) {
    run<float>(W, H, "float32", 1.0f, synthetic_depth);
    run<std::uint16_t>(W, H, "uint16", 1000.0f, [](int x, int y) {
      return static_cast<std::uint16_t>(synthetic_depth(x, y) * 1000.0f + 0.5f);
    });
  }
}
