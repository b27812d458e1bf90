#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Hostile inputs through the gvla CLI: every run ends with exit 0, 1 or 2 (never 3, never a
signal), a failing run prints exactly one JSON error object with a code on stderr, stdout is
valid UTF-8 JSON, and the peak resident memory of each run (getrusage via wait4) stays under
its bound.

usage: hostile_inputs.py GVLA WORKDIR
"""
import json
import signal
import threading
import os
import subprocess
import sys
import time

GVLA, WORK = sys.argv[1], sys.argv[2]
os.makedirs(WORK, exist_ok=True)
failures = []


def path(name):
    return os.path.join(WORK, name)


def write(name, data):
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(path(name), mode) as f:
        f.write(data)
    return path(name)


def run(label, argv, stdin=b"", expect_code=None, max_rss_mb=200, timeout_s=60, expect_exit=None, stdin_file=None):
    """Runs the CLI; returns (exit, stdout, stderr, peak RSS in MiB of this run)."""
    t0 = time.monotonic()
    fin = open(stdin_file, "rb") if stdin_file else None
    p = subprocess.Popen([GVLA] + argv, stdin=fin if fin else subprocess.PIPE, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    chunks = {"out": [], "err": []}

    def pump(src, key):
        for b in iter(lambda: src.read(65536), b""):
            chunks[key].append(b)

    threads = [threading.Thread(target=pump, args=(p.stdout, "out")), threading.Thread(target=pump, args=(p.stderr, "err"))]
    if not fin:
        def feed():
            try:
                for chunk in (stdin() if callable(stdin) else [stdin]):
                    p.stdin.write(chunk)
                p.stdin.close()
            except (BrokenPipeError, OSError):
                pass
        threads.append(threading.Thread(target=feed))
    for t in threads:
        t.start()
    killer = threading.Timer(timeout_s, lambda: os.kill(p.pid, signal.SIGKILL))
    killer.start()
    _, status, usage = os.wait4(p.pid, 0)  # the rusage of this child alone
    killer.cancel()
    p.returncode = os.waitstatus_to_exitcode(status)
    for t in threads:
        t.join()
    if fin:
        fin.close()
    out, err = b"".join(chunks["out"]), b"".join(chunks["err"])
    rc = p.returncode
    rss_mb = usage.ru_maxrss / 1024.0  # the child's peak (this script stays small: inputs are streamed)
    dt = time.monotonic() - t0
    where = f"{label}: exit {rc}, {rss_mb:.0f} MiB, {dt:.2f} s"
    print(where)
    if dt >= timeout_s:
        failures.append(f"{where}: no answer within {timeout_s} s")
    if rc not in (0, 1, 2):
        failures.append(f"{where}: bad exit status; stderr={err[:300]!r}")
    if expect_exit is not None and rc != expect_exit:
        failures.append(f"{where}: expected exit {expect_exit}; stderr={err[:300]!r}")
    if rss_mb > max_rss_mb:
        failures.append(f"{where}: peak memory above {max_rss_mb} MiB")
    if rc in (1, 2) and err.strip():
        try:
            lines = err.decode("utf-8", "strict").strip().split("\n")
            if len(lines) != 1:
                raise ValueError(f"{len(lines)} lines")
            e = json.loads(lines[0])["error"]
            assert isinstance(e["code"], int) and e["category"]
            got = (e["category"], e["name"])
            if expect_code is not None and expect_code not in (got, e["category"]):
                failures.append(f"{where}: expected {expect_code}, got {got}: {e['message'][:200]}")
        except Exception as ex:  # noqa: BLE001
            failures.append(f"{where}: stderr is not one JSON error ({ex}): {err[:300]!r}")
    elif rc in (0, 1):
        try:
            json.loads(out.decode("utf-8", "strict"))
        except Exception as ex:  # noqa: BLE001
            failures.append(f"{where}: stdout is not UTF-8 JSON ({ex}): {out[:200]!r}")
    return rc, out, err, rss_mb


WS = ["--workspace-min", "0,0,0", "--workspace-max", "1,1,1"]

# 1. Extreme numbers in texts the library formats (no uninitialised bytes, no exit 3).
for v in ["1e61", "-1e61", "1e308", "-1e308", "4.9e-324", "1e-320"]:
    p = write(f"path_{v}.json", '{"steps":[{"point":[%s,0.5,0.5]},{"point":[0.5,%s,0.5]}]}' % (v, v))
    run(f"validate-path {v}", ["validate-path", "--path", p] + WS)
run("unknown option with invalid UTF-8", ["validate-path", "--\xff".encode("latin-1").decode("utf-8", "surrogateescape")],
    expect_exit=2)

# 2. Deeply nested JSON wherever the CLI reads JSON (2 x 10^5 levels segfaulted the copies).
deep = "[" * 200000 + "]" * 200000
deep_obj = '{"a":' * 100000 + "1" + "}" * 100000
run("bank add, deep array on stdin", ["bank", "add", "--bank", path("b.jsonl")], stdin=deep.encode(),
    expect_code=("gvla.core", "too large"))
run("bank add, deep object", ["bank", "add", "--bank", path("b.jsonl")], stdin=deep_obj.encode(), expect_code="gvla.core")
run("bank add, id of the wrong type", ["bank", "add", "--bank", path("b.jsonl"), "--item", '{"id": 5, "title": "t", "content": "c"}'],
    expect_code="gvla.knowledge")
run("bank add, batch", ["bank", "add", "--bank", path("b.jsonl"), "--item",
                        '[{"title": "a", "content": "x"}, {"title": "b", "content": "y"}]'], expect_exit=0)
run("bank stats", ["bank", "stats", "--bank", path("b.jsonl")], expect_exit=0)
# An item's keys: "source_task" (the library's name) is "task"; a misspelt or unknown key is
# refused with the keys it may have, never dropped; "task" and "source_task" that differ too.
for label, item, want in [("unknown key", '{"title": "t", "content": "c", "contnt": "c"}', "'contnt'"),
                          ("unknown key in a batch", '[{"title": "t", "content": "c"}, {"title": "u", "content": "c", "tsk": "x"}]', "'tsk'"),
                          ("task and source_task differ", '{"title": "t", "content": "c", "task": "push", "source_task": "pick up"}',
                           "source_task")]:
    code, _, err, _ = run("bank add, " + label, ["bank", "add", "--bank", path("keys.jsonl"), "--item", item],
                          expect_code=("gvla.knowledge", "bad knowledge item"), expect_exit=1)
    text = err.decode("utf-8", "replace")
    if want not in text or (label.startswith("unknown") and "source_task" not in text):
        failures.append("bank add, %s: the error does not name the key and the accepted keys: %s" % (label, text))
run("bank add, source_task", ["bank", "add", "--bank", path("keys.jsonl"), "--item",
                              '{"title": "t", "content": "c", "source_task": "pick up the cup"}'], expect_exit=0)
_, out, _, _ = run("bank search, the source_task kept", ["bank", "search", "--bank", path("keys.jsonl"), "--query", "cup"],
                   expect_exit=0)
if [h["task"] for h in json.loads(out)["hits"]] != ["pick up the cup"]:
    failures.append("bank add dropped source_task: %s" % out[:300])
# A search hit (with its "rev" and "score") adds to another bank as it is.
hit = json.loads(out)["hits"][0]
run("bank add, a search hit", ["bank", "add", "--bank", path("keys2.jsonl"), "--item", json.dumps(hit)], expect_exit=0)
_, out2, _, _ = run("bank search, the hit added", ["bank", "search", "--bank", path("keys2.jsonl"), "--query", "cup"],
                    expect_exit=0)
if [(h["title"], h["task"]) for h in json.loads(out2)["hits"]] != [(hit["title"], hit["task"])]:
    failures.append("bank add of a search hit: %s" % out2[:300])
# Reading a bank never changes it: a whole last item without its newline stays (and is read),
# a FIFO or a device is refused at once, a missing file is not created.
with open(path("b.jsonl"), "rb") as f:
    whole = f.read()
write("nonl.jsonl", whole.rstrip(b"\n"))
_, out, _, _ = run("bank search, last line without its newline", ["bank", "search", "--bank", path("nonl.jsonl"),
                                                                   "--query", "t"], expect_exit=0)
with open(path("nonl.jsonl"), "rb") as f:
    if f.read() != whole.rstrip(b"\n"):
        failures.append("bank search changed the bank file")
if not os.path.exists(path("bank_fifo")):
    os.mkfifo(path("bank_fifo"))
run("bank stats, a FIFO", ["bank", "stats", "--bank", path("bank_fifo")], expect_code=("gvla.knowledge", "i/o error"),
    timeout_s=10)
run("bank stats, /dev/zero", ["bank", "stats", "--bank", "/dev/zero"], expect_code=("gvla.knowledge", "i/o error"),
    max_rss_mb=60)
run("bank stats, a missing file", ["bank", "stats", "--bank", path("no_such_bank.jsonl")], expect_exit=1)
if os.path.exists(path("no_such_bank.jsonl")):
    failures.append("bank stats created the missing bank file")
run("validate-path, a workspace whose extent overflows", ["validate-path", "--path", write("vp.json",
    '{"steps":[{"point":[0.1,0.2,0.3]}]}'), "--workspace-min", "-1e308,-1e308,-1e308", "--workspace-max",
    "1e308,1e308,1e308"], expect_code=("gvla.core", "invalid argument"), expect_exit=2)
run("validate-path, inverted workspace", ["validate-path", "--path", path("vp.json"), "--workspace-min", "1,1,1",
    "--workspace-max", "0,0,0"], expect_code=("gvla.core", "invalid argument"), expect_exit=2)
run("validate-path --tolerance inf", ["validate-path", "--path", path("vp.json"), "--tolerance", "inf"] + WS,
    expect_code=("gvla.planning", "invalid settings"), expect_exit=2)
# A reasoning preamble has no JSON form: the combination is refused, not silently ignored.
run("parse-path --strict --reasoning --json-answer", ["parse-path", "--strict", "--reasoning", "--json-answer",
    "--file", path("vp.json")], expect_code=("gvla.cli", "usage"), expect_exit=2)
run("parse-path --strict --json-answer", ["parse-path", "--strict", "--json-answer", "--file", path("vp.json")], expect_exit=0)
run("bank search, huge --dim", ["bank", "search", "--bank", path("b.jsonl"), "--query", "q", "--dim", "65536"], expect_exit=2)
cube = "".join(f"{x * 0.005} {y * 0.005} {z * 0.005}\n" for x in range(-3, 4) for y in range(-3, 4) for z in range(0, 7)
               if x in (-3, 3) or y in (-3, 3) or z in (0, 6))
n = cube.count("\n")
write("object.ply", f"ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n{cube}")
write("deep.json", deep)
write("deep_obj.json", deep_obj)
fg = ["filter-grasps", "--scene", path("object.ply"), "--object", path("object.ply")]
run("filter-grasps, deep candidates", fg + ["--candidates", path("deep.json")], expect_code="gvla.core")
run("filter-grasps, deep obstacles", fg + ["--obstacles", path("deep_obj.json")], expect_code="gvla.core")
write("obst_types.json", '{"boxes": [{"T_world_box": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "half_extents": [1,1,1], "name": 7}], "cylinders": 3}')
run("filter-grasps, obstacles of the wrong types", fg + ["--obstacles", path("obst_types.json")])
for v in ["0", "-1", "nan", "inf"]:
    run(f"filter-grasps --max-opening {v}", fg + ["--max-opening", v], expect_code="gvla.cli", expect_exit=2)
run("validate-path, deep obstacles", ["validate-path", "--path", path("path_1e61.json"), "--obstacles", path("deep.json")] + WS,
    expect_code="gvla.core")
write("cam_deep.json", '{"width": 4, "height": 4, "fx": 1, "fy": 1, "cx": 1, "cy": 1, "K": ' + deep + "}")
write("depth.f32", b"\0" * 64)
run("backproject, deep camera JSON", ["backproject", "--camera", path("cam_deep.json"), "--depth-f32", path("depth.f32")],
    expect_code=("gvla.core", "too large"))

# 3. Limits before allocation: unbounded and huge inputs, directories, FIFOs.
run("parse-asm --file /dev/zero", ["parse-asm", "--file", "/dev/zero"], expect_code=("gvla.core", "too large"),
    max_rss_mb=200)
run("validate-path --path /dev/zero", ["validate-path", "--path", "/dev/zero"] + WS, expect_code=("gvla.core", "too large"),
    max_rss_mb=200)
run("parse-asm --file <directory>", ["parse-asm", "--file", WORK], expect_code=("gvla.core", "i/o error"))
run("parse-asm, 100 MB on stdin", ["parse-asm"], stdin=lambda: (b"x" * 65536 for _ in range(1600)),
    expect_code=("gvla.core", "too large"), max_rss_mb=200)
with open(path("big.txt"), "wb") as f:
    f.truncate(100 << 20)  # sparse: refused from its size, never read
run("parse-asm, 100 MB file", ["parse-asm", "--file", path("big.txt")], expect_code=("gvla.core", "too large"), max_rss_mb=60)
fifo = path("fifo")
if not os.path.exists(fifo):
    os.mkfifo(fifo)


def feed_fifo():
    with open(fifo, "wb") as f:
        try:
            for _ in range(2000):
                f.write(b"y" * 65536)
        except BrokenPipeError:
            pass


t = threading.Thread(target=feed_fifo)
t.start()
run("parse-asm --file FIFO (125 MB)", ["parse-asm", "--file", fifo], expect_code=("gvla.core", "too large"), max_rss_mb=200)
t.join()
# A PNG bomb as --mask: a small file that claims 30000 x 30000 pixels.
import struct
import zlib


def png(w, h, bit_depth=8, color=0, rows=None):
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    raw = rows if rows is not None else zlib.compress(b"\0" * 1000)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bit_depth, color, 0, 0, 0)) +
            chunk(b"IDAT", raw) + chunk(b"IEND", b""))


write("bomb.png", png(30000, 30000, rows=zlib.compress(b"\0" * (30001 * 200), 9)))
write("cam.json", '{"width": 4, "height": 4, "fx": 2, "fy": 2, "cx": 2, "cy": 2}')
run("backproject --mask PNG bomb", ["backproject", "--camera", path("cam.json"), "--depth-f32", path("depth.f32"),
                                    "--mask", path("bomb.png")], expect_code=("gvla.core", "shape mismatch"), max_rss_mb=60)

# --frame: a camera JSON that names its files; every PNG's size is read from its header first.
d = str(path("depth.f32"))
b = str(path("bomb.png"))
write("frame_bomb_depth.json", '{"width": 4, "height": 4, "fx": 2, "fy": 2, "cx": 2, "cy": 2, "depth_scale": 1000, '
                               '"depth_png": "%s"}' % b)
run("backproject --frame, depth PNG bomb", ["backproject", "--frame", path("frame_bomb_depth.json")],
    expect_code=("gvla.core", "shape mismatch"), max_rss_mb=60)
write("frame_bomb_colour.json", '{"width": 4, "height": 4, "fx": 2, "fy": 2, "cx": 2, "cy": 2, '
                                '"depth_bin": "%s", "color": "%s"}' % (d, b))
run("backproject --frame, colour PNG bomb", ["backproject", "--frame", path("frame_bomb_colour.json")],
    expect_code=("gvla.core", "shape mismatch"), max_rss_mb=60)
write("frame_bomb_labels.json", '{"width": 4, "height": 4, "fx": 2, "fy": 2, "cx": 2, "cy": 2, '
                                '"depth_bin": "%s", "seg": "%s"}' % (d, b))
run("backproject --frame, label PNG bomb", ["backproject", "--frame", path("frame_bomb_labels.json"), "--label", "1"],
    expect_code=("gvla.core", "shape mismatch"), max_rss_mb=60)
write("frame_no_depth.json", '{"width": 4, "height": 4, "fx": 2, "fy": 2, "cx": 2, "cy": 2}')
run("backproject --frame, no depth named", ["backproject", "--frame", path("frame_no_depth.json")],
    expect_code=("gvla.core", "bad format"))
write("frame_missing.json", '{"width": 4, "height": 4, "fx": 2, "fy": 2, "cx": 2, "cy": 2, "depth_bin": "nothere.bin"}')
run("backproject --frame, missing depth file", ["backproject", "--frame", path("frame_missing.json")],
    expect_code=("gvla.core", "i/o error"))
run("backproject --frame with --camera", ["backproject", "--frame", path("frame_missing.json"), "--camera", path("cam.json")],
    expect_exit=2)

# 4. Numeric options outside their documented ranges are errors, not allocations.
frame = ["--camera", path("cam.json"), "--depth-f32", path("depth.f32")]
run("backproject --stride 0", ["backproject"] + frame + ["--stride", "0"], expect_code=("gvla.core", "invalid settings"),
    expect_exit=2)
run("backproject --min-depth nan", ["backproject"] + frame + ["--min-depth", "nan"], expect_code=("gvla.core", "invalid settings"))
# A number out of its type's range, or not of its kind, is named with the reason.
for opt, val, why in [("--min-depth", "1e308", "is out of the range of a float"), ("--min-depth", "abc", "is not a number"),
                      ("--stride", "2.5", "is not an integer"), ("--stride", "99999999999", "is out of the range of its integer type")]:
    code, _, err, _ = run("backproject %s %s" % (opt, val), ["backproject"] + frame + [opt, val],
                          expect_code=("gvla.cli", "usage"), expect_exit=2)
    text = err.decode("utf-8", "replace")
    if ("%s: '%s' %s" % (opt, val, why)) not in text:
        failures.append("backproject %s %s: the error does not say why: %s" % (opt, val, text))
# The same in a list of numbers (--workspace of demo).
code, _, err, _ = run("demo --workspace 1e400", ["demo", "--no-files", "--workspace", "1e400,0,0,1,1,1"],
                      expect_code=("gvla.cli", "usage"), expect_exit=2)
if "--workspace: '1e400' is out of the range of a double" not in err.decode("utf-8", "replace"):
    failures.append("demo --workspace 1e400: the error does not say why: " + err.decode("utf-8", "replace"))
run("lookup --radius 1e9", ["lookup"] + frame + ["--px", "1,1", "--radius", "1000000000"], expect_code=("gvla.core", "invalid settings"))
write("mask.png", png(4, 4, rows=zlib.compress(b"\0\xff\xff\xff\xff" * 4)))
run("sample --k 1e9", ["sample"] + frame + ["--mask", path("mask.png"), "--k", "1000000000"], expect_exit=1, max_rss_mb=60)
run("bank search --k -1", ["bank", "search", "--bank", path("b.jsonl"), "--query", "q", "--k", "-1"])
run("demo --width 100000", ["demo", "--width", "100000", "--no-files"])

# 5. segment: clicks, boxes, settings and label images that are wrong or huge.
run("segment, all depth invalid", ["segment"] + frame + ["--points", "1,1"], expect_code=("gvla.core", "no valid depth"))
run("segment, nan click", ["segment"] + frame + ["--points", "nan,nan"], expect_code=("gvla.perception", "bad feedback"))
run("segment, 20000 clicks", ["segment"] + frame + ["--points", ";".join(["1,1"] * 20000)],
    expect_code=("gvla.core", "too large"), max_rss_mb=100)
run("segment, huge box", ["segment"] + frame + ["--points", "1,1", "--box", "0,0,2147483647,2147483647"],
    expect_code=("gvla.core", "out of range"))
run("segment, box beyond int", ["segment"] + frame + ["--points", "1,1", "--box", "0,0,99999999999,1"], expect_exit=2)
run("segment --set plane_iterations=1e9", ["segment"] + frame + ["--points", "1,1", "--set", "plane_iterations=1e9"],
    expect_code=("gvla.perception", "invalid settings"))
# Integers, the seed and switches take exactly such values (not truncated, clamped or wrapped).
for kv in ["normal_radius_px=-1e300", "patch_px=12.5", "plane_iterations=3e9", "plane_seed=-1", "plane_seed=1e20",
           "plane_seed=4294967296", "remove_plane=2", "surface_patches=0.5", "colour_fallback=nan"]:
    code, _, err, _ = run("segment --set " + kv, ["segment"] + frame + ["--points", "1,1", "--set", kv],
                          expect_code=("gvla.cli", "usage"), expect_exit=2)
    if kv.split("=")[0] not in err.decode("utf-8", "replace"):
        failures.append("--set " + kv + ": the error does not name the field: " + err.decode("utf-8", "replace"))
for kv in ["plane_seed=4294967295", "plane_seed=0", "remove_plane=1", "patch_px=12"]:  # in range: the frame's own error
    run("segment --set " + kv, ["segment"] + frame + ["--points", "1,1", "--set", kv], expect_code=("gvla.core", "no valid depth"))
# Long arguments are echoed clipped (40 bytes and "..."), so an error line stays short.
long = "9" * 100000
for label, extra in [("--set value", ["--set", "patch_px=" + long + "x"]), ("--set field", ["--set", "q" * 100000 + "=1"]),
                     ("--set without =", ["--set", "q" * 100000]), ("click", ["--points", "1," + long + "x"]),
                     ("positional", ["x" * 100000])]:
    args = ["--points", "1,1"] + extra if label != "click" else extra
    code, _, err, _ = run("segment, 100 kB " + label, ["segment"] + frame + args, expect_code=("gvla.cli", "usage"),
                          expect_exit=2)
    if len(err) > 2000 or b"..." not in err:
        failures.append("segment, 100 kB %s: the error is %d bytes, not clipped: %r" % (label, len(err), err[:200]))
for label, argv in [("lookup --px", ["lookup"] + frame + ["--px", "1," + long + "x"]),
                    ("demo --points", ["demo", "--no-files", "--points", "a=1," + long + "x"]),
                    ("unknown subcommand", ["x" * 100000]), ("unknown option", ["demo", "--" + "x" * 100000]),
                    ("unknown last option", ["demo", "--no-files", "--" + "x" * 100000 + "=1"])]:
    code, _, err, _ = run(label + ", 100 kB", argv, expect_code=("gvla.cli", "usage"), expect_exit=2)
    if len(err) > 2000 or b"..." not in err:
        failures.append("%s, 100 kB: the error is %d bytes, not clipped: %r" % (label, len(err), err[:200]))
# demo --points: a click off the image (pixel centres at integers: the image is [-0.5, W - 0.5)
# x [-0.5, H - 0.5), as segment takes) is refused, and the error names it and its object.
for label, clicks, want in [("below the image", ["--points", "a=1,1", "--points", "b=5,5;5,239.5"], "'5,239.5' of 'b'"),
                            ("left of it", ["--points", "a=-0.51,3"], "'-0.51,3' of 'a'"),
                            ("a negative one", ["--points", "a=1,1", "--negative", "2,2;320,3"], "'320,3' of 'a'")]:
    code, _, err, _ = run("demo --points, a click " + label, ["demo", "--no-files", "--width", "320", "--height", "240"] + clicks,
                          expect_code=("gvla.perception", "bad feedback"), expect_exit=1)
    if want not in err.decode("utf-8", "replace"):
        failures.append("demo --points, a click %s: the error does not name it (%s): %s" % (label, want, err[:300]))
# filter-grasps --label V that no pixel has: told as demo tells it, before any grasp.
synth = path("synthetic")
run("eval --write-synthetic", ["eval", "--write-synthetic", synth, "--width", "64", "--height", "48"], expect_exit=0)
for cmd in (["filter-grasps"], ["demo", "--no-files"]):
    code, _, err, _ = run(cmd[0] + " --label 200", cmd + ["--frame", os.path.join(synth, "frame.json"), "--label", "200"],
                          expect_code=("gvla.perception", "empty mask"), expect_exit=1)
    if "no pixel of the mask has the label 200" not in err.decode("utf-8", "replace"):
        failures.append("%s --label 200: %s" % (cmd[0], err.decode("utf-8", "replace")))
run("segment --eval-labels, label PNG bomb", ["segment"] + frame + ["--mask", path("bomb.png"), "--eval-labels"],
    expect_code=("gvla.core", "shape mismatch"), max_rss_mb=60)
run("segment --frame, colour PNG bomb", ["segment", "--frame", path("frame_bomb_colour.json"), "--points", "1,1"],
    expect_code=("gvla.core", "shape mismatch"), max_rss_mb=60)

# 6. A truncated PNG in a frame: the error names the file; an unknown last option is named.
write("rgb_trunc.png", png(4, 4, rows=zlib.compress(b"\0\x10\x20\x30" * 16))[:40])
write("frame_trunc_colour.json", '{"width": 4, "height": 4, "fx": 2, "fy": 2, "cx": 2, "cy": 2, '
                                 '"depth_bin": "%s", "color": "%s"}' % (d, path("rgb_trunc.png")))
code, _, err, _ = run("segment --frame, truncated colour PNG", ["segment", "--frame", path("frame_trunc_colour.json"),
                                                                "--points", "1,1"], expect_exit=1)
if "rgb_trunc.png" not in err.decode("utf-8", "replace"):
    failures.append("truncated colour PNG: the error does not name the file: " + err.decode("utf-8", "replace"))
code, _, err, _ = run("segment, unknown last option", ["segment"] + frame + ["--points", "1,1", "--bogus"], expect_exit=2)
if "unknown option --bogus" not in err.decode("utf-8", "replace"):
    failures.append("unknown last option: " + err.decode("utf-8", "replace"))

if failures:
    print("\nFAILED:\n" + "\n".join(failures))
    sys.exit(1)
print("all hostile runs ended cleanly")
