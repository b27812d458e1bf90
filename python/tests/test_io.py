# SPDX-License-Identifier: Apache-2.0
"""Frame and file readers (io/frame.hpp, camera_json.hpp, depth_file.hpp, grasp_files.hpp) on
files the tests write (numpy .npy / raw, PNGs encoded here, JSON), and demonstration export
(pipeline/episode.hpp): round trips, numpy oracles and every bad file or dict."""
import json
import math
import os
import pathlib
import struct
import subprocess
import zlib

import numpy as np
import pytest

import gvla
from conftest import CX, CY, FX, FY, H, W, pose

# ---------------------------------------------------------------------------------------
# Files written here
# ---------------------------------------------------------------------------------------


def png_bytes(img):
    """A PNG of an (H, W) uint8 / uint16 or (H, W, 3) uint8 array (filter 0, one IDAT)."""
    img = np.ascontiguousarray(img)
    if img.ndim == 3:
        colour, depth = 2, 8
    else:
        colour, depth = 0, 16 if img.dtype == np.uint16 else 8
    raw = img.astype(">u2") if depth == 16 else img
    h, w = img.shape[:2]
    rows = b"".join(b"\0" + raw[y].tobytes() for y in range(h))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def write_png(path, img):
    pathlib.Path(path).write_bytes(png_bytes(img))


def camera_doc(**extra):
    d = dict(width=W, height=H, fx=FX, fy=FY, cx=CX, cy=CY, depth_scale=1000.0, T_world_camera=pose().tolist())
    d.update(extra)
    return d


def write_json(path, doc):
    pathlib.Path(path).write_text(json.dumps(doc))
    return path


# A module built without gvla::io (GVLA_WITH_IO=OFF) has no load_frame and no PNG reader.
needs_io = pytest.mark.skipif(not hasattr(gvla, "load_frame"), reason="the module is built without gvla::io")

RNG = np.random.default_rng(7)
DEPTH_MM = RNG.integers(300, 2000, size=(H, W)).astype(np.uint16)
DEPTH_MM[RNG.random((H, W)) < 0.1] = 0
RGB = RNG.integers(0, 256, size=(H, W, 3)).astype(np.uint8)
LABELS = RNG.integers(0, 4, size=(H, W)).astype(np.uint8)


@pytest.fixture
def frame_dir(tmp_path):
    write_png(tmp_path / "depth.png", DEPTH_MM)
    write_png(tmp_path / "rgb.png", RGB)
    write_png(tmp_path / "labels.png", LABELS)
    write_json(tmp_path / "frame.json", camera_doc(depth_png="depth.png", color="rgb.png", seg="labels.png"))
    return tmp_path


def expect_error(cls, code, fn, *args, **kw):
    with pytest.raises(cls) as e:
        fn(*args, **kw)
    assert e.value.code_name == code, e.value
    return e.value


# ---------------------------------------------------------------------------------------
# load_frame
# ---------------------------------------------------------------------------------------


@needs_io
def test_load_frame_png_depth_colour_and_labels(frame_dir):
    f = gvla.load_frame(frame_dir / "frame.json")
    assert f["depth"].dtype == np.float32 and f["depth"].shape == (H, W)
    np.testing.assert_array_equal(f["depth"], DEPTH_MM.astype(np.float32) * (np.float32(1.0) / np.float32(1000.0)))
    np.testing.assert_array_equal(f["rgb"], RGB)
    assert f["rgb"].shape == (H, W, 3) and f["rgb"].dtype == np.uint8
    np.testing.assert_array_equal(f["labels"], LABELS)
    np.testing.assert_array_equal(f["rgb_valid"], np.ones((H, W), np.uint8))
    assert f["registration"] == "same_grid" and f["colour_intrinsics"] is None and f["colour_unseen"] == 0
    cam = f["camera"]
    assert isinstance(cam, gvla.Camera) and (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (FX, FY, CX, CY, W, H)
    np.testing.assert_allclose(cam.T_world_camera, pose(), atol=1e-12)
    assert f["depth_scale"] == 1000.0 and f["has_T_world_camera"]
    assert [os.path.basename(p) for p in f["files"]] == ["depth.png", "rgb.png", "labels.png"]
    np.testing.assert_array_equal(f["T_colour_depth"], np.eye(4))
    assert f["notes"] == []
    # The frame runs through the back-projection as is.
    pts = gvla.backproject(f["depth"], cam)
    assert len(pts) == np.count_nonzero(DEPTH_MM)


@needs_io
def test_load_frame_npy_and_raw_depth_and_overrides(tmp_path):
    metres = DEPTH_MM.astype(np.float32) * (np.float32(1.0) / np.float32(1000.0))
    np.save(tmp_path / "d.npy", metres)
    np.save(tmp_path / "u.npy", DEPTH_MM)
    metres.astype("<f4").tofile(tmp_path / "d.bin")
    write_json(tmp_path / "a.json", camera_doc(depth_npy="d.npy"))
    f = gvla.load_frame(str(tmp_path / "a.json"))
    np.testing.assert_array_equal(f["depth"], metres)
    assert f["registration"] == "none" and f["labels"] is None
    assert not f["rgb"].any() and not f["rgb_valid"].any() and f["notes"] == ["no colour image: rgb is black"]
    write_json(tmp_path / "b.json", camera_doc(depth_npy="u.npy"))
    np.testing.assert_array_equal(gvla.load_frame(tmp_path / "b.json")["depth"], metres)
    write_json(tmp_path / "c.json", camera_doc(depth="d.bin"))
    np.testing.assert_array_equal(gvla.load_frame(tmp_path / "c.json")["depth"], metres)
    # Paths given replace the JSON's keys (and the JSON needs none).
    write_png(tmp_path / "rgb.png", RGB)
    write_json(tmp_path / "bare.json", camera_doc())
    f = gvla.load_frame(tmp_path / "bare.json", depth=tmp_path / "d.npy", rgb=tmp_path / "rgb.png")
    np.testing.assert_array_equal(f["depth"], metres)
    np.testing.assert_array_equal(f["rgb"], RGB)


@needs_io
def test_load_frame_scaled_colour_is_registered(tmp_path):
    np.save(tmp_path / "d.npy", np.full((H, W), 0.8, np.float32))
    big = np.repeat(np.repeat(RGB, 2, axis=0), 2, axis=1)  # 2x, each depth pixel a 2x2 block
    write_png(tmp_path / "rgb.png", big)
    write_json(tmp_path / "f.json", camera_doc(depth_npy="d.npy", color="rgb.png"))
    f = gvla.load_frame(tmp_path / "f.json")
    assert f["registration"] == "scaled"
    assert f["colour_intrinsics"]["width"] == 2 * W and f["colour_intrinsics"]["height"] == 2 * H
    assert any("2x the resolution" in n for n in f["notes"])
    # A flat plane seen by the same camera at twice the resolution: every pixel is its block's colour.
    np.testing.assert_array_equal(f["rgb"], RGB)


@needs_io
def test_load_frame_errors(tmp_path, frame_dir):
    expect_error(gvla.CoreError, "io_error", gvla.load_frame, tmp_path / "missing.json")
    e = expect_error(gvla.CoreError, "bad_format", gvla.load_frame, write_json(tmp_path / "x.json", camera_doc()))
    assert "names no depth file" in e.message
    (tmp_path / "broken.json").write_text('{"width": 64,')
    e = expect_error(gvla.CoreError, "bad_format", gvla.load_frame, tmp_path / "broken.json")
    assert e.offset is not None
    expect_error(gvla.CoreError, "bad_format", gvla.load_frame,
                 write_json(tmp_path / "nofx.json", {k: v for k, v in camera_doc(depth_png="depth.png").items() if k != "fx"}))
    # 16-bit PNG depth without a depth_scale.
    doc = camera_doc(depth_png=str(frame_dir / "depth.png"))
    del doc["depth_scale"]
    expect_error(gvla.CoreError, "invalid_argument", gvla.load_frame, write_json(tmp_path / "noscale.json", doc))
    # A depth of another size than the camera's.
    np.save(tmp_path / "small.npy", np.ones((H - 1, W), np.float32))
    expect_error(gvla.CoreError, "shape_mismatch", gvla.load_frame, write_json(tmp_path / "s.json", camera_doc(depth_npy="small.npy")))
    # A colour image of no rule's size.
    write_png(tmp_path / "odd.png", np.zeros((H + 3, W, 3), np.uint8))
    expect_error(gvla.CoreError, "shape_mismatch", gvla.load_frame,
                 write_json(tmp_path / "o.json", camera_doc(depth_png=str(frame_dir / "depth.png"), color="odd.png")))
    # Truncated files: a PNG cut in half, a .npy without its last bytes.
    (tmp_path / "cut.png").write_bytes(png_bytes(DEPTH_MM)[:200])
    expect_error(gvla.CoreError, "bad_format", gvla.load_frame, write_json(tmp_path / "c.json", camera_doc(depth_png="cut.png")))
    np.save(tmp_path / "full.npy", np.ones((H, W), np.float32))
    (tmp_path / "cut.npy").write_bytes((tmp_path / "full.npy").read_bytes()[:-4])
    expect_error(gvla.CoreError, "bad_format", gvla.load_frame, write_json(tmp_path / "n.json", camera_doc(depth_npy="cut.npy")))
    np.save(tmp_path / "f64.npy", np.ones((H, W), np.float64))
    expect_error(gvla.CoreError, "bad_format", gvla.load_frame, write_json(tmp_path / "d.json", camera_doc(depth_npy="f64.npy")))
    # Labels of neither the depth's nor the colour's size; a label PNG that is 16-bit.
    write_png(tmp_path / "l.png", np.zeros((H, W + 1), np.uint8))
    expect_error(gvla.CoreError, "shape_mismatch", gvla.load_frame,
                 write_json(tmp_path / "l.json", camera_doc(depth_png=str(frame_dir / "depth.png"), seg="l.png")))
    write_png(tmp_path / "l16.png", np.zeros((H, W), np.uint16))
    expect_error(gvla.CoreError, "bad_format", gvla.load_frame,
                 write_json(tmp_path / "l16.json", camera_doc(depth_png=str(frame_dir / "depth.png"), seg="l16.png")))
    expect_error(gvla.CoreError, "io_error", gvla.load_frame, frame_dir / "frame.json", rgb=tmp_path / "none.png")
    expect_error(gvla.CoreError, "invalid_settings", gvla.load_frame, frame_dir / "frame.json", occlusion_margin_m=2.0)
    e = expect_error(gvla.CoreError, "invalid_settings", gvla.load_frame, frame_dir / "frame.json", occlusion_margin_m=math.nan)
    assert "occlusion_margin_m" in e.message
    with pytest.raises(TypeError):
        gvla.load_frame(42)
    with pytest.raises(TypeError):
        gvla.load_frame(frame_dir / "frame.json", depth=3)


def cli():
    p = pathlib.Path(gvla.__file__).resolve().parent.parent / "bin" / "gvla"
    return p if p.exists() else None


@needs_io
@pytest.mark.skipif(cli() is None, reason="the gvla CLI is not built next to the module (target gvla_cli)")
def test_load_frame_reads_what_the_cli_writes(tmp_path):
    subprocess.run([str(cli()), "eval", "--write-synthetic", str(tmp_path), "--width", "96", "--height", "72"],
                   check=True, capture_output=True)
    f = gvla.load_frame(tmp_path / "frame.json")
    s = gvla.synthetic_scene("tabletop", width=96, height=72, seed=42)
    np.testing.assert_array_equal(f["rgb"], s["rgb"])
    np.testing.assert_array_equal(f["labels"], s["labels"])
    np.testing.assert_array_equal(f["depth"], s["depth_mm"].astype(np.float32) * (np.float32(1.0) / np.float32(1000.0)))
    np.testing.assert_allclose(f["camera"].T_world_camera, s["camera"].T_world_camera, atol=1e-12)
    rows = gvla.read_graspnet_file(tmp_path / "grasps.csv")
    assert rows.shape[1] == 17 and len(rows) >= 1
    c = gvla.candidates_from_graspnet(rows, f["camera"].T_world_camera)
    assert len(c) == len(rows)


# ---------------------------------------------------------------------------------------
# Camera JSON, depth and grasp files
# ---------------------------------------------------------------------------------------


def test_read_camera_json(tmp_path):
    c = gvla.read_camera_json(write_json(tmp_path / "c.json", camera_doc()))
    assert c["depth_scale"] == 1000.0 and c["has_T_world_camera"]
    assert (c["camera"].fx, c["camera"].width) == (FX, W)
    K = [[FX, 0, CX], [0, FY, CY], [0, 0, 1]]
    c = gvla.read_camera_json(write_json(tmp_path / "k.json", dict(width=W, height=H, K=K)))
    assert c["depth_scale"] is None and not c["has_T_world_camera"]
    assert (c["camera"].fx, c["camera"].fy, c["camera"].cx, c["camera"].cy) == (FX, FY, CX, CY)
    np.testing.assert_array_equal(c["camera"].T_world_camera, np.eye(4))
    expect_error(gvla.CoreError, "io_error", gvla.read_camera_json, tmp_path / "nope.json")
    expect_error(gvla.CoreError, "invalid_argument", gvla.read_camera_json,
                 write_json(tmp_path / "a.json", camera_doc(K=[[FX + 1, 0, CX], [0, FY, CY], [0, 0, 1]])))
    expect_error(gvla.CoreError, "invalid_argument", gvla.read_camera_json,
                 write_json(tmp_path / "t.json", camera_doc(T_world_camera=(2 * np.eye(4)).tolist())))
    expect_error(gvla.CoreError, "too_large", gvla.read_camera_json, write_json(tmp_path / "w.json", camera_doc(width=40000)))
    expect_error(gvla.CoreError, "invalid_argument", gvla.read_camera_json, write_json(tmp_path / "s.json", camera_doc(depth_scale=-1)))
    expect_error(gvla.CoreError, "bad_format", gvla.read_camera_json, write_json(tmp_path / "l.json", [1, 2]))


@needs_io
def test_read_depth(tmp_path):
    metres = DEPTH_MM.astype(np.float32) * (np.float32(1.0) / np.float32(1000.0))
    np.save(tmp_path / "d.npy", metres)
    np.save(tmp_path / "u.npy", DEPTH_MM)
    write_png(tmp_path / "d.png", DEPTH_MM)
    metres.tofile(tmp_path / "d.raw")
    np.testing.assert_array_equal(gvla.read_depth(tmp_path / "d.npy"), metres)
    np.testing.assert_array_equal(gvla.read_depth(tmp_path / "u.npy", depth_scale=1000), metres)
    np.testing.assert_array_equal(gvla.read_depth(tmp_path / "d.png", depth_scale=1000.0), metres)
    np.testing.assert_array_equal(gvla.read_depth(tmp_path / "d.raw", width=W, height=H), metres)
    # NaN and negative values are kept as stored.
    odd = metres.copy()
    odd[0, 0], odd[0, 1] = np.nan, -1.0
    np.save(tmp_path / "odd.npy", odd)
    np.testing.assert_array_equal(gvla.read_depth(tmp_path / "odd.npy"), odd)
    expect_error(gvla.CoreError, "invalid_argument", gvla.read_depth, tmp_path / "u.npy")
    expect_error(gvla.CoreError, "invalid_argument", gvla.read_depth, tmp_path / "d.png")
    expect_error(gvla.CoreError, "invalid_argument", gvla.read_depth, tmp_path / "d.png", depth_scale=0.0)
    expect_error(gvla.CoreError, "shape_mismatch", gvla.read_depth, tmp_path / "d.raw", width=W + 1, height=H)
    expect_error(gvla.CoreError, "invalid_argument", gvla.read_depth, tmp_path / "d.raw", width=0, height=H)
    expect_error(gvla.CoreError, "io_error", gvla.read_depth, tmp_path / "missing.npy")
    expect_error(gvla.CoreError, "bad_format", gvla.read_depth, tmp_path / "d.tiff")
    np.save(tmp_path / "i.npy", DEPTH_MM.astype(np.int32))
    expect_error(gvla.CoreError, "bad_format", gvla.read_depth, tmp_path / "i.npy")
    np.save(tmp_path / "rgb.npy", np.zeros((H, W, 3), np.float32))
    expect_error(gvla.CoreError, "shape_mismatch", gvla.read_depth, tmp_path / "rgb.npy")
    (tmp_path / "junk.npy").write_bytes(b"not numpy at all")
    expect_error(gvla.CoreError, "bad_format", gvla.read_depth, tmp_path / "junk.npy")
    write_png(tmp_path / "gray8.png", LABELS)
    expect_error(gvla.CoreError, "bad_format", gvla.read_depth, tmp_path / "gray8.png", depth_scale=1000)
    with pytest.raises(ValueError, match="width and height"):
        gvla.read_depth(tmp_path / "d.raw")
    with pytest.raises(ValueError, match="raw"):
        gvla.read_depth(tmp_path / "d.npy", width=W, height=H)


def test_read_graspnet_file(tmp_path):
    rng = np.random.default_rng(3)
    rows = np.zeros((5, 17))
    for i in range(5):
        rows[i, 0], rows[i, 1], rows[i, 2], rows[i, 3] = rng.random(), 0.04, 0.02, 0.02
        c, s = math.cos(i), math.sin(i)
        rows[i, 4:13] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).ravel()
        rows[i, 13:16] = rng.random(3)
        rows[i, 16] = i
    np.save(tmp_path / "g.npy", rows)
    np.testing.assert_array_equal(gvla.read_graspnet_file(tmp_path / "g.npy"), rows)
    np.save(tmp_path / "g32.npy", rows.astype(np.float32))
    np.testing.assert_array_equal(gvla.read_graspnet_file(tmp_path / "g32.npy"), rows.astype(np.float32).astype(np.float64))
    header = "score,width,height,depth,r00,r01,r02,r10,r11,r12,r20,r21,r22,tx,ty,tz,object_id\n"
    (tmp_path / "g.csv").write_text(header + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows))
    got = gvla.read_graspnet_file(tmp_path / "g.csv")
    np.testing.assert_array_equal(got, rows)
    assert len(gvla.candidates_from_graspnet(got)) == 5
    (tmp_path / "empty.csv").write_text("")
    assert gvla.read_graspnet_file(tmp_path / "empty.csv").shape == (0, 17)
    (tmp_path / "short.csv").write_text(",".join(["0.5"] * 16) + "\n")
    e = expect_error(gvla.GraspError, "bad_row", gvla.read_graspnet_file, tmp_path / "short.csv")
    assert e.index == 0
    bad = rows.copy()
    bad[3, 13] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    e = expect_error(gvla.GraspError, "bad_row", gvla.read_graspnet_file, tmp_path / "nan.npy")
    np.save(tmp_path / "cols.npy", rows[:, :16])
    expect_error(gvla.GraspError, "bad_row", gvla.read_graspnet_file, tmp_path / "cols.npy")
    (tmp_path / "cut.npy").write_bytes((tmp_path / "g.npy").read_bytes()[:-8])
    expect_error(gvla.CoreError, "bad_format", gvla.read_graspnet_file, tmp_path / "cut.npy")
    expect_error(gvla.CoreError, "io_error", gvla.read_graspnet_file, tmp_path / "missing.csv")


def test_read_candidates_json(tmp_path):
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.2, 0.3)
    doc = dict(convention="contact-graspnet", frame="camera",
               candidates=[dict(T=T.tolist(), width=0.04, score=0.9, depth=0.01), dict(T=np.eye(4).tolist(), width=0.05)])
    c = gvla.read_candidates_json(write_json(tmp_path / "c.json", doc))
    assert c["poses"].shape == (2, 4, 4) and c["poses"].dtype == np.float64
    np.testing.assert_array_equal(c["poses"][0], T)
    np.testing.assert_array_equal(c["widths"], [0.04, 0.05])
    np.testing.assert_array_equal(c["scores"], [0.9, 0.0])
    np.testing.assert_array_equal(c["depths"], [0.01, 0.0])
    assert (c["convention"], c["frame"]) == ("contact_graspnet", "camera")
    bare = gvla.read_candidates_json(write_json(tmp_path / "b.json", doc["candidates"]))
    assert (bare["convention"], bare["frame"]) == (None, None) and len(bare["widths"]) == 2
    cands = gvla.candidates_from_poses(c["poses"], c["widths"], c["scores"], convention="contact_graspnet")
    assert len(cands) == 2
    expect_error(gvla.CoreError, "io_error", gvla.read_candidates_json, tmp_path / "missing.json")
    e = expect_error(gvla.CoreError, "bad_format", gvla.read_candidates_json,
                     write_json(tmp_path / "w.json", [dict(T=T.tolist())]))
    assert e.index == 0
    expect_error(gvla.CoreError, "bad_format", gvla.read_candidates_json,
                 write_json(tmp_path / "v.json", dict(convention="mine", candidates=[])))
    (tmp_path / "cut.json").write_text(json.dumps(doc)[:40])
    assert expect_error(gvla.CoreError, "bad_format", gvla.read_candidates_json, tmp_path / "cut.json").offset is not None


def test_ply_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    xyz = rng.standard_normal((50, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, size=(50, 3)).astype(np.uint8)
    gvla.write_ply(tmp_path / "b.ply", xyz, rgb)
    got, got_rgb = gvla.read_ply(tmp_path / "b.ply")
    np.testing.assert_array_equal(got, xyz)
    np.testing.assert_array_equal(got_rgb, rgb)
    assert (tmp_path / "b.ply").read_bytes().startswith(b"ply\nformat binary_little_endian 1.0")
    gvla.write_ply(tmp_path / "a.ply", xyz, binary=False)
    assert (tmp_path / "a.ply").read_text().startswith("ply\nformat ascii 1.0")
    got, got_rgb = gvla.read_ply(tmp_path / "a.ply")
    np.testing.assert_allclose(got, xyz, rtol=1e-6)
    assert got_rgb is None
    gvla.write_ply(tmp_path / "e.ply", np.zeros((0, 3), np.float32))
    assert gvla.read_ply(tmp_path / "e.ply")[0].shape == (0, 3)
    data = (tmp_path / "b.ply").read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[:-7])
    expect_error(gvla.CoreError, "bad_format", gvla.read_ply, tmp_path / "cut.ply")
    (tmp_path / "junk.ply").write_text("not a ply\n")
    expect_error(gvla.CoreError, "bad_format", gvla.read_ply, tmp_path / "junk.ply")
    expect_error(gvla.CoreError, "io_error", gvla.read_ply, tmp_path / "missing.ply")
    expect_error(gvla.CoreError, "io_error", gvla.write_ply, tmp_path / "no" / "dir.ply", xyz)
    # A NaN or inf point: read_ply would refuse the file, so none is written.
    for bad in (np.nan, np.inf):
        pts = xyz.copy()
        pts[7, 1] = bad
        for binary in (True, False):
            e = expect_error(gvla.CoreError, "invalid_argument", gvla.write_ply, tmp_path / "nan.ply", pts, binary=binary)
            assert e.index == 7 and not (tmp_path / "nan.ply").exists()
    with pytest.raises(TypeError):
        gvla.write_ply(tmp_path / "x.ply", xyz.astype(np.float64))
    with pytest.raises(ValueError):
        gvla.write_ply(tmp_path / "x.ply", xyz, rgb[:10])
    with pytest.raises(TypeError):
        gvla.write_ply(tmp_path / "x.ply", xyz, rgb.astype(np.int32))


# ---------------------------------------------------------------------------------------
# Demonstrations and datasets
# ---------------------------------------------------------------------------------------


def demo(**kw):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (0.1, 0.0, 0.05)
    path = [dict(kind="point", p_world=(0.1, 0.0, 0.3), action=None), dict(kind="point", p_world=(0.1, 0.0, 0.05), action=None),
            dict(kind="action", p_world=None, action="Grasp"), dict(kind="point", p_world=(0.1, 0.0, 0.3), action=None)]
    d = dict(id="ep-a", instruction="lift the green block", camera=gvla.Camera(FX, FY, CX, CY, W, H, pose()),
             objects=[dict(label="green block", role="target", points_px=np.array([[3.0, 4.0], [5.5, 6.0]]),
                           points_world=np.array([[0.1, 0.0, 0.05], [0.11, 0.01, 0.05]])),
                      dict(label="red mat", role="other")],
             waypoints=gvla.assemble_trajectory(path, T, 0.05), outcome="success", outcome_reason="lifted", seed=7)
    d.update(kw)
    return d


def assert_same_demo(got, want):
    assert set(got) == {"id", "instruction", "camera", "objects", "waypoints", "outcome", "outcome_reason", "seed"}
    for k in ("id", "instruction", "outcome", "outcome_reason", "seed"):
        assert got[k] == want[k], k
    for a in ("fx", "fy", "cx", "cy", "width", "height"):
        assert getattr(got["camera"], a) == getattr(want["camera"], a)
    np.testing.assert_array_equal(got["camera"].T_world_camera, want["camera"].T_world_camera)
    assert len(got["objects"]) == len(want["objects"])
    for g, w in zip(got["objects"], want["objects"]):
        assert g["label"] == w["label"] and g["role"] == w.get("role", "target")
        np.testing.assert_array_equal(g["points_px"], w.get("points_px", np.zeros((0, 2))))
        np.testing.assert_array_equal(g["points_world"], w.get("points_world", np.zeros((0, 3))))
    assert len(got["waypoints"]) == len(want["waypoints"])
    for g, w in zip(got["waypoints"], want["waypoints"]):
        assert g["kind"] == w["kind"] and g["gripper_closed"] == w["gripper_closed"]
        assert g["p_world"] == w["p_world"]
        np.testing.assert_allclose(g["q_world_tcp"], w["q_world_tcp"], atol=1e-15)


def test_demonstration_round_trip(tmp_path):
    d = demo()
    gvla.save_demonstration(tmp_path / "e.json", d)
    doc = json.loads((tmp_path / "e.json").read_text())
    assert doc["format"] == "gvla.episode" and doc["version"] == 1 and doc["seed"] == 7
    assert doc["waypoints"][3]["gripper"] == "closed" and doc["waypoints"][3]["kind"] == "close"
    assert_same_demo(gvla.load_demonstration(tmp_path / "e.json"), d)
    # Only instruction and camera are required.
    minimal = dict(instruction="push", camera=d["camera"])
    gvla.save_demonstration(str(tmp_path / "m.json"), minimal)
    got = gvla.load_demonstration(tmp_path / "m.json")
    assert (got["id"], got["outcome"], got["seed"], got["objects"], got["waypoints"]) == ("", "unknown", None, [], [])


def test_dataset_writer_and_load_dataset(tmp_path):
    ds = tmp_path / "ds"
    w = gvla.DatasetWriter(ds)
    assert len(w) == 0
    assert w.add(demo()) == "episode_000000.json"
    assert w.add(demo(id="", outcome="failure")) == "episode_000001.json"
    assert len(w) == 2
    index = json.loads((ds / "index.json").read_text())
    assert [e["id"] for e in index["episodes"]] == ["ep-a", "episode_000001"]
    assert [e["waypoints"] for e in index["episodes"]] == [5, 5]
    again = gvla.DatasetWriter(str(ds))  # a second writer continues the numbering
    assert len(again) == 2 and again.add(demo(id="c")) == "episode_000002.json"
    eps = gvla.load_dataset(ds)
    assert [e["id"] for e in eps] == ["ep-a", "episode_000001", "c"]
    assert [e["outcome"] for e in eps] == ["success", "failure", "success"]
    assert_same_demo(eps[2], demo(id="c"))


def test_demonstration_errors(tmp_path):
    expect_error(gvla.CoreError, "io_error", gvla.load_demonstration, tmp_path / "missing.json")
    gvla.save_demonstration(tmp_path / "e.json", demo())
    text = (tmp_path / "e.json").read_text()
    (tmp_path / "cut.json").write_text(text[: len(text) // 2])
    e = expect_error(gvla.CoreError, "bad_format", gvla.load_demonstration, tmp_path / "cut.json")
    assert e.offset is not None
    doc = json.loads(text)
    doc["format"] = "something.else"
    expect_error(gvla.CoreError, "bad_format", gvla.load_demonstration, write_json(tmp_path / "f.json", doc))
    doc = json.loads(text)
    doc["waypoints"][2]["q_world_tcp"] = [0.5, 0.0, 0.0, 0.0]
    e = expect_error(gvla.CoreError, "bad_format", gvla.load_demonstration, write_json(tmp_path / "q.json", doc))
    assert e.index == 2
    doc = json.loads(text)
    doc["instruction"] = 5
    expect_error(gvla.CoreError, "bad_format", gvla.load_demonstration, write_json(tmp_path / "i.json", doc))
    expect_error(gvla.CoreError, "io_error", gvla.load_dataset, tmp_path / "no-dataset")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "index.json").write_text("{]")
    expect_error(gvla.CoreError, "bad_format", gvla.DatasetWriter, tmp_path / "bad")
    expect_error(gvla.CoreError, "bad_format", gvla.load_dataset, tmp_path / "bad")
    write_json(tmp_path / "bad" / "index.json", {"format": "gvla.dataset", "version": 1, "episodes": [{"file": "../e.json"}]})
    e = expect_error(gvla.CoreError, "bad_format", gvla.load_dataset, tmp_path / "bad")
    assert e.index == 0
    expect_error(gvla.CoreError, "io_error", gvla.save_demonstration, tmp_path / "no" / "such" / "dir.json", demo())
    (tmp_path / "file").write_text("")
    expect_error(gvla.CoreError, "io_error", gvla.DatasetWriter, tmp_path / "file" / "ds")


@pytest.mark.parametrize("change, err, match", [
    (dict(colour="red"), ValueError, "unknown demonstration key 'colour'"),
    (dict(camera=None), TypeError, "gvla.Camera"),
    (dict(outcome="won"), ValueError, "outcome"),
    (dict(seed=-1), ValueError, "seed"),
    (dict(seed=1.5), TypeError, "seed"),
    (dict(instruction=3), TypeError, ""),
    (dict(objects=[dict(label="a", points_world=np.zeros((2, 3), np.float32))]), TypeError, "float64"),
    (dict(objects=[dict(label="a", points_world=np.zeros((2, 2)))]), ValueError, "shape"),
    (dict(objects=[dict(label="a", role="goal")]), ValueError, "role"),
    (dict(objects=[dict(role="target")]), ValueError, "needs 'label'"),
    (dict(objects=[dict(label="a", colour=1)]), ValueError, "unknown"),
    (dict(waypoints=[dict(kind="path", p_world=(0, 0, 0), q_world_tcp=(1, 0, 0, 0))]), ValueError, "gripper_closed"),
])
def test_bad_demonstration_dicts(tmp_path, change, err, match):
    with pytest.raises(err, match=match):
        gvla.save_demonstration(tmp_path / "e.json", demo(**change))
    d = demo()
    del d["instruction"]
    with pytest.raises(ValueError, match="needs 'instruction'"):
        gvla.DatasetWriter(tmp_path / "ds").add(d)
    with pytest.raises(TypeError):
        gvla.save_demonstration(tmp_path / "e.json", [])


@needs_io
def test_load_frame_with_a_colour_camera_of_its_own(tmp_path):
    """A flat depth at 0.8 m and a colour camera 2 px to the right (baseline fx b / z = 2 px):
    each depth pixel u sees colour pixel u - 2; the two first columns are outside the colour image."""
    z = 0.8
    np.save(tmp_path / "d.npy", np.full((H, W), z, np.float32))
    write_png(tmp_path / "rgb.png", RGB)
    T = np.eye(4)
    T[0, 3] = 2.0 * z / FX
    colour = dict(width=W, height=H, fx=FX, fy=FY, cx=CX, cy=CY, T_depth_colour=T.tolist())
    write_json(tmp_path / "f.json", camera_doc(depth_npy="d.npy", color="rgb.png", color_camera=colour))
    f = gvla.load_frame(tmp_path / "f.json")
    assert f["registration"] == "registered" and f["colour_intrinsics"]["fx"] == FX
    np.testing.assert_allclose(f["T_colour_depth"], np.linalg.inv(T), atol=1e-15)
    np.testing.assert_array_equal(f["rgb"][:, 2:], RGB[:, :-2])
    assert not f["rgb"][:, :2].any() and not f["rgb_valid"][:, :2].any() and f["rgb_valid"][:, 2:].all()
    assert f["colour_unseen"] == 2 * H and any("not seen by the colour camera" in n for n in f["notes"])
