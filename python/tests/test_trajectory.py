# SPDX-License-Identifier: Apache-2.0
"""Trajectory assembly alone (trajectory/trajectory.hpp) against numpy oracles: the pre-grasp
point backed off along the grasp's approach axis, the orientations, the carry offset; the
pipeline's own trajectory reassembled from its report; every bad input."""
import math

import numpy as np
import pytest

import gvla


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def grasp_pose(yaw=0.4, t=(0.05, -0.02, 0.03), tilt=0.3):
    """A canonical grasp: z = approach (downwards, tilted), x = closing."""
    down = np.diag([1.0, -1.0, -1.0])
    c, s = math.cos(tilt), math.sin(tilt)
    tilt_x = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw) @ tilt_x @ down
    T[:3, 3] = t
    return T


def point(x, y, z):
    return dict(kind="point", p_world=(x, y, z), action=None)


def action(name):
    return dict(kind="action", p_world=None, action=name)


PICK = [point(0.05, -0.02, 0.25), point(0.06, -0.02, 0.04), action("Grasp"), point(0.06, -0.02, 0.30),
        point(0.2, 0.1, 0.30), action("Open Gripper")]


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_pick_and_place_against_the_rules():
    T = grasp_pose()
    wps = gvla.assemble_trajectory(PICK, T, 0.05)
    assert [w["kind"] for w in wps] == ["path", "pre_grasp", "grasp", "close", "path", "path", "open"]
    assert [w["gripper_closed"] for w in wps] == [False, False, False, True, True, True, False]
    assert set(wps[0]) == {"kind", "p_world", "q_world_tcp", "gripper_closed"}
    tcp, approach = T[:3, 3], T[:3, 2]
    # The pre-grasp is the grasp TCP backed off along -approach by the documented 0.10 m.
    np.testing.assert_allclose(wps[1]["p_world"], tcp - 0.10 * approach, atol=1e-12)
    np.testing.assert_allclose(wps[2]["p_world"], tcp, atol=1e-12)
    np.testing.assert_allclose(wps[3]["p_world"], tcp, atol=1e-12)
    # Every orientation is the grasp's (orientation 'hold').
    for w in wps:
        np.testing.assert_allclose(quat_to_matrix(w["q_world_tcp"]), T[:3, :3], atol=1e-12)
        assert abs(np.linalg.norm(w["q_world_tcp"]) - 1.0) < 1e-12
    # Points after the grasp are shifted by (grasp TCP - path grasp point): the carry offset.
    offset = tcp - np.array(PICK[1]["p_world"])
    np.testing.assert_allclose(wps[4]["p_world"], np.array(PICK[3]["p_world"]) + offset, atol=1e-12)
    np.testing.assert_allclose(wps[5]["p_world"], np.array(PICK[4]["p_world"]) + offset, atol=1e-12)
    np.testing.assert_allclose(wps[6]["p_world"], wps[5]["p_world"])
    np.testing.assert_allclose(wps[0]["p_world"], PICK[0]["p_world"])
    assert gvla.validate_trajectory(wps) is None


def test_settings():
    T = grasp_pose()
    tcp, approach = T[:3, 3], T[:3, 2]
    wps = gvla.assemble_trajectory(PICK, T, 0.05, pre_grasp_backoff_m=0.25, carry_offset=False)
    np.testing.assert_allclose(wps[1]["p_world"], tcp - 0.25 * approach, atol=1e-12)
    np.testing.assert_allclose(wps[4]["p_world"], PICK[3]["p_world"])
    # interpolate: the first point (path length 0) has the start orientation (top-down by default).
    wps = gvla.assemble_trajectory(PICK, T, 0.05, orientation="interpolate")
    np.testing.assert_allclose(quat_to_matrix(wps[0]["q_world_tcp"]), np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(wps[2]["q_world_tcp"]), T[:3, :3], atol=1e-12)
    # A given start orientation (normalised on use).
    q = (2.0, 0.0, 0.0, 0.0)
    wps = gvla.assemble_trajectory(PICK, T, 0.05, orientation="interpolate", start_orientation=q)
    np.testing.assert_allclose(wps[0]["q_world_tcp"], (1.0, 0.0, 0.0, 0.0), atol=1e-12)
    # start_open=False: closed from the start; validate_trajectory then needs the same.
    wps = gvla.assemble_trajectory([point(0, 0, 0.1), point(0.1, 0, 0.1)], None, start_open=False)
    assert [w["gripper_closed"] for w in wps] == [True, True]
    gvla.validate_trajectory(wps, start_open=False)
    with pytest.raises(gvla.TrajectoryError) as e:
        gvla.validate_trajectory(wps)
    assert e.value.code_name == "invalid_trajectory" and e.value.index == 0


def test_a_grasp_width_that_is_not_a_width_is_refused():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    for w in (float("nan"), -0.01, float("inf")):
        with pytest.raises(ValueError):
            gvla.assemble_trajectory(PICK, T, w)


def test_a_push_without_a_grasp_uses_the_start_orientation():
    path = [point(0.0, 0.0, 0.1), point(0.2, 0.0, 0.1)]
    wps = gvla.assemble_trajectory(path, None)
    assert [w["kind"] for w in wps] == ["path", "path"]
    np.testing.assert_allclose(quat_to_matrix(wps[1]["q_world_tcp"]), np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    text = gvla.describe_trajectory(wps)
    assert text == "path at (0.000, 0.000, 0.100)\npath at (0.200, 0.000, 0.100)\n"


def test_the_pipelines_trajectory_is_reassembled_from_its_report():
    scene = gvla.synthetic_scene("tabletop", width=160, height=120)
    r = gvla.run_pipeline(scene["rgb"], scene["depth"], scene["camera"], "pick up the green block and put it on the red mat")
    assert r["ok"], r["failure"]
    chosen = r["grasp"]["chosen"]
    wps = gvla.assemble_trajectory(r["path"], chosen["T_world_grasp"], chosen["width_m"])
    assert wps == r["trajectory"]
    gvla.validate_trajectory(r["trajectory"])


def test_errors_carry_the_trajectory_codes():
    T = grasp_pose()
    cases = [
        (dict(path=[], T=T), "empty_path", None),
        (dict(path=[action("Grasp")], T=T), "bad_path", 0),
        (dict(path=[action("Open Gripper")], T=T), "empty_path", None),
        (dict(path=[point(0, 0, 0), action("Grasp"), point(0, 0, 1), action("Grasp")], T=T), "bad_path", 3),
        (dict(path=[point(0, 0, 0), point(math.nan, 0, 0)], T=T), "bad_path", 1),
        (dict(path=PICK, T=None), "bad_grasp", None),
        (dict(path=PICK, T=np.full((4, 4), np.nan)), "bad_grasp", None),
        (dict(path=PICK, T=np.diag([2.0, 1.0, 1.0, 1.0])), "bad_grasp", None),
    ]
    for kw, code, index in cases:
        with pytest.raises(gvla.TrajectoryError) as e:
            gvla.assemble_trajectory(kw["path"], kw["T"], 0.05)
        assert e.value.code_name == code, kw
        assert e.value.index == index
    for bad in [dict(pre_grasp_backoff_m=-0.1), dict(pre_grasp_backoff_m=math.inf),
                dict(start_orientation=(0.0, 0.0, 0.0, 0.0)), dict(start_orientation=(math.nan, 0.0, 0.0, 1.0))]:
        with pytest.raises(gvla.TrajectoryError) as e:
            gvla.assemble_trajectory(PICK, T, 0.05, **bad)
        assert e.value.code_name == "invalid_settings" and "trajectory_settings::" in e.value.message


def test_bad_arguments_are_type_and_value_errors():
    T = grasp_pose()
    with pytest.raises(TypeError):
        gvla.assemble_trajectory(PICK, T.astype(np.float32), 0.05)
    with pytest.raises(ValueError):
        gvla.assemble_trajectory(PICK, np.eye(3), 0.05)
    with pytest.raises(TypeError):
        gvla.assemble_trajectory(PICK, T.tolist(), 0.05)
    with pytest.raises(TypeError):
        gvla.assemble_trajectory("point", T, 0.05)
    with pytest.raises(TypeError):
        gvla.assemble_trajectory([("point", (0, 0, 0))], T, 0.05)
    with pytest.raises(ValueError, match="unknown path\\[0\\] key 'p'"):
        gvla.assemble_trajectory([dict(kind="point", p=(0, 0, 0))], T, 0.05)
    with pytest.raises(ValueError, match="needs 'p_world'"):
        gvla.assemble_trajectory([dict(kind="point")], T, 0.05)
    with pytest.raises(ValueError, match="'point' or 'action'"):
        gvla.assemble_trajectory([dict(kind="pose", p_world=(0, 0, 0))], T, 0.05)
    with pytest.raises(ValueError, match="3 numbers"):
        gvla.assemble_trajectory([point(0, 0, 0) | dict(p_world=(0, 0))], T, 0.05)
    with pytest.raises(TypeError):
        gvla.assemble_trajectory([point(0, 0, 0) | dict(p_world=("a", 0, 0))], T, 0.05)
    with pytest.raises(ValueError, match="'Grasp'"):
        gvla.assemble_trajectory([point(0, 0, 0), action("grasp")], T, 0.05)
    with pytest.raises(ValueError, match="orientation"):
        gvla.assemble_trajectory(PICK, T, 0.05, orientation="slerp")
    with pytest.raises(ValueError, match="4 numbers"):
        gvla.assemble_trajectory(PICK, T, 0.05, start_orientation=(1.0, 0.0, 0.0))
    wps = gvla.assemble_trajectory(PICK, T, 0.05)
    for bad, err in [(dict(kind="fly"), ValueError), (dict(gripper_closed=1), TypeError), (dict(extra=1), ValueError),
                     (dict(q_world_tcp=(1.0, 0.0)), ValueError)]:
        w = [dict(wps[0], **bad)] + wps[1:]
        with pytest.raises(err):
            gvla.validate_trajectory(w)
    w = [dict(wps[0])] + wps[1:]
    del w[0]["q_world_tcp"]
    with pytest.raises(ValueError, match="needs 'q_world_tcp'"):
        gvla.validate_trajectory(w)


def test_validate_trajectory_finds_each_fault():
    wps = gvla.assemble_trajectory(PICK, grasp_pose(), 0.05)
    for i, change in [(2, dict(p_world=(math.nan, 0.0, 0.0))), (1, dict(q_world_tcp=(0.9, 0.0, 0.0, 0.0))),
                      (2, dict(gripper_closed=True)), (6, dict(kind="path"))]:
        w = [dict(x) for x in wps]
        w[i].update(change)
        with pytest.raises(gvla.TrajectoryError) as e:
            gvla.validate_trajectory(w)
        assert e.value.code_name == "invalid_trajectory" and e.value.index == i, (i, change)
