# SPDX-License-Identifier: Apache-2.0
"""The kernels end to end on the built-in synthetic scene."""
import numpy as np
import pytest

import gvla


@pytest.fixture(scope="module")
def scene():
    return gvla.synthetic_scene("tabletop", width=320, height=240, seed=7)


def test_scene_arrays(scene):
    assert scene["rgb"].shape == (240, 320, 3) and scene["rgb"].dtype == np.uint8
    assert scene["depth"].dtype == np.float32 and scene["depth_mm"].dtype == np.uint16
    assert scene["labels"].shape == (240, 320)
    assert [o["label"] for o in scene["objects"]] == ["green block", "red mat", "blue block", "yellow can"]
    again = gvla.synthetic_scene("tabletop", width=320, height=240, seed=7)
    np.testing.assert_array_equal(again["depth"], scene["depth"])             # deterministic
    with pytest.raises(gvla.CoreError):
        gvla.synthetic_scene(width=0)
    with pytest.raises(ValueError):
        gvla.synthetic_scene("kitchen")


def test_object_points_land_on_the_object(scene):
    cam = scene["camera"]
    for o in scene["objects"]:
        pts = gvla.backproject(scene["depth"], cam, labels=scene["labels"], label=o["label_id"], frame="world")
        assert len(pts) > 20, o["label"]
        assert np.linalg.norm(pts[:, :2].mean(axis=0) - o["centre_world"][:2]) < 0.03, o["label"]
        mm = gvla.backproject(scene["depth_mm"], cam, depth_scale=1000.0, labels=scene["labels"],
                              label=o["label_id"], frame="world")
        assert abs(len(mm) - len(pts)) <= 2
        assert np.abs(mm.mean(axis=0) - pts.mean(axis=0)).max() < 1e-3


def test_kernels_chain_on_the_scene(scene):
    cam, depth, labels = scene["camera"], scene["depth"], scene["labels"]
    block = scene["objects"][0]
    px = gvla.sample_mask_points(depth, labels == block["label_id"], cam, 5)
    p_cam, status = gvla.lookup_points(depth, cam, px.astype(np.float64))
    assert (status == 0).all()
    T = cam.T_world_camera
    p_world = p_cam.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    assert np.linalg.norm(p_world[:, :2].mean(axis=0) - block["centre_world"][:2]) < 0.03
    scene_pts = gvla.backproject(depth, cam, frame="world")
    c = np.array(block["centre_world"])
    inside = gvla.crop_aabb(scene_pts, c - 0.05, c + 0.05)
    obj = scene_pts[inside]
    assert len(obj) > 20
    seeds = gvla.farthest_point_sampling(np.ascontiguousarray(obj), 8)
    tree = gvla.KDTree(scene_pts)
    idx, dist = tree.knn(obj[seeds[0]], 1)
    assert dist[0] == 0.0 and np.array_equal(scene_pts[idx[0]], obj[seeds[0]])
