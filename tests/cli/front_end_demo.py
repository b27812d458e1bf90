#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""gvla demo with the point front end on the built-in scene: a VLM's ASM answer -> masks by
region growing -> lift -> plan -> grasp, recorded to a tape and replayed from it; the
user's clicks; and the errors of bad clicks, texts and tapes.

usage: front_end_demo.py GVLA OUT_DIR
"""
import json
import os
import subprocess
import sys

GVLA, OUT = sys.argv[1], sys.argv[2]
os.makedirs(OUT, exist_ok=True)
SCENE = ["--width", "320", "--height", "240"]
TASK = ["--task", "pick up the green block and put it on the red mat"]
# What a VLM answers for that task on the built-in scene (normalised, origin bottom-left),
# with a reasoning preamble and prose around the answer, as models write it.
VLM = ("<think>The green block is left of the centre; the red mat is to its right.</think>\n"
       "Here are the points: <ans>[[green block, (0.395, 0.551), (0.423, 0.536), (0.412, 0.520)], "
       "[red mat, (0.668, 0.591), (0.595, 0.561), (0.629, 0.534)]]</ans>")
failures = []


def run(args, expect_rc):
    p = subprocess.run([GVLA, "demo", "--json", "--no-files"] + args, capture_output=True, text=True, timeout=300)
    if p.returncode != expect_rc:
        failures.append(f"{args}: exit {p.returncode}, expected {expect_rc}\nstderr: {p.stderr[-2000:]}")
        return None, None
    out = json.loads(p.stdout) if p.stdout.strip() else None
    err = json.loads(p.stderr.strip().splitlines()[-1]) if p.stderr.strip() else None
    return out, err


def check(cond, what):
    if not cond:
        failures.append(what)


def check_run(out, what):
    if out is None:
        return
    r = out["report"]
    check(r["ok"], f"{what}: not ok: {r.get('failure')}")
    check(r["segments"] == 2, f"{what}: {r['segments']} segments, expected 2")
    check(r["objects"][0]["label"] == "green block", f"{what}: target {r['objects'][0]['label']}")
    loc = r.get("located", {})
    check(len(loc.get("objects", [])) == 2, f"{what}: located {loc}")
    # The chosen grasp on the true target: its TCP within 5 cm of the block's true centre.
    centre = out.get("foundation", {}).get("true_target", {}).get("centre_world")
    chosen = r.get("grasp", {}).get("chosen")
    check(chosen is not None, f"{what}: no chosen grasp")
    if centre and chosen:
        d = sum((a - b) ** 2 for a, b in zip(chosen["tcp_world"], centre)) ** 0.5
        check(d < 0.05, f"{what}: chosen grasp {d:.3f} m from the target's centre")
    # The plan-grasp consistency check and the warnings are in the report.
    pg = r.get("plan_grasp", {})
    check(isinstance(r.get("warnings"), list), f"{what}: no warnings list")
    check(len(pg.get("checks", [])) >= 1 and pg.get("consistent") in (True, False), f"{what}: plan_grasp {pg}")
    for c in pg.get("checks", []):
        check((c["distance_m"] <= 0.05) == c["within"], f"{what}: plan_grasp check {c}")
        if not c["within"]:
            check(any("plan-grasp" in w for w in r["warnings"]), f"{what}: a mismatch without a warning")
    return r


tape = os.path.join(OUT, "vlm_tape.jsonl")
rec, _ = run(SCENE + TASK + ["--vlm-text", VLM, "--record-vlm", tape], 0)
r1 = check_run(rec, "recorded VLM run")
if r1:
    check(r1["located"]["texts"] == [VLM], "the VLM text is kept in the report")
    kinds = {w["kind"] for w in r1["located"]["answer_warnings"]}
    check("reasoning_block" in kinds, f"answer warnings {kinds} lack reasoning_block")
check(os.path.exists(tape) and len(open(tape).read().splitlines()) == 1, "the tape holds one locator record")

rep, _ = run(SCENE + TASK + ["--vlm-tape", tape], 0)
r2 = check_run(rep, "replayed VLM run")
if r1 and r2:
    check(r1["objects"] == r2["objects"], "replay lifts the same objects")
    check(r1.get("waypoints") == r2.get("waypoints"), "replay gives the same trajectory")

# The user's clicks, in pixels and normalised.
clicks, _ = run(SCENE + TASK + ["--points", "green block=131,115", "--points", "red mat=201,112"], 0)
check_run(clicks, "clicks")
norm, _ = run(SCENE + TASK + ["--normalised", "--points", "green block=0.41,0.52", "--points", "red mat=0.63,0.53"], 0)
check_run(norm, "normalised clicks")

# Clicks take the pixel convention segment takes: centres at integers, the image is
# [-0.5, W - 0.5) x [-0.5, H - 0.5) (here negative clicks at its corners).
edges, _ = run(SCENE + TASK + ["--points", "green block=131,115", "--points", "red mat=201,112",
                               "--negative", "-0.4,239.4;319.4,-0.5"], 0)
check_run(edges, "negative clicks at the image's corners")

# On a frame of your own: --name names the clicks given without a label, and the default task
# picks up the target the clicks name.
syn = os.path.join(OUT, "synthetic")
p = subprocess.run([GVLA, "eval", "--write-synthetic", syn] + SCENE, capture_output=True, text=True, timeout=300)
check(p.returncode == 0, f"eval --write-synthetic: {p.stderr}")
FRAME = ["--frame", os.path.join(syn, "frame.json")]
for what, args in [("--name", ["--points", "131,115", "--name", "cup"]), ("a labelled click", ["--points", "cup=131,115"]),
                   ("two objects", ["--points", "cup=131,115", "--points", "mat=201,112"])]:
    out, _ = run(FRAME + args, 0)
    if out:
        r = out["report"]
        check(r["instruction"] == "pick up the cup", f"{what}: the default task is {r['instruction']!r}")
        check(r["objects"] and r["objects"][0]["label"] == "cup", f"{what}: the target is {r['objects'][:1]}")
_, e = run(FRAME + ["--name", "cup", "--vlm-text", VLM], 2)  # a VLM names its objects itself
check(e is None or e["error"]["name"] == "usage", f"--name with --vlm-text: {e}")

# Errors: data errors exit 1 with the code, usage errors exit 2.
_, e = run(SCENE + ["--points", "green block=999,5"], 1)
check(e is None or e["error"]["name"] == "bad feedback", f"a click off the image: {e}")
_, e = run(SCENE + ["--normalised", "--points", "1.5,0.5"], 1)
check(e is None or e["error"]["name"] == "bad feedback", f"a normalised click outside [0, 1]: {e}")
_, e = run(SCENE + ["--vlm-text", "I cannot see a block."], 1)
check(e is None or e["error"]["category"] == "gvla.parse", f"an unparsable VLM text: {e}")
_, e = run(SCENE + ["--vlm-tape", os.path.join(OUT, "missing.jsonl")], 1)
check(e is None or e["error"]["name"] == "i/o error", f"a missing tape: {e}")
_, e = run(SCENE + ["--vlm-tape", tape, "--task", "push the blue block to the left"], 1)
check(e is None or e["error"]["name"] == "no recorded answer", f"a request the tape never saw: {e}")
_, e = run(["--width", "400", "--height", "300", "--vlm-tape", tape] + TASK, 1)
check(e is None or e["error"]["name"] == "no recorded answer", f"a frame the tape never saw: {e}")
for bad in (["--points", "abc"], ["--points", "1,2", "--vlm-text", VLM], ["--negative", "1,2"], ["--record-vlm", tape + ".x"],
            ["--episodes", "2", "--points", "1,2"], ["--points", "a=131,115", "--points", "b=131,115"],
            ["--points", "   =131,115"], ["--points", "a\tb=131,115"]):
    _, e = run(SCENE + bad, 2)
    check(e is None or e["error"]["name"] == "usage", f"{bad}: {e}")

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("front end demo: record, replay, clicks, your frame's names and 14 error cases ok")
