# SPDX-License-Identifier: Apache-2.0
"""The geometry kernels against NumPy oracles."""
import numpy as np
import pytest

import gvla
from conftest import CX, CY, FX, FY, H, W, make_depth, numpy_backproject, pose


def test_camera_properties(cam):
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (FX, FY, CX, CY, W, H)
    np.testing.assert_allclose(cam.K, [[FX, 0, CX], [0, FY, CY], [0, 0, 1]])
    np.testing.assert_allclose(cam.T_world_camera, pose())
    np.testing.assert_allclose(gvla.Camera(FX, FY, CX, CY, W, H).T_world_camera, np.eye(4))


def test_backproject_float_camera_frame(depth, cam):
    pts, pix = gvla.backproject(depth, cam, return_pixels=True)
    ref, ref_pix = numpy_backproject(depth, FX, FY, CX, CY)
    assert pts.dtype == np.float32 and pts.shape == ref.shape and pts.flags.c_contiguous
    np.testing.assert_array_equal(pix, ref_pix)
    np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-6)


def test_backproject_world_frame(depth, cam):
    pts = gvla.backproject(depth, cam, frame="world")
    ref, _ = numpy_backproject(depth, FX, FY, CX, CY, T=pose())
    np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-5)


def test_backproject_uint16_with_scale(cam):
    rng = np.random.default_rng(1)
    d16 = rng.integers(0, 3000, size=(H, W), dtype=np.uint16)
    d16[rng.random((H, W)) < 0.2] = 0
    pts = gvla.backproject(d16, cam, depth_scale=1000.0)
    ref, _ = numpy_backproject(d16.astype(np.float64) / 1000.0, FX, FY, CX, CY)
    np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-6)


def test_backproject_depth_range_stride_roi(depth, cam):
    pts = gvla.backproject(depth, cam, min_depth=0.8, max_depth=1.5)
    ref, _ = numpy_backproject(depth, FX, FY, CX, CY, lo=0.8, hi=1.5)
    np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-6)
    keep = np.zeros((H, W), bool)
    keep[10:30:3, 5:40:3] = True
    pts = gvla.backproject(depth, cam, roi=(5, 10, 35, 20), stride=3)
    ref, _ = numpy_backproject(depth, FX, FY, CX, CY, keep=keep)
    np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-6)


def test_backproject_mask_and_labels(depth, cam):
    rng = np.random.default_rng(7)
    mask = rng.random((H, W)) < 0.3
    pts = gvla.backproject(depth, cam, mask=mask)
    ref, _ = numpy_backproject(depth, FX, FY, CX, CY, keep=mask)
    np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(gvla.backproject(depth, cam, mask=mask.astype(np.uint8) * 255), ref, rtol=1e-5, atol=1e-6)
    labels = rng.integers(0, 4, size=(H, W)).astype(np.uint16)
    for dtype in (np.uint8, np.uint16):
        pts = gvla.backproject(depth, cam, labels=labels.astype(dtype), label=2, frame="world")
        ref, _ = numpy_backproject(depth, FX, FY, CX, CY, T=pose(), keep=labels == 2)
        np.testing.assert_allclose(pts, ref, rtol=1e-5, atol=1e-5)


def test_backproject_organized(depth, cam):
    org = gvla.backproject(depth, cam, organized=True)
    assert org.shape == (H, W, 3) and org.dtype == np.float32
    ref, pix = numpy_backproject(depth, FX, FY, CX, CY)
    flat = org.reshape(-1, 3)
    np.testing.assert_allclose(flat[pix], ref, rtol=1e-5, atol=1e-6)
    invalid = np.ones(H * W, bool)
    invalid[pix] = False
    assert np.isnan(flat[invalid]).all()


def test_backproject_reads_strided_rows_in_place(depth, cam):
    big = np.zeros((H, W + 16), np.float32)
    big[:, :W] = depth
    view = big[:, :W]            # row stride larger than a row: accepted without a copy
    assert not view.flags.c_contiguous
    np.testing.assert_array_equal(gvla.backproject(view, cam), gvla.backproject(depth, cam))


def test_backproject_empty_result(cam):
    pts = gvla.backproject(np.zeros((H, W), np.float32), cam)
    assert pts.shape == (0, 3) and pts.dtype == np.float32


def median_lookup(depth, u, v, r):
    x, y = int(np.floor(u + 0.5)), int(np.floor(v + 0.5))
    win = depth[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1].astype(np.float64).ravel()
    with np.errstate(invalid="ignore"):
        win = win[np.isfinite(win) & (win > 0)]
    z = np.median(win)
    return np.array([(u - CX) / FX * z, (v - CY) / FY * z, z])


def test_lookup_points_median_oracle(depth, cam):
    rng = np.random.default_rng(3)
    uv = np.column_stack([rng.uniform(3, W - 4, 50), rng.uniform(3, H - 4, 50)])
    for r in (1, 2, 3):
        pts, status = gvla.lookup_points(depth, cam, uv, radius=r, min_valid=1)
        assert pts.shape == (50, 3) and status.dtype == np.uint8
        for i in range(50):
            if status[i] == 0:
                np.testing.assert_allclose(pts[i], median_lookup(depth, *uv[i], r), rtol=1e-5, atol=1e-6)
    p = gvla.lookup_point(depth, cam, uv[0, 0], uv[0, 1], min_valid=1)
    np.testing.assert_allclose(p, median_lookup(depth, *uv[0], 2), rtol=1e-5)


def test_lookup_points_status_codes(cam):
    d = np.zeros((H, W), np.float32)
    d[20:30, 20:30] = 1.0
    uv = np.array([[25.0, 25.0], [-10.0, 5.0], [5.0, 5.0], [np.nan, 3.0]])
    pts, status = gvla.lookup_points(d, cam, uv)
    assert list(status) == [0, 6, 4, 6]        # ok, out_of_range, no_valid_depth, out_of_range
    assert np.isnan(pts[1:]).all()
    with pytest.raises(gvla.CoreError) as e:
        gvla.lookup_point(d, cam, 5.0, 5.0)
    assert e.value.code_name == "no_valid_depth"


def test_sample_mask_points(depth, cam):
    mask = np.zeros((H, W), np.uint8)
    mask[10:30, 20:44] = 1
    px = gvla.sample_mask_points(depth, mask, cam, 5)
    assert px.shape == (5, 2) and px.dtype == np.int32
    assert len({tuple(p) for p in px}) == 5
    for x, y in px:
        assert mask[y, x] and np.isfinite(depth[y, x]) and depth[y, x] > 0
    labels = mask.astype(np.uint16) * 7
    np.testing.assert_array_equal(gvla.sample_mask_points(depth, None, cam, 5, labels=labels, label=7), px)
    with pytest.raises(gvla.CoreError) as e:
        gvla.sample_mask_points(depth, np.zeros((H, W), np.uint8), cam, 3)
    assert e.value.code_name == "empty_input"
    with pytest.raises(gvla.CoreError) as e:
        gvla.sample_mask_points(depth, mask, cam, 0)
    assert e.value.code_name == "invalid_settings"


def cloud(n=500, seed=5):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 3)).astype(np.float32)


def test_crop_aabb_matches_numpy_mask():
    p = cloud(3000)
    p[7] = np.nan
    lo, hi = np.array([-0.3, -0.5, 0.0]), np.array([0.4, 0.2, 0.9])
    idx = gvla.crop_aabb(p, lo, hi)
    with np.errstate(invalid="ignore"):
        ref = np.flatnonzero(np.all((p >= lo.astype(np.float32)) & (p <= hi.astype(np.float32)), axis=1))
    np.testing.assert_array_equal(idx, ref)
    assert gvla.crop_aabb(np.zeros((0, 3), np.float32), lo, hi).shape == (0,)


def test_fps_properties():
    p = cloud(400)
    idx = gvla.farthest_point_sampling(p, 20, start=3)
    assert idx.dtype == np.uint32 and len(idx) == 20 and idx[0] == 3 and len(set(idx.tolist())) == 20
    # each pick is the farthest point from the picks before it (numpy brute force)
    pd = p.astype(np.float64)
    d = np.linalg.norm(pd - pd[idx[0]], axis=1)
    for k in range(1, 20):
        assert d[idx[k]] == pytest.approx(d.max(), rel=1e-6)
        d = np.minimum(d, np.linalg.norm(pd - pd[idx[k]], axis=1))
    assert len(gvla.farthest_point_sampling(p, 0)) == 0
    with pytest.raises(gvla.CoreError) as e:
        gvla.farthest_point_sampling(p, 401)
    assert e.value.code_name == "too_few_points"
    with pytest.raises(gvla.CoreError) as e:
        gvla.farthest_point_sampling(p, 2, start=400)
    assert e.value.code_name == "out_of_range"
    p[11] = np.nan
    with pytest.raises(gvla.CoreError) as e:
        gvla.farthest_point_sampling(p, 2)
    assert e.value.code_name == "invalid_argument" and e.value.index == 11


def test_kdtree_vs_brute_force():
    p = cloud(800)
    p[5] = np.nan
    tree = gvla.KDTree(p)
    assert tree.size == 799 and tree.skipped == 1 and len(tree) == 799
    rng = np.random.default_rng(9)
    finite = np.isfinite(p).all(axis=1)
    for q in rng.uniform(-1, 1, (20, 3)).astype(np.float32):
        d = np.linalg.norm(p.astype(np.float64) - q, axis=1)
        d[~finite] = np.inf
        order = np.lexsort((np.arange(len(p)), d))
        idx, dist = tree.knn(q, 7)
        np.testing.assert_array_equal(idx, order[:7])
        np.testing.assert_allclose(dist, d[order[:7]], rtol=1e-5)
        idx, dist = tree.radius(q, 0.3)
        got = set(idx.tolist())
        assert all(d[i] <= 0.3 + 1e-6 for i in got)                       # float32 boundary slack
        assert set(np.flatnonzero(d < 0.3 - 1e-6).tolist()) <= got
        assert np.all(np.diff(dist) >= 0)
    qs = rng.uniform(-1, 1, (10, 3)).astype(np.float32)
    bi, bd = tree.knn_batch(qs, 4)
    assert bi.shape == (10, 4) and bd.shape == (10, 4)
    for i in range(10):
        np.testing.assert_array_equal(bi[i], tree.knn(qs[i], 4)[0])
    idx, dist = tree.knn(np.array([np.nan, 0, 0], np.float32), 3)
    assert len(idx) == 0 and len(dist) == 0
    assert len(tree.knn(qs[0], 5000)[0]) == 799


def test_kdtree_owns_a_copy():
    p = cloud(100)
    tree = gvla.KDTree(p)
    before = tree.knn(p[0], 3)[0].copy()
    p[:] = 100.0                    # writing to the caller's array cannot reach the tree
    np.testing.assert_array_equal(tree.knn(cloud(100)[0], 3)[0], before)


def test_gil_is_released_for_kernels(depth, cam):
    import threading
    out = []
    ts = [threading.Thread(target=lambda: out.append(gvla.backproject(depth, cam).shape)) for _ in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert len(set(out)) == 1 and len(out) == 4


def test_object_range_and_oriented_crop():
    rng = np.random.default_rng(21)
    p = cloud(2000)
    p[3] = np.nan
    lo, hi = gvla.object_range(p, 0.01)
    np.testing.assert_allclose(lo, np.nanmin(p, axis=0) - 0.01, atol=1e-6)
    np.testing.assert_allclose(hi, np.nanmax(p, axis=0) + 0.01, atol=1e-6)
    # a rotated slab: the oriented range about up = z is tighter than the axis-aligned one
    yaw = 0.6
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    slab = (rng.uniform(-1, 1, (1000, 3)) * [0.2, 0.05, 0.1]) @ R.T + [0.3, -0.1, 0.5]
    slab = slab.astype(np.float32)
    box = gvla.object_oriented_range(slab, 0.0, up=np.array([0.0, 0.0, 1.0]))
    T, h = box["T_frame_box"], box["half_extents"]
    np.testing.assert_allclose(np.sort(h), [0.05, 0.1, 0.2], atol=0.01)
    assert np.prod(h) < np.prod((slab.max(0) - slab.min(0)) / 2)
    assert len(gvla.crop_obb(slab, T, h)) == len(slab)             # every point inside its own box
    # crop_obb against NumPy on random points and a random box
    q = cloud(3000).astype(np.float64)
    Tb = np.eye(4)
    Tb[:3, :3] = R
    Tb[:3, 3] = [0.1, 0.0, -0.1]
    hb = np.array([0.3, 0.2, 0.4])
    idx = gvla.crop_obb(q.astype(np.float32), Tb, hb)
    local = (q - Tb[:3, 3]) @ Tb[:3, :3]
    np.testing.assert_array_equal(idx, np.flatnonzero(np.all(np.abs(local) <= hb, axis=1)))
    pca = gvla.object_oriented_range(slab, 0.0)
    assert len(gvla.crop_obb(slab, pca["T_frame_box"], pca["half_extents"])) == len(slab)
    with pytest.raises(gvla.CoreError) as e:
        gvla.object_range(np.full((3, 3), np.nan, np.float32))
    assert e.value.code_name == "empty_input"
    with pytest.raises(gvla.CoreError) as e:
        gvla.object_range(p, -1.0)
    assert e.value.code_name == "invalid_argument"
    with pytest.raises(ValueError):
        gvla.object_range(p, float("nan"))
    with pytest.raises(gvla.CoreError) as e:
        gvla.object_oriented_range(slab, 0.0, up=np.zeros(3))
    assert e.value.code_name == "invalid_argument"
    for T_bad, h_bad in [(2 * np.eye(4), hb), (Tb, -hb), (Tb, np.array([np.nan, 1, 1]))]:
        with pytest.raises(gvla.CoreError):
            gvla.crop_obb(slab, T_bad, h_bad)
    with pytest.raises(TypeError):
        gvla.crop_obb(slab, Tb.astype(np.float32), hb)
