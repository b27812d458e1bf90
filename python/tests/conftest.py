# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: a deterministic synthetic depth frame and camera (no data files)."""
import numpy as np
import pytest

import gvla

W, H = 64, 48
FX, FY, CX, CY = 60.0, 62.0, 31.5, 23.5


def make_depth(seed=42):
    rng = np.random.default_rng(seed)
    d = (0.5 + 1.5 * rng.random((H, W))).astype(np.float32)
    d[rng.random((H, W)) < 0.1] = 0.0          # holes
    d[0, 0] = np.nan
    d[1, 1] = np.inf
    d[2, 2] = -1.0
    return d


def pose(yaw=0.3, t=(0.1, -0.2, 0.7)):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = t
    return T


@pytest.fixture
def depth():
    return make_depth()


@pytest.fixture
def cam():
    return gvla.Camera(FX, FY, CX, CY, W, H, pose())


def numpy_backproject(depth, fx, fy, cx, cy, T=None, keep=None, lo=0.0, hi=np.inf):
    """The back-projection by its formula: p = ((x - cx) / fx z, (y - cy) / fy z, z)."""
    h, w = depth.shape
    ys, xs = np.mgrid[0:h, 0:w]
    z = depth.astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(z) & (z > 0) & (z >= lo) & (z <= hi)
    if keep is not None:
        ok &= keep
    z, x, y = z[ok], xs[ok], ys[ok]
    p = np.stack([(x - cx) / fx * z, (y - cy) / fy * z, z], axis=1)
    if T is not None:
        p = p @ T[:3, :3].T + T[:3, 3]
    return p, (y * w + x).astype(np.uint32)
