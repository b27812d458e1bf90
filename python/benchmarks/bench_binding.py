# SPDX-License-Identifier: Apache-2.0
"""Binding overhead: gvla.backproject from Python against the same C++ call (bench_binding.cpp,
built as target gvla_python_bench), on the same synthetic frames (checked against the NumPy
formula first), and next to that NumPy formula (the vectorised code a Python user would write
instead: a pixel grid, a validity mask, the pinhole products).

    cmake --build build --target gvla_python gvla_python_bench
    PYTHONPATH=build/python /usr/bin/python3 python/benchmarks/bench_binding.py build/python/gvla_python_bench
"""
import statistics
import subprocess
import sys
import time

import numpy as np

import gvla

try:  # Debian's python3-open3d, where installed
    import open3d as o3d
except ImportError:
    o3d = None


def synthetic_depth(w, h):
    ys, xs = np.mgrid[0:h, 0:w]
    z = (1.0 + ((7 * xs + 13 * ys) % 100).astype(np.float32) / np.float32(1000.0)).astype(np.float32)
    z[(xs + ys) % 17 == 0] = 0.0
    return z


def numpy_backproject(depth, fx, fy, cx, cy):
    h, w = depth.shape
    ys, xs = np.mgrid[0:h, 0:w]
    ok = depth > 0
    z = depth[ok]
    return np.stack([(xs[ok] - cx) * (1 / fx) * z, (ys[ok] - cy) * (1 / fy) * z, z], axis=1).astype(np.float32)


def open3d_call(depth, w, h, scale):
    """Open3D's back-projection as a user writes it: an Image, the intrinsics, the cloud, its points."""
    intr = o3d.camera.PinholeCameraIntrinsic(w, h, 525.0, 525.0, (w - 1) / 2, (h - 1) / 2)
    img = o3d.geometry.Image(depth)

    def call():
        pcd = o3d.geometry.PointCloud.create_from_depth_image(img, intr, depth_scale=scale, depth_trunc=1e9)
        return np.asarray(pcd.points)
    return call


def median_ns(f, reps):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter_ns()
        f()
        ts.append(time.perf_counter_ns() - t0)
    return statistics.median(ts)


ROUNDS = 5


def cases():
    """((size, dtype), call) for every frame, each checked against the NumPy formula."""
    out = []
    for w, h in [(256, 256), (640, 480), (1024, 768)]:
        cam = gvla.Camera(525.0, 525.0, (w - 1) / 2, (h - 1) / 2, w, h)
        d32 = synthetic_depth(w, h)
        d16 = np.round(d32 * 1000.0).astype(np.uint16)
        for dtype, d, kw in [("float32", d32, {}), ("uint16", d16, {"depth_scale": 1000.0})]:
            ref = numpy_backproject(d.astype(np.float32) / (1000.0 if kw else 1.0), 525.0, 525.0, (w - 1) / 2, (h - 1) / 2)
            np.testing.assert_allclose(gvla.backproject(d, cam, **kw), ref, rtol=1e-5, atol=1e-6)
            scale = 1000.0 if kw else 1.0
            o3 = None
            if o3d is not None:
                o3 = open3d_call(d, w, h, scale)
                np.testing.assert_allclose(o3(), ref, rtol=1e-5, atol=1e-6)
            out.append(((f"{w}x{h}", dtype), lambda d=d, cam=cam, kw=kw: gvla.backproject(d, cam, **kw),
                        lambda d=d, w=w, h=h, scale=scale: numpy_backproject(d.astype(np.float32) / np.float32(scale), 525.0,
                                                                              525.0, (w - 1) / 2, (h - 1) / 2), o3))
    return out


def main():
    # The machine is shared: each side is the smallest of ROUNDS medians, the rounds of the
    # C++ program interleaved with the Python ones.
    cpp = {}
    py = {}
    npy = {}
    o3 = {}
    for _ in range(ROUNDS):
        if len(sys.argv) > 1:
            for line in subprocess.run([sys.argv[1]], check=True, capture_output=True, text=True).stdout.splitlines():
                size, dtype, ns, _ = line.split()
                cpp[(size, dtype)] = min(float(ns), cpp.get((size, dtype), float("inf")))
        for key, f, g, h in cases():
            py[key] = min(median_ns(f, 300), py.get(key, float("inf")))
            npy[key] = min(median_ns(g, 30), npy.get(key, float("inf")))
            if h is not None:
                o3[key] = min(median_ns(h, 30), o3.get(key, float("inf")))
    print("| frame | dtype | C++ `backproject` | `gvla.backproject` | ratio | NumPy formula | NumPy / gvla "
          "| Open3D `create_from_depth_image` | Open3D / gvla |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (size, dtype), _, _, _ in cases():
        p, c, n, o = py[(size, dtype)], cpp.get((size, dtype)), npy[(size, dtype)], o3.get((size, dtype))
        cs, ratio = (f"{c / 1e3:.0f} µs", f"{p / c:.2f}×") if c else ("-", "-")
        os_, oratio = (f"{o / 1e3:,.0f} µs", f"{o / p:.1f}×") if o else ("-", "-")
        print(f"| {size.replace('x', '×')} | {dtype} | {cs} | {p / 1e3:.0f} µs | {ratio} | {n / 1e3:,.0f} µs | {n / p:.1f}× "
              f"| {os_} | {oratio} |")


if __name__ == "__main__":
    main()
