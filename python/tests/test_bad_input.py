# SPDX-License-Identifier: Apache-2.0
"""Bad input from Python: wrong dtype, layout, shape, NaN and None never crash; each gives
TypeError / ValueError / a gvla.Error with the gvla code."""
import numpy as np
import pytest

import gvla
from conftest import CX, CY, FX, FY, H, W, make_depth

CAM = gvla.Camera(FX, FY, CX, CY, W, H)
PTS = np.random.default_rng(0).uniform(-1, 1, (50, 3)).astype(np.float32)
LO, HI = np.array([-0.5, -0.5, -0.5]), np.array([0.5, 0.5, 0.5])
TREE = gvla.KDTree(PTS)
CANDS = gvla.candidates_from_poses(np.eye(4)[None].repeat(1, 0), np.array([0.05]), convention="canonical")

# Every entry point that takes an (N, 3) float32 point array, as f(points).
POINT_TAKERS = {
    "crop_aabb": lambda p: gvla.crop_aabb(p, LO, HI),
    "farthest_point_sampling": lambda p: gvla.farthest_point_sampling(p, 1),
    "KDTree": lambda p: gvla.KDTree(p),
    "KDTree.knn_batch": lambda p: TREE.knn_batch(p, 2),
    "filter_grasps.scene": lambda p: gvla.filter_grasps(CANDS, p, PTS),
    "filter_grasps.object": lambda p: gvla.filter_grasps(CANDS, PTS, p),
}

# Every entry point that takes a depth image, as f(depth).
DEPTH_TAKERS = {
    "backproject": lambda d: gvla.backproject(d, CAM),
    "backproject.organized": lambda d: gvla.backproject(d, CAM, organized=True),
    "lookup_points": lambda d: gvla.lookup_points(d, CAM, np.array([[5.0, 5.0]])),
    "lookup_point": lambda d: gvla.lookup_point(d, CAM, 5.0, 5.0, min_valid=1),
    "sample_mask_points": lambda d: gvla.sample_mask_points(d, np.ones((H, W), np.uint8), CAM, 1),
}


def unaligned_float32(shape):
    buf = np.zeros(int(np.prod(shape)) * 4 + 1, np.uint8)
    return np.frombuffer(buf.data, dtype=np.float32, count=int(np.prod(shape)), offset=1).reshape(shape)


@pytest.mark.parametrize("name", POINT_TAKERS)
@pytest.mark.parametrize("bad, exc", [
    (None, TypeError),
    ([[0.0, 0.0, 0.0]], TypeError),                       # a list, not an ndarray
    (PTS.astype(np.float64), TypeError),                  # wrong dtype
    (PTS.astype(">f4"), TypeError),                       # non-native byte order
    (PTS[:, :2].copy(), ValueError),                      # (N, 2)
    (PTS.ravel(), ValueError),                            # 1-D
    (PTS.T, ValueError),                                  # (3, N)
    (PTS[::-1], ValueError),                              # negative stride
    (PTS[::2], ValueError),                               # gapped rows
    (np.asfortranarray(PTS), ValueError),                 # column-major
    (unaligned_float32((50, 3)), ValueError),             # misaligned buffer
    (np.ma.masked_array(PTS, mask=np.zeros(PTS.shape, bool)), TypeError),  # a masked array
])
def test_point_arrays(name, bad, exc):
    with pytest.raises(exc):
        POINT_TAKERS[name](bad)


@pytest.mark.parametrize("name", DEPTH_TAKERS)
@pytest.mark.parametrize("bad, exc", [
    (None, TypeError),
    (make_depth().tolist(), TypeError),
    (make_depth().astype(np.float64), TypeError),
    (np.nan_to_num(make_depth(), posinf=0.0).astype(np.int32), TypeError),
    (make_depth().astype(">f4"), TypeError),
    (make_depth()[None], ValueError),                     # (1, H, W)
    (make_depth()[::-1], ValueError),                     # negative row stride
    (make_depth()[:, ::-1], ValueError),                  # negative column stride
    (np.repeat(make_depth(), 2, axis=1)[:, ::2], ValueError),  # gapped columns
    (np.asfortranarray(make_depth()), ValueError),
    (unaligned_float32((H, W)), ValueError),
    (make_depth()[:, :W - 1].copy(), gvla.CoreError),     # size differs from the camera
    (np.ma.masked_array(make_depth(), mask=np.ones((H, W), bool)), TypeError),  # its mask would be ignored
])
def test_depth_arrays(name, bad, exc):
    with pytest.raises(exc) as e:
        DEPTH_TAKERS[name](bad)
    if exc is gvla.CoreError:
        assert e.value.code_name == "shape_mismatch"


@pytest.mark.parametrize("name", DEPTH_TAKERS)
def test_uint16_depth_needs_a_finite_positive_scale(name):
    d16 = np.ones((H, W), np.uint16)
    with pytest.raises(ValueError, match="depth_scale"):
        DEPTH_TAKERS[name](d16)
    f = {"backproject": lambda s: gvla.backproject(d16, CAM, depth_scale=s),
         "lookup_point": lambda s: gvla.lookup_point(d16, CAM, 5.0, 5.0, depth_scale=s)}.get(name)
    if f:
        for s in (float("nan"), 0.0, -1.0, float("inf")):
            with pytest.raises(gvla.CoreError) as e:
                f(s)
            assert e.value.code_name == "invalid_argument"


def test_camera_bad_values():
    for args in [(float("nan"), FY, CX, CY, W, H), (FX, float("inf"), CX, CY, W, H), (0.0, FY, CX, CY, W, H),
                 (FX, FY, float("nan"), CY, W, H), (FX, FY, CX, CY, 0, H), (FX, FY, CX, CY, W, -1)]:
        with pytest.raises(gvla.CoreError) as e:
            gvla.Camera(*args)
        assert e.value.code_name == "invalid_argument"
    with pytest.raises(gvla.CoreError) as e:
        gvla.Camera(FX, FY, CX, CY, 40000, H)
    assert e.value.code_name == "too_large"
    T = np.eye(4)
    T[0, 3] = np.nan
    for bad in (T, 2 * np.eye(4), np.diag([1.0, 1.0, -1.0, 1.0])):
        with pytest.raises(gvla.CoreError) as e:
            gvla.Camera(FX, FY, CX, CY, W, H, bad)
        assert e.value.code_name == "invalid_argument"
    with pytest.raises(TypeError):
        gvla.Camera(FX, FY, CX, CY, W, H, np.eye(4, dtype=np.float32))
    with pytest.raises(ValueError):
        gvla.Camera(FX, FY, CX, CY, W, H, np.eye(3))
    with pytest.raises(TypeError):
        gvla.Camera(None, FY, CX, CY, W, H)
    with pytest.raises(TypeError):
        gvla.backproject(make_depth(), None)


def test_backproject_bad_options():
    d = make_depth()
    cases = [
        (dict(frame="robot"), ValueError, None),
        (dict(min_depth=float("nan")), ValueError, None),
        (dict(max_depth=float("nan")), ValueError, None),
        (dict(min_depth=2.0, max_depth=1.0), gvla.CoreError, "invalid_settings"),
        (dict(stride=0), gvla.CoreError, "invalid_settings"),
        (dict(roi=(0, 0, 0, 5)), gvla.CoreError, "invalid_settings"),
        (dict(roi=(60, 0, 10, 5)), gvla.CoreError, "out_of_range"),
        (dict(mask=np.ones((H, W), np.int32)), TypeError, None),
        (dict(mask=np.ones((H, W), np.float32)), TypeError, None),
        (dict(mask=np.ones((H, W - 1), np.uint8)), gvla.CoreError, "shape_mismatch"),
        (dict(mask=np.ones((H, W), bool)[::-1]), ValueError, None),
        (dict(labels=np.ones((H, W), np.uint8)), ValueError, None),           # no label
        (dict(label=3), ValueError, None),                                    # no labels
        (dict(labels=np.ones((H, W), np.uint8), label=300), ValueError, None),
        (dict(labels=np.ones((H, W), np.int16), label=1), TypeError, None),
        (dict(mask=np.ones((H, W), np.uint8), labels=np.ones((H, W), np.uint8), label=1), ValueError, None),
        (dict(organized=True, mask=np.ones((H, W), np.uint8)), ValueError, None),
        (dict(organized=True, return_pixels=True), ValueError, None),
    ]
    for kw, exc, code in cases:
        with pytest.raises(exc) as e:
            gvla.backproject(d, CAM, **kw)
        if code:
            assert e.value.code_name == code, kw


def test_lookup_and_sampling_bad_options():
    d = make_depth()
    for uv, exc in [(np.array([[1.0, 2.0, 3.0]]), ValueError), (np.array([[1, 2]]), TypeError),
                    (None, TypeError), (np.zeros((4, 2))[::-1], ValueError)]:
        with pytest.raises(exc):
            gvla.lookup_points(d, CAM, uv)
    for kw in (dict(radius=-1), dict(radius=100), dict(min_valid=0), dict(min_valid=26)):
        with pytest.raises(gvla.CoreError) as e:
            gvla.lookup_points(d, CAM, np.zeros((1, 2)), **kw)
        assert e.value.code_name == "invalid_settings", kw
    m = np.ones((H, W), np.uint8)
    with pytest.raises(TypeError):
        gvla.sample_mask_points(d, None, CAM, 3)
    with pytest.raises(ValueError):
        gvla.sample_mask_points(d, m, CAM, 3, spread="world")
    for kw in (dict(interior_margin=-1), dict(min_depth=3.0, max_depth=1.0)):
        with pytest.raises(gvla.CoreError) as e:
            gvla.sample_mask_points(d, m, CAM, 3, **kw)
        assert e.value.code_name == "invalid_settings", kw
    with pytest.raises(gvla.CoreError) as e:
        gvla.sample_mask_points(d, m, CAM, H * W)
    assert e.value.code_name == "too_few_points"
    with pytest.raises(ValueError, match="k must be >= 0"):
        gvla.sample_mask_points(d, m, CAM, -1)                   # k is a size


def test_crop_kdtree_fps_bad_values():
    for lo, hi in [(np.array([np.nan, 0, 0]), HI), (LO, np.array([0, np.inf, 0])), (HI, LO)]:
        with pytest.raises(gvla.CoreError) as e:
            gvla.crop_aabb(PTS, lo, hi)
        assert e.value.code_name == "invalid_argument"
    for bad in (np.zeros(2), np.zeros((1, 3)), None, np.zeros(3, np.int64)):
        with pytest.raises((TypeError, ValueError)):
            gvla.crop_aabb(PTS, bad, HI)
        with pytest.raises((TypeError, ValueError)):
            TREE.knn(bad, 1)
        with pytest.raises((TypeError, ValueError)):
            TREE.radius(bad, 0.1)
    with pytest.raises(ValueError):
        TREE.radius(PTS[0], float("nan"))
    assert len(TREE.radius(PTS[0], -1.0)[0]) == 0
    with pytest.raises(ValueError):
        gvla.KDTree(PTS, leaf_size=0)
    empty = gvla.KDTree(np.zeros((0, 3), np.float32))
    assert empty.size == 0 and len(empty.knn(PTS[0], 3)[0]) == 0
    nan_tree = gvla.KDTree(np.full((5, 3), np.nan, np.float32))
    assert nan_tree.size == 0 and nan_tree.skipped == 5
    with pytest.raises(gvla.CoreError) as e:
        gvla.farthest_point_sampling(np.zeros((0, 3), np.float32), 1)
    assert e.value.code_name == "too_few_points"


def test_grasp_bad_arrays():
    poses = np.eye(4)[None].repeat(2, 0)
    for bad, exc in [(poses.astype(np.float32), TypeError), (poses[:, :3], ValueError), (poses[::-1], ValueError),
                     (None, TypeError)]:
        with pytest.raises(exc):
            gvla.candidates_from_poses(bad, np.full(2, 0.05))
    for bad, exc in [(np.full(3, 0.05), ValueError), (np.full(2, 0.05, np.float32), TypeError), (None, TypeError)]:
        with pytest.raises(exc):
            gvla.candidates_from_poses(poses, bad)
    with pytest.raises(ValueError):
        gvla.candidates_from_poses(poses, np.full(2, 0.05), np.zeros(1))
    with pytest.raises(ValueError):
        gvla.candidates_from_poses(poses, np.full(2, 0.05), convention="graspnet")
    w = np.full(2, 0.05)
    w[1] = np.nan
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_poses(poses, w)
    assert e.value.code_name == "negative_width" and e.value.index == 1
    s = np.zeros(2)
    s[0] = np.inf
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_poses(poses, np.full(2, 0.05), s)
    assert e.value.code_name == "non_finite_score" and e.value.index == 0
    for bad, exc in [(np.zeros((2, 16)), ValueError), (np.zeros((2, 17), np.int64), TypeError), (np.zeros(17), ValueError),
                     (None, TypeError), (np.zeros((2, 17))[::-1], ValueError)]:
        with pytest.raises(exc):
            gvla.candidates_from_graspnet(bad)
    rows = np.zeros((1, 17))
    rows[0, 4:13] = np.eye(3).ravel()
    rows[0, 13] = np.nan
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_graspnet(rows)
    assert e.value.index == 0
    with pytest.raises(ValueError):
        gvla.filter_grasps(CANDS, PTS, PTS, on_invalid="ignore")
    for kw in (dict(min_points=0), dict(cell_m=-1.0), dict(cell_m=float("nan"))):
        with pytest.raises(gvla.GraspError) as e:
            gvla.filter_grasps(CANDS, PTS, PTS, **kw)
        assert e.value.code_name == "invalid_settings", kw
    with pytest.raises(TypeError):
        gvla.filter_grasps(None, PTS, PTS)
    f = gvla.filter_grasps(CANDS, PTS, PTS)
    with pytest.raises(gvla.GraspError) as e:
        gvla.select_nearest_centre(gvla.candidates_from_poses(poses, np.full(2, 0.05)), f, np.zeros(3))
    assert e.value.code_name == "size_mismatch"
    with pytest.raises(gvla.GraspError) as e:
        gvla.select_nearest_centre(CANDS, f, np.zeros(3), cone_axis=np.zeros(3))
    assert e.value.code_name == "invalid_settings"


def test_text_bad_input():
    for f in (gvla.parse_path, gvla.parse_asm_answer, gvla.parse_judge, gvla.parse_extraction, gvla.build_asm_prompt):
        with pytest.raises(TypeError):
            f(None)
        with pytest.raises(TypeError):
            f(42)
    # bytes are read as the raw UTF-8 text; invalid UTF-8 is the parser's error, not a crash
    with pytest.raises(gvla.ParseError):
        gvla.parse_path(b"\xff<ans>")
    assert len(gvla.parse_path(b"<ans>[(0.5, 0.1, 0.1)]</ans>").steps) == 1
    # text with NUL and invalid surrogates never crashes
    with pytest.raises(gvla.ParseError):
        gvla.parse_path("<ans>[(0.5,\x00 0.1, 0.1)]</ans>")
    with pytest.raises(ValueError, match="text is not valid Unicode"):  # a lone surrogate has no UTF-8 form
        gvla.parse_path("<ans>\ud800</ans>")
