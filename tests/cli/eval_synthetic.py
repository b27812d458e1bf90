# SPDX-License-Identifier: Apache-2.0
"""CLI test of `gvla eval` on the built-in scene with its exact truth.

Writes the scene's files with `gvla eval --write-synthetic` (camera JSON, depth PNG in mm,
label PNG, one ground-truth GraspNet row per graspable object, the exact visible-surface
centroid of each label), runs the evaluation with the antipodal proposer and with the rows
as the proposer, and checks the numbers: the mask centroid against the exact one, the
lifted centre within 5 mm, no visible point inside the chosen gripper, at most 5 % hidden,
and the ground-truth proposer's grasp equal to its row.

Usage: eval_synthetic.py <gvla binary> <output dir>
"""
import json
import math
import os
import subprocess
import sys


def run(gvla, *args, expect=0):
    p = subprocess.run([gvla, *args], capture_output=True, text=True, timeout=600)
    if p.returncode != expect:
        sys.exit(f"gvla {' '.join(args)} exited {p.returncode} (expected {expect}): {p.stderr}")
    return p.stdout


def main():
    gvla, out = sys.argv[1], sys.argv[2]
    scene = os.path.join(out, "scene")
    truth = json.loads(run(gvla, "eval", "--write-synthetic", scene, "--width", "320", "--height", "240", "--seed", "42"))
    by_label = {t["label"]: t for t in truth["objects"]}
    assert by_label, "the scene has objects"
    frame = ["--camera", os.path.join(scene, "camera.json"), "--depth", os.path.join(scene, "depth.png"),
             "--mask", os.path.join(scene, "labels.png"), "--grasps", os.path.join(scene, "grasps.csv")]
    for proposer in ("antipodal", "grasps"):
        report = json.loads(run(gvla, "eval", *frame, "--proposer", proposer, "--json"))
        objects = report["frames"][0]["objects"]
        assert {o["label"] for o in objects} == set(by_label), (proposer, objects)
        grasped = 0
        for o in objects:
            t = by_label[o["label"]]
            where = f"{proposer}, label {o['label']} ({t['name']})"
            # The reference centroid: the noisy depth's mask points against the exact surface.
            d = math.dist(o["mask_centroid_world"], t["visible_centroid_world"])
            assert d < 0.002, f"{where}: mask centroid {d * 1000:.2f} mm from the exact one"
            # Every object within 5 mm, the cylinder too (the yellow can: 0.2 / 0.3 mm at 320x240 /
            # 640x480), whose visible side curves away in depth: the depth band keeps a surface
            # that is continuous in depth (it measured 6.5-6.9 mm under the 4-MAD band alone).
            assert o["centre_error_mm"] < 5.0, f"{where}: lifted centre error {o['centre_error_mm']:.2f} mm"
            if "chosen" not in o:
                continue
            grasped += 1
            c = o["chosen"]
            assert c["visible_points_inside"] == 0, f"{where}: {c['visible_points_inside']} points inside the gripper"
            assert c["hidden_fraction"] <= 0.05, f"{where}: hidden fraction {c['hidden_fraction']}"
            assert c["to_mask_centroid_mm"] < 40.0, f"{where}: grasp {c['to_mask_centroid_mm']:.1f} mm from the centroid"
            # The grasp against the object's exact centre (its half height is at most a few cm).
            assert math.dist(c["tcp_world"], t["true_centre_world"]) < 0.05, f"{where}: grasp far from the object"
            gt = c.get("nearest_gt")
            if o.get("gt_rows", 0) > 0:
                assert gt is not None, f"{where}: no nearest ground-truth grasp"
                if proposer == "grasps":
                    assert gt["translation_mm"] < 1e-3 and gt["rotation_deg"] < 1e-3, f"{where}: {gt}"
                else:
                    assert gt["translation_mm"] < 40.0, f"{where}: {gt}"
        assert grasped > 0, f"{proposer}: no object grasped"
    # The same frame through --frame (frame.json names the files): the same objects and figures.
    whole = json.loads(run(gvla, "eval", "--frame", os.path.join(scene, "frame.json"), "--grasps",
                           os.path.join(scene, "grasps.csv"), "--json"))
    base = json.loads(run(gvla, "eval", *frame, "--json"))
    # (the two loaders convert millimetres to metres in another order: equal to float rounding)
    def close(a, b):
        if isinstance(a, dict):
            return isinstance(b, dict) and a.keys() == b.keys() and all(close(a[k], b[k]) for k in a)
        if isinstance(a, list):
            return isinstance(b, list) and len(a) == len(b) and all(close(x, y) for x, y in zip(a, b))
        if isinstance(a, float) or isinstance(b, float):
            return abs(a - b) <= 1e-5 * max(1.0, abs(a), abs(b))
        return a == b
    assert close(whole["frames"][0]["objects"], base["frames"][0]["objects"]), "--frame differs"
    run(gvla, "eval", "--frame", os.path.join(scene, "frame.json"), "--camera", os.path.join(scene, "camera.json"),
        expect=2)
    # A camera JSON without its pose: the camera is taken to look down (world = camera turned
    # over), said in the report; grasps are still found, on the objects, in the camera frame.
    cam = json.load(open(os.path.join(scene, "camera.json")))
    T = cam.pop("T_world_camera")
    unposed = os.path.join(scene, "camera_unposed.json")
    json.dump(cam, open(unposed, "w"))
    report = json.loads(run(gvla, "eval", "--camera", unposed, *frame[2:6], "--json"))
    assert "look down" in report["frames"][0]["world"], report["frames"][0]
    def to_camera(p_world, R, t):  # p_camera = R^T (p_world - t)
        d = [p_world[i] - t[i] for i in range(3)]
        return [sum(R[r][c] * d[r] for r in range(3)) for c in range(3)]
    R_true, t_true = [row[:3] for row in T[:3]], [row[3] for row in T[:3]]
    grasped = 0
    for o in report["frames"][0]["objects"]:
        if "chosen" not in o:
            continue
        grasped += 1
        c = o["chosen"]
        assert c["visible_points_inside"] == 0 and c["hidden_fraction"] <= 0.05, o
        tcp_camera = [c["tcp_world"][0], -c["tcp_world"][1], -c["tcp_world"][2]]  # the assumed pose undone
        centre_camera = to_camera(by_label[o["label"]]["true_centre_world"], R_true, t_true)
        assert math.dist(tcp_camera, centre_camera) < 0.05, (o["label"], tcp_camera, centre_camera)
    assert grasped > 0, "no object grasped without the camera pose"
    table = run(gvla, "eval", *frame)
    assert "centre_err_mm" in table and "gt_deg" in table, table
    table = run(gvla, "eval", "--frame", os.path.join(scene, "frame.json"))  # the table names the frame file
    assert "frame.json" in table and "centre_err_mm" in table, table
    run(gvla, "eval", "--camera", os.path.join(scene, "camera.json"), expect=2)
    run(gvla, "eval", *frame, "--proposer", "nothing", expect=2)
    # A frame that names no label image: the error says what eval takes instead (not --mask
    # beside --frame, a usage error), and that works: the frame's JSON serves as --camera.
    unlabelled = json.load(open(os.path.join(scene, "frame.json")))
    unlabelled.pop("seg", None)
    unlabelled.pop("labels", None)
    no_seg = os.path.join(scene, "frame_no_labels.json")  # beside the files it names
    json.dump(unlabelled, open(no_seg, "w"))
    p = subprocess.run([gvla, "eval", "--frame", no_seg], capture_output=True, text=True, timeout=600)
    assert p.returncode == 1, (p.returncode, p.stderr)
    message = json.loads(p.stderr)["error"]["message"]
    assert "--camera FILE --depth FILE --mask FILE" in message and "give --mask FILE" not in message, message
    run(gvla, "eval", "--frame", no_seg, "--mask", os.path.join(scene, "labels.png"), expect=2)
    run(gvla, "eval", "--camera", no_seg, *frame[2:6], "--json")
    print(f"gvla eval: {len(by_label)} objects checked")


if __name__ == "__main__":
    main()
