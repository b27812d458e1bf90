# SPDX-License-Identifier: Apache-2.0
"""CLI test of `gvla segment` on the built-in scene's files.

Writes the scene with `gvla eval --write-synthetic`, evaluates the mask predictor against the
scene's labels (`--eval-labels`: one click per object at its most interior pixel), predicts
from one of those clicks (pixels and normalised), checks the mask PNG it writes (size, pixel
count against the JSON), and checks that bad inputs give one JSON error with the right code.

Usage: segment_synthetic.py <gvla binary> <output dir>
"""
import json
import os
import struct
import subprocess
import sys
import zlib


def run(gvla, *args, expect=0):
    p = subprocess.run([gvla, *args], capture_output=True, text=True, timeout=600)
    if expect is not None and p.returncode != expect:
        sys.exit(f"gvla {' '.join(args)} exited {p.returncode} (expected {expect}): {p.stderr}")
    return p


def error_of(p):
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, p.stderr
    return json.loads(lines[0])["error"]


def read_gray8_png(path):
    """Width, height and the set-pixel count of an 8-bit gray PNG (no interlace)."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w, h = 8, b"", 0, 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour == 0, (depth, colour)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = w + 1
    prev = bytearray(w)
    count = 0
    for y in range(h):
        f = raw[y * stride]
        row = bytearray(raw[y * stride + 1:(y + 1) * stride])
        for x in range(w):
            a = row[x - 1] if x else 0
            b = prev[x]
            c = prev[x - 1] if x else 0
            if f == 1:
                row[x] = (row[x] + a) & 255
            elif f == 2:
                row[x] = (row[x] + b) & 255
            elif f == 3:
                row[x] = (row[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                row[x] = (row[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        count += sum(1 for v in row if v)
        prev = row
    return w, h, count


def main():
    gvla, out = sys.argv[1], sys.argv[2]
    scene = os.path.join(out, "scene")
    W, H = 320, 240
    run(gvla, "eval", "--write-synthetic", scene, "--width", str(W), "--height", str(H), "--seed", "42")
    frame = ["--camera", os.path.join(scene, "camera.json"), "--depth", os.path.join(scene, "depth.png"),
             "--rgb", os.path.join(scene, "rgb.png")]

    # Evaluation against the scene's labels.
    ev = json.loads(run(gvla, "segment", *frame, "--mask", os.path.join(scene, "labels.png"), "--eval-labels",
                        "--compare-colour").stdout)
    assert ev["count"] == len(ev["objects"]) >= 3, ev
    for o in ev["objects"]:
        assert 0.0 <= o["iou"] <= 1.0 and "error" not in o, o
        assert 0.0 <= o["colour"]["iou"] <= 1.0, o
    blocks = [o for o in ev["objects"] if o["pixels"] > 400]
    assert blocks and max(o["iou"] for o in blocks) > 0.8, ev["objects"]
    assert 0.0 <= ev["median_iou"] <= 1.0 and ev["plane"] is not None, ev

    # Prediction from one click, in pixels and normalised: the same mask.
    best = max(ev["objects"], key=lambda o: o["iou"])
    u, v = best["click"]
    mask_png = os.path.join(out, "mask.png")
    r = json.loads(run(gvla, "segment", *frame, "--points", f"{u},{v}", "--out", mask_png).stdout)
    assert len(r["masks"]) == 1 and r["masks"][0]["pixels"] == best["predicted_pixels"], (r, best)
    assert 0.0 <= r["masks"][0]["score"] <= 1.0 and r["out"] == mask_png, r
    w, h, count = read_gray8_png(mask_png)
    assert (w, h) == (W, H) and count == r["masks"][0]["pixels"], (w, h, count, r)
    x0, y0, x1, y1 = r["masks"][0]["bbox"]
    assert 0 <= x0 <= u < x1 <= W and 0 <= y0 <= v < y1 <= H, r
    un, vn = (u + 0.5) / W, 1.0 - (v + 0.5) / H
    rn = json.loads(run(gvla, "segment", *frame, "--points", f"{un},{vn}", "--normalised").stdout)
    assert rn["masks"][0]["pixels"] == r["masks"][0]["pixels"], (rn, r)
    # The closed upper edge of the normalised range is the last pixel, as in the library.
    for pt in ("0.5,0", "1,1", "0,0", "1,0.5"):
        edge = json.loads(run(gvla, "segment", *frame, "--points", pt, "--normalised", "--set", "remove_plane=0").stdout)
        assert len(edge["clicks"]) == 1, (pt, edge)
    # --points given twice: every click is used.
    two = json.loads(run(gvla, "segment", *frame, "--points", f"{u},{v}", "--points", f"{u + 1},{v}").stdout)
    assert len(two["clicks"]) == 2, two
    # A positive and a negative click on one pixel contradict each other.
    e = error_of(run(gvla, "segment", *frame, "--points", f"{u},{v}", "--negative", f"{u}.2,{v}", expect=1))
    assert e["category"] == "gvla.perception" and e["name"] == "bad feedback" and e["index"] == 1, e
    # A .npy depth of another size than the camera's is refused, naming both sizes.
    npy = os.path.join(out, "small_depth.npy")
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (3, 5), }"
    header += " " * (-(10 + len(header) + 1) % 64) + "\n"  # magic to data: a multiple of 64 bytes
    with open(npy, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + b"\0" * 60)
    e = error_of(run(gvla, "segment", "--camera", os.path.join(scene, "camera.json"), "--depth", npy, "--points", "1,1",
                     expect=1))
    assert e["category"] == "gvla.core" and e["name"] == "shape mismatch" and "5x3" in e["message"], e
    # A negative click in the mask takes pixels away; a box bounds the mask.
    rneg = json.loads(run(gvla, "segment", *frame, "--points", f"{u},{v}", "--negative", f"{x0},{y0}").stdout)
    assert rneg["masks"][0]["pixels"] <= r["masks"][0]["pixels"], rneg
    rbox = json.loads(run(gvla, "segment", *frame, "--points", f"{u},{v}", "--box", f"{u - 3},{v - 3},{u + 4},{v + 4}").stdout)
    assert 0 < rbox["masks"][0]["pixels"] <= 49, rbox

    # --frame FILE names the frame everywhere; the other "frame" choices have their own names.
    whole = ["--frame", os.path.join(scene, "frame.json")]
    rf = json.loads(run(gvla, "segment", *whole, "--points", f"{u},{v}").stdout)
    assert [(m["pixels"], m["bbox"], m["score"]) for m in rf["masks"]] == \
        [(m["pixels"], m["bbox"], m["score"]) for m in r["masks"]], (rf, r)  # the frame read whole or file by file
    bp = json.loads(run(gvla, "backproject", *whole, "--cloud-frame", "camera").stdout)
    assert bp["cloud"]["frame"] == "camera" and bp["cloud"]["count"] > 0, bp
    label = best["label"]
    # The frame's own labels as the mask (--frame FILE --label V), for every command that takes a mask.
    bpl = json.loads(run(gvla, "backproject", *whole, "--label", str(label)).stdout)
    assert bpl["mask"]["file"] == "the frame's labels" and 0 < bpl["cloud"]["count"] < bp["cloud"]["count"], bpl
    sl = json.loads(run(gvla, "sample", *whole, "--label", str(label)).stdout)
    assert len(sl["points"]) == 3 and sl["mask"]["label"] == label, sl
    fg = run(gvla, "filter-grasps", *whole, "--label", str(label), "--occlusion", "off", expect=None)
    assert fg.returncode in (0, 1) and json.loads(fg.stdout)["object"]["points"] > 0, fg.stdout[:400]

    # Bad data: exit 1 with the code.
    e = error_of(run(gvla, "segment", *frame, "--points", f"{W + 5},10", expect=1))
    assert e["category"] == "gvla.perception" and e["name"] == "bad feedback" and e["index"] == 0, e
    e = error_of(run(gvla, "segment", *frame, "--points", "1.5,0.5", "--normalised", expect=1))
    assert e["category"] == "gvla.perception" and e["name"] == "bad feedback", e
    e = error_of(run(gvla, "segment", *frame, "--points", f"{u},{v}", "--box", f"0,0,{W + 1},10", expect=1))
    assert e["category"] == "gvla.core" and e["name"] == "out of range", e
    # A setting outside its domain is bad usage: exit 2, with the library's code.
    e = error_of(run(gvla, "segment", *frame, "--points", f"{u},{v}", "--set", "connectivity=5", expect=2))
    assert e["category"] == "gvla.perception" and e["name"] == "invalid settings", e
    assert "connectivity" in e["message"], e
    e = error_of(run(gvla, "segment", "--camera", os.path.join(scene, "camera.json"), "--depth",
                     os.path.join(scene, "missing.png"), "--points", "1,1", expect=1))
    assert e["category"] == "gvla.core", e
    e = error_of(run(gvla, "segment", *frame, "--eval-labels", expect=1))  # no label image
    assert e["category"] == "gvla.core" and e["name"] == "bad format", e
    # Bad usage: exit 2.
    for args in (["--out", mask_png], ["--points", "1;2"], ["--points", "a,b"], ["--points", "1,1", "--set", "nothing=1"],
                 ["--points", ""], ["--points", ";"], ["--points", "1,1", "--bogus"],
                 ["--points", "1,1", "--box", "1,2,3"], ["--points", "1,1", "--compare-colour"],
                 ["--eval-labels", "--points", "1,1"]):
        e = error_of(run(gvla, "segment", *frame, *args, expect=2))
        assert e["name"] == "usage", (args, e)
    print(f"gvla segment: {len(ev['objects'])} objects, median IoU {ev['median_iou']:.3f}")


if __name__ == "__main__":
    main()
