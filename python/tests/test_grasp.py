# SPDX-License-Identifier: Apache-2.0
"""Grasp candidates from GraspNet rows / 4x4 poses, the collision filter and the selection."""
import numpy as np
import pytest

import gvla

# The Franka Panda hand of gvla::parallel_jaw_gripper (metres).
WF, L, HF, P, HP, C, HC = 0.01, 0.06, 0.02, 0.01, 0.02, 0.03, 0.02


def canonical(t, R=np.eye(3)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def numpy_accepts(T, w, scene, obj, g=None):
    """Accepted iff no scene point in a finger, the palm or the corridor and an object point between."""
    WF, L, HF, P, HP, C, HC = (0.01, 0.06, 0.02, 0.01, 0.02, 0.03, 0.02) if g is None else (
        g["finger_width_m"], g["finger_length_m"], g["finger_height_m"], g["palm_thickness_m"],
        g["palm_height_m"], g["corridor_length_m"], g["corridor_height_m"])

    def local(p):
        return (p.astype(np.float64) - T[:3, 3]) @ T[:3, :3]
    q = local(scene)
    ax, ay, z = np.abs(q[:, 0]), np.abs(q[:, 1]), q[:, 2]
    finger = (ay < HF / 2) & (-L < z) & (z < 0) & (w / 2 < ax) & (ax < w / 2 + WF)
    palm = (ay < HP / 2) & (-L - P < z) & (z <= -L) & (ax < w / 2 + WF)
    corridor = (ay < HC / 2) & (-L - P - C < z) & (z <= -L - P) & (ax < w / 2 + WF)
    o = local(obj)
    between = (np.abs(o[:, 1]) < HF / 2) & (-L < o[:, 2]) & (o[:, 2] < 0) & (np.abs(o[:, 0]) < w / 2)
    return not (finger | palm | corridor).any() and between.any()


def test_filter_reasons_by_construction():
    tcps = [(0, 0, 0.5), (1, 1, 1), (0, 0, 2), (0, 0, 3), (0, 0, 4)]
    poses = np.stack([canonical(t) for t in tcps])
    cands = gvla.candidates_from_poses(poses, np.full(5, 0.05), np.arange(5.0), convention="canonical")
    assert len(cands) == 5
    between = np.array([0.0, 0.0, -0.02])
    obj = np.array([np.add(t, between) for t in [tcps[0], tcps[2], tcps[3], tcps[4]]], np.float32)
    scene = np.concatenate([obj, np.array([np.add(tcps[2], (0.03, 0, -0.02)),
                                           np.add(tcps[3], (0, 0, -0.065)),
                                           np.add(tcps[4], (0, 0, -0.08))], np.float32)])
    f = gvla.filter_grasps(cands, scene, obj)
    assert f.reasons == ["none", "empty", "finger", "palm", "corridor"]
    np.testing.assert_array_equal(f.accepted, [0])
    assert f.counts["accepted"] == 1 and f.counts["finger"] == 1 and sum(f.counts.values()) == 5
    sel = gvla.select_nearest_centre(cands, f, np.array(tcps[0]) + between)
    assert sel["index"] == 0 and sel["considered"] == 1 and sel["distance_m"] == pytest.approx(0.02)


def test_filter_matches_numpy_oracle_on_random_candidates():
    rng = np.random.default_rng(42)
    obj = (rng.normal(size=(300, 3)) * 0.02).astype(np.float32)
    scene = np.concatenate([obj, rng.uniform(-0.15, 0.15, (400, 3)).astype(np.float32)])
    n = 200
    poses = np.stack([canonical(rng.normal(size=3) * 0.03, random_rotation(rng)) for _ in range(n)])
    widths = rng.uniform(0.02, 0.08, n)
    cands = gvla.candidates_from_poses(poses, widths, convention="canonical")
    f = gvla.filter_grasps(cands, scene, obj)
    expect = [i for i in range(n) if numpy_accepts(poses[i], widths[i], scene, obj)]
    np.testing.assert_array_equal(f.accepted, expect)
    assert 0 < len(expect) < n


def test_graspnet_rows_round_trip_and_frame():
    rng = np.random.default_rng(3)
    poses = np.stack([canonical(rng.normal(size=3) * 0.1, random_rotation(rng)) for _ in range(6)])
    cands = gvla.candidates_from_poses(poses, np.full(6, 0.04), np.linspace(0, 1, 6), convention="canonical")
    rows = cands.to_graspnet(depth_m=0.02, height_m=0.02)
    assert rows.shape == (6, 17) and rows.dtype == np.float64
    back = gvla.candidates_from_graspnet(rows)
    np.testing.assert_allclose(back.poses, cands.poses, atol=1e-12)
    np.testing.assert_allclose(back.widths, cands.widths)
    np.testing.assert_allclose(back.scores, cands.scores)
    np.testing.assert_allclose(gvla.candidates_from_graspnet(rows.astype(np.float32)).poses, cands.poses, atol=1e-5)
    T = canonical((0.1, 0.2, 0.3), random_rotation(rng))
    moved = gvla.candidates_from_graspnet(rows, T)
    np.testing.assert_allclose(moved.poses, T @ cands.poses, atol=1e-12)


def test_contact_graspnet_poses_round_trip():
    rng = np.random.default_rng(4)
    poses = np.stack([canonical(rng.normal(size=3) * 0.1, random_rotation(rng)) for _ in range(5)])
    cands = gvla.candidates_from_poses(poses, np.full(5, 0.03))
    # the hand pose's TCP is 0.1034 m along its approach axis z
    np.testing.assert_allclose(cands.poses[:, :3, 3], poses[:, :3, 3] + 0.1034 * poses[:, :3, 2], atol=1e-12)
    np.testing.assert_allclose(cands.to_contact_graspnet(), poses, atol=1e-12)
    # Values the readers would refuse are refused on the way out too.
    for kw in (dict(depth_m=float("nan")), dict(depth_m=-1.0), dict(height_m=float("inf"))):
        with pytest.raises(ValueError):
            cands.to_graspnet(**kw)
    with pytest.raises(ValueError):
        cands.to_contact_graspnet(tcp_offset_m=float("nan"))


def test_invalid_candidates_fail_or_are_rejected():
    poses = np.stack([canonical((0, 0, 0.5)), canonical((0, 0, 1.0))])
    cands = gvla.candidates_from_poses(poses, np.array([0.05, 0.2]), convention="canonical")  # 0.2 > max opening
    obj = np.array([[0, 0, 0.48]], np.float32)
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, obj, obj, on_invalid="fail")
    assert e.value.code_name == "width_too_large" and e.value.index == 1
    f = gvla.filter_grasps(cands, obj, obj, on_invalid="reject")
    assert f.reasons == ["none", "invalid"]
    assert gvla.filter_grasps(cands, obj, obj).reasons == f.reasons  # reject is the default, as in the grasp stage
    bad = poses.copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_poses(bad, np.full(2, 0.05), convention="canonical")
    assert e.value.code_name == "non_finite_pose" and e.value.index == 1
    bad = poses.copy()
    bad[0, :3, :3] *= 2.0
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_poses(bad, np.full(2, 0.05))
    assert e.value.code_name == "not_orthonormal" and e.value.index == 0
    # A rotation written with a few digits (GraspNet's CSV rows) is projected onto the nearest
    # rotation, as the grasp stage does; beyond reorthonormalise_max it is refused.
    c, sn = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    rounded = np.zeros((1, 17))
    rounded[0, 1], rounded[0, 4:13], rounded[0, 13:16] = 0.05, np.round(R, 3).ravel(), (0.0, 0.0, 0.5)
    projected = gvla.candidates_from_graspnet(rounded)
    assert np.abs(projected.poses[0, :3, :3].T @ projected.poses[0, :3, :3] - np.eye(3)).max() < 1e-9
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_graspnet(rounded, reorthonormalise_max=0.0)
    assert e.value.code_name == "not_orthonormal" and e.value.index == 0
    far = rounded.copy()
    far[0, 4] *= 1.01
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_graspnet(far)
    assert e.value.code_name == "not_orthonormal"
    with pytest.raises(ValueError):
        gvla.candidates_from_graspnet(rounded, reorthonormalise_max=float("nan"))
    rows = np.zeros((2, 17))
    rows[:, 4:13] = np.eye(3).ravel()
    rows[1, 1] = -1.0
    with pytest.raises(gvla.GraspError) as e:
        gvla.candidates_from_graspnet(rows)
    assert e.value.index == 1


def test_selection_errors_and_cone():
    poses = np.stack([canonical((0, 0, 0.5)), canonical((0.01, 0, 0.5), np.diag([1.0, -1.0, -1.0]))])
    cands = gvla.candidates_from_poses(poses, np.full(2, 0.05), convention="canonical")
    obj = np.array([[0, 0, 0.48], [0.01, 0, 0.52]], np.float32)
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, np.zeros((0, 3), np.float32), obj)
    assert e.value.code_name == "empty_scene"
    f = gvla.filter_grasps(cands, obj, obj)
    assert f.reasons == ["none", "none"]
    centre = np.array([0.01, 0.0, 0.5])
    assert gvla.select_nearest_centre(cands, f, centre)["index"] == 1
    # The centre as object_centre returns it (a tuple), or a list, as well as an array.
    assert gvla.select_nearest_centre(cands, f, gvla.object_centre(obj.astype(np.float64)))["index"] in (0, 1)
    assert gvla.select_nearest_centre(cands, f, [0.01, 0, 0.5])["index"] == 1
    for bad in ([0.01, "x", 0.5], (True, 0.0, 0.5)):
        with pytest.raises(TypeError):
            gvla.select_nearest_centre(cands, f, bad)
    with pytest.raises(ValueError, match="centre must have 3 values"):
        gvla.select_nearest_centre(cands, f, [0.0, 0.5])
    s = gvla.select_nearest_centre(cands, f, centre, cone_axis=np.array([0.0, 0.0, 1.0]), cone_half_angle_rad=0.1)
    assert s["index"] == 0 and s["outside_cone"] == 1
    with pytest.raises(gvla.GraspError) as e:
        gvla.select_nearest_centre(cands, f, np.array([np.nan, 0, 0]))
    assert e.value.code_name == "invalid_settings"
    with pytest.raises(gvla.GraspError) as e:
        gvla.select_nearest_centre(cands, f, centre, score_weight_m=-1.0)
    assert e.value.code_name == "invalid_settings"
    assert gvla.object_centre(obj.astype(np.float64)) == pytest.approx((0.005, 0.0, 0.5))
    with pytest.raises(gvla.GraspError) as e:
        gvla.object_centre(np.full((2, 3), np.nan))
    assert e.value.code_name == "empty_object"


def test_custom_gripper():
    panda = gvla.panda_gripper()
    assert panda["max_opening_m"] == 0.08 and panda["finger_length_m"] == L
    rng = np.random.default_rng(11)
    obj = (rng.normal(size=(300, 3)) * 0.03).astype(np.float32)
    scene = np.concatenate([obj, rng.uniform(-0.2, 0.2, (400, 3)).astype(np.float32)])
    n = 150
    poses = np.stack([canonical(rng.normal(size=3) * 0.03, random_rotation(rng)) for _ in range(n)])
    widths = rng.uniform(0.05, 0.15, n)
    cands = gvla.candidates_from_poses(poses, widths, convention="canonical")
    big = dict(panda, max_opening_m=0.16, finger_length_m=0.09, finger_width_m=0.015, corridor_length_m=0.0)
    f = gvla.filter_grasps(cands, scene, obj, gripper=big)
    expect = [i for i in range(n) if numpy_accepts(poses[i], widths[i], scene, obj, big)]
    np.testing.assert_array_equal(f.accepted, expect)
    assert 0 < len(expect) < n
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, scene, obj, on_invalid="fail")  # widths above the Panda's 0.08 m
    assert e.value.code_name == "width_too_large"
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, scene, obj, gripper=dict(finger_width_m=-0.01))
    assert e.value.code_name == "invalid_gripper"
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, scene, obj, gripper=dict(palm_height_m=float("nan")))
    assert e.value.code_name == "invalid_gripper"
    with pytest.raises(ValueError):
        gvla.filter_grasps(cands, scene, obj, gripper=dict(finger_colour=1.0))
    with pytest.raises(TypeError):
        gvla.filter_grasps(cands, scene, obj, gripper=[0.1])
    with pytest.raises(TypeError):
        gvla.filter_grasps(cands, scene, obj, gripper=dict(max_opening_m="wide"))
