# SPDX-License-Identifier: Apache-2.0
"""Record/replay tapes (backends/record_replay.hpp): a run of the pipeline recorded around
gvla's built-in backends replays to the same report; a tape the C++ CLI recorded replays in
Python; every bad tape or argument raises with its code."""
import json
import pathlib
import subprocess

import numpy as np
import pytest

import gvla

SCENE = gvla.synthetic_scene("tabletop", width=160, height=120)
TASK = "pick up the green block and put it on the red mat"


def run(**kw):
    return gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], TASK, **kw)


def same(a, b, where="report"):
    """Deep equality of reports (arrays element-wise, exact), timings left out."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            if k != "timings":
                same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype, where
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b, (where, a, b)


def assert_backend_failure(r, stage, code, text):
    """The replaying backend's gvla.BackendError, with its own code, is the stage's failure."""
    assert not r["ok"] and r["failed_stage"] == stage, r["failure"]
    f = r["failure"]
    assert (f["category"], f["code_name"]) == ("gvla.backend", code), f
    assert text in f["message"], f["message"]


def record(path):
    tape = gvla.Tape.record(path)
    r = run(segmenter=gvla.RecordingSegmenter(tape), llm=gvla.RecordingLLM(tape), proposer=gvla.RecordingProposer(tape))
    return tape, r


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("tape") / "run.jsonl"
    tape, r = record(path)
    assert r["ok"], r["failure"]
    return path, tape, r


def test_a_recorded_run_replays_to_the_same_report(recorded):
    path, tape, r = recorded
    assert len(tape) == 3 and tape.path == str(path)
    # The recorders forward to gvla's built-in backends: the run is the default run.
    same(r, run())
    # Replayed from the file, one tape shared by the three backends ...
    t = gvla.Tape.load(path)
    assert len(t) == 3
    replayed = run(segmenter=gvla.ReplayingSegmenter(t), llm=gvla.ReplayingLLM(t), proposer=gvla.ReplayingProposer(t))
    same(replayed, r)
    # ... with the grasp branch on a second thread (the tape locks) ...
    replayed = run(segmenter=gvla.ReplayingSegmenter(path), llm=gvla.ReplayingLLM(path), proposer=gvla.ReplayingProposer(path),
                   concurrent_branches=True)
    same(replayed, r)
    # ... or each from the path.
    replayed = run(segmenter=gvla.ReplayingSegmenter(path), llm=gvla.ReplayingLLM(str(path)),
                   proposer=gvla.ReplayingProposer(path))
    same(replayed, r)
    # The n-th identical request replays the n-th recording: a second run from the same tape is not
    # recorded (the replaying backend's error keeps its code through run_pipeline).
    again = run(segmenter=gvla.ReplayingSegmenter(t), llm=gvla.ReplayingLLM(t))
    assert_backend_failure(again, "perceive", "not_recorded", "was asked more often than recorded")


def test_read_tape(recorded):
    path, _, r = recorded
    entries = gvla.read_tape(path)
    assert [e["kind"] for e in entries] == ["segmenter", "llm", "proposer"]
    assert [e["line"] for e in entries] == [1, 2, 3]
    for e in entries:
        assert e["v"] == 1 and len(e["key"]) == 16 and int(e["key"], 16) >= 0 and "response" in e
    seg, llm, prop = entries
    assert seg["request"] == dict(query=TASK, width=160, height=120)
    assert [s["label"] for s in seg["response"]] == [o["label"] for o in r["objects"]]
    assert llm["request"]["messages"][-1]["role"] == "user" and "green block" in llm["request"]["messages"][-1]["content"]
    assert len(prop["response"]) == r["grasp"]["candidates"]
    # The request as recorded asks the replaying LLM for the recorded text.
    req = llm["request"]
    options = {k: req[k] for k in ("temperature", "max_tokens", "stop", "seed") if k in req}
    got = gvla.ReplayingLLM(path).complete(req["messages"], options)
    assert got["text"] == llm["response"]["text"] and got["finish"] == llm["response"]["finish"]
    assert set(got) == {"text", "reasoning", "finish", "usage"}


def test_backends_called_directly(tmp_path):
    t = gvla.Tape.in_memory()
    segs = gvla.RecordingSegmenter(t).segment(SCENE["rgb"], TASK)
    assert len(segs) >= 1 and set(segs[0]) == {"label", "mask", "role", "score"}
    assert segs[0]["mask"].dtype == np.uint8 and segs[0]["mask"].shape == (120, 160)
    assert set(np.unique(segs[0]["mask"])) <= {0, 255}
    again = gvla.ReplayingSegmenter(t).segment(SCENE["rgb"], TASK)
    assert len(again) == len(segs)
    for a, b in zip(again, segs):
        assert (a["label"], a["role"], a["score"]) == (b["label"], b["role"], b["score"])
        np.testing.assert_array_equal(a["mask"], b["mask"])
    # Another image or query is another key.
    other = SCENE["rgb"].copy()
    other[0, 0, 0] ^= 1
    expect_error(gvla.BackendError, "not_recorded", gvla.ReplayingSegmenter(t).segment, other, TASK)
    expect_error(gvla.BackendError, "not_recorded", gvla.ReplayingSegmenter(t).segment, SCENE["rgb"], TASK + ".")
    msgs = [dict(role="system", content="You plan."), dict(role="user", content="lift it")]
    opts = dict(temperature=0.0, max_tokens=64, stop=["</ans>"], seed=3, constraint="none")
    text = gvla.RecordingLLM(t).complete(msgs, opts)["text"]
    assert gvla.ReplayingLLM(t).complete(msgs, opts)["text"] == text
    for changed in [dict(opts, seed=4), dict(opts, temperature=0.5), dict(opts, stop=[])]:
        expect_error(gvla.BackendError, "not_recorded", gvla.ReplayingLLM(t).complete, msgs, changed)


def expect_error(cls, code, fn, *args, **kw):
    with pytest.raises(cls) as e:
        fn(*args, **kw)
    assert e.value.code_name == code, e.value
    return e.value


def test_tape_file_errors(recorded, tmp_path):
    path, _, _ = recorded
    lines = path.read_text().splitlines(keepends=True)
    missing = tmp_path / "missing.jsonl"
    for fn in (gvla.Tape.load, gvla.read_tape, gvla.ReplayingLLM, gvla.ReplayingSegmenter, gvla.ReplayingProposer,
               gvla.ReplayingLocator):
        expect_error(gvla.CoreError, "io_error", fn, missing)
    expect_error(gvla.CoreError, "io_error", gvla.Tape.record, tmp_path / "no" / "dir" / "t.jsonl")
    # A corrupt line inside the tape: bad_format with the line number.
    corrupt = tmp_path / "corrupt.jsonl"
    corrupt.write_text(lines[0] + "{not json\n" + lines[2])
    e = expect_error(gvla.CoreError, "bad_format", gvla.Tape.load, corrupt)
    assert e.index == 2
    expect_error(gvla.CoreError, "bad_format", gvla.read_tape, corrupt)
    expect_error(gvla.CoreError, "bad_format", gvla.ReplayingLLM, corrupt)
    norecord = tmp_path / "norecord.jsonl"
    norecord.write_text('{"kind": "llm", "key": "00"}\n' + lines[1])
    assert expect_error(gvla.CoreError, "bad_format", gvla.Tape.load, norecord).index == 1
    newer = tmp_path / "newer.jsonl"
    newer.write_text(lines[0].replace('"v":1', '"v":2'))
    expect_error(gvla.CoreError, "bad_format", gvla.Tape.load, newer)
    # A truncated tape (a crash mid-write): the torn last line is skipped, its call is not recorded.
    text = "".join(lines)
    torn = tmp_path / "torn.jsonl"
    torn.write_text(text[: len(lines[0]) + len(lines[1]) + len(lines[2]) // 2])
    assert len(gvla.Tape.load(torn)) == 2 and [e["kind"] for e in gvla.read_tape(torn)] == ["segmenter", "llm"]
    r = run(segmenter=gvla.ReplayingSegmenter(torn), llm=gvla.ReplayingLLM(torn), proposer=gvla.ReplayingProposer(torn))
    assert_backend_failure(r, "grasp", "not_recorded", "was never recorded")
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert len(gvla.Tape.load(empty)) == 0 and gvla.read_tape(empty) == []


def test_recorded_errors_and_bad_responses_replay_as_errors(recorded, tmp_path):
    path, _, _ = recorded
    seg, llm, prop = [json.loads(x) for x in path.read_text().splitlines()]
    names = gvla._error_code_names()["gvla.backend"]
    timeout = next(code for code, name in names.items() if name == "timeout")
    failing = dict(llm)
    del failing["response"]
    failing["error"] = dict(category="gvla.backend", value=timeout, message="the server took too long")
    foreign = dict(failing, error=dict(category="somebody.else", value=7, message="no"))
    bad_mask = json.loads(json.dumps(seg))
    bad_mask["response"][0]["mask"] = [160, 120, 0, 5]   # runs that do not cover the mask
    bad_pose = dict(prop, response=[dict(T_world_grasp=[1.0, 0.0], width_m=0.05)])
    t = tmp_path / "errors.jsonl"
    t.write_text("".join(json.dumps(x) + "\n" for x in (failing, foreign, bad_mask, bad_pose)))
    e = expect_error(gvla.BackendError, "timeout", gvla.ReplayingLLM(t).complete, llm["request"]["messages"],
                     {k: llm["request"][k] for k in ("temperature", "max_tokens", "stop", "seed") if k in llm["request"]})
    assert e.message == "the server took too long"
    r = run(segmenter=gvla.ReplayingSegmenter(t))
    assert_backend_failure(r, "perceive", "bad_response", "recorded mask runs do not cover the mask")
    expect_error(gvla.BackendError, "bad_response", gvla.ReplayingSegmenter(t).segment, SCENE["rgb"], TASK)
    # In the pipeline: the first LLM request replays the timeout, the second the foreign error.
    tape = gvla.Tape.load(t)
    replay = gvla.ReplayingLLM(tape)
    req = llm["request"]
    opts = {k: req[k] for k in ("temperature", "max_tokens", "stop", "seed") if k in req}
    expect_error(gvla.BackendError, "timeout", replay.complete, req["messages"], opts)
    e = expect_error(gvla.BackendError, "internal", replay.complete, req["messages"], opts)
    assert "somebody.else" in e.message
    expect_error(gvla.BackendError, "not_recorded", replay.complete, req["messages"], opts)
    # The proposer's bad pose, through run_pipeline with the recorded segments and plan.
    ok = gvla.Tape.load(path)
    r = run(segmenter=gvla.ReplayingSegmenter(ok), llm=gvla.ReplayingLLM(ok), proposer=gvla.ReplayingProposer(t))
    assert_backend_failure(r, "grasp", "bad_response", "recorded candidate has no 4x4 pose")


def test_bad_arguments(recorded):
    path, _, _ = recorded
    llm, seg, prop = gvla.ReplayingLLM(path), gvla.ReplayingSegmenter(path), gvla.ReplayingProposer(path)
    with pytest.raises(TypeError):
        llm.complete("hello", None)
    with pytest.raises(TypeError):
        llm.complete(["hello"], None)
    with pytest.raises(ValueError, match="role must be"):
        llm.complete([dict(role="robot", content="x")], None)
    with pytest.raises(ValueError, match="needs 'role' and 'content'"):
        llm.complete([dict(role="user")], None)
    with pytest.raises(ValueError, match="unknown message key"):
        llm.complete([dict(role="user", content="x", name="me")], None)
    with pytest.raises(ValueError, match="unknown completion option 'top_p'"):
        llm.complete([dict(role="user", content="x")], dict(top_p=0.9))
    with pytest.raises(ValueError, match="keyed by its grammar or schema"):
        llm.complete([dict(role="user", content="x")], dict(constraint="gbnf"))
    with pytest.raises(ValueError, match="constraint"):
        llm.complete([dict(role="user", content="x")], dict(constraint="regex"))
    with pytest.raises(TypeError):
        llm.complete([dict(role="user", content="x")], dict(max_tokens="many"))
    with pytest.raises(TypeError):
        seg.segment(SCENE["rgb"].astype(np.float32), TASK)
    with pytest.raises(ValueError):
        seg.segment(SCENE["rgb"][..., :2].copy(), TASK)
    with pytest.raises(ValueError):
        seg.segment(SCENE["rgb"][:, ::-1], TASK)
    q = dict(object_cloud_world=np.zeros((4, 3), np.float32), scene_cloud_world=np.zeros((8, 3), np.float32),
             object_points_world=np.zeros((2, 3)), object_centre_world=(0.0, 0.0, 0.0), camera=SCENE["camera"])
    expect_error(gvla.BackendError, "not_recorded", prop.propose, q)
    with pytest.raises(ValueError, match="unknown query key"):
        prop.propose(dict(q, depth=None))
    missing = dict(q)
    del missing["camera"]
    with pytest.raises(ValueError, match="needs 'camera'"):
        prop.propose(missing)
    with pytest.raises(TypeError):
        prop.propose(dict(q, object_cloud_world=np.zeros((4, 3))))
    with pytest.raises(TypeError):
        prop.propose(dict(q, camera="cam"))
    with pytest.raises(TypeError, match="recording gvla.Tape"):
        gvla.RecordingLLM(path)
    with pytest.raises(TypeError, match="recording gvla.Tape"):
        gvla.RecordingSegmenter(gvla.Tape.load(path))
    with pytest.raises(TypeError):
        gvla.ReplayingLLM(42)


def cli():
    p = pathlib.Path(gvla.__file__).resolve().parent.parent / "bin" / "gvla"
    return p if p.exists() else None


@pytest.mark.skipif(cli() is None, reason="the gvla CLI is not built next to the module (target gvla_cli)")
def test_a_tape_the_cli_recorded_replays_in_python(tmp_path):
    """`gvla demo --points ... --record-vlm` records the locator's answer keyed by the image it saw."""
    tape = tmp_path / "vlm.jsonl"
    subprocess.run([str(cli()), "demo", "--width", "160", "--height", "120", "--points", "green block=80,60;84,62",
                    "--record-vlm", str(tape), "--no-files", "--json"], check=True, capture_output=True, cwd=tmp_path)
    (entry,) = gvla.read_tape(tape)
    assert entry["kind"] == "locator" and entry["request"]["width"] == 160
    answer = gvla.ReplayingLocator(tape).locate_objects(SCENE["rgb"], entry["request"]["instruction"])
    (obj,) = answer["objects"]
    (want,) = entry["response"]["objects"]
    assert obj["label"] == want["label"] == "green block" and obj["role"] == "target"
    np.testing.assert_array_equal(obj["points_n"], np.array(want["points_n"]))
    assert obj["points_n"].shape == (2, 2) and obj["negatives_n"].shape == (0, 2)
    # Pixels (origin top-left) to normalised (origin bottom-left), as the CLI documents.
    np.testing.assert_allclose(obj["points_n"][0], [(80 + 0.5) / 160, 1 - (60 + 0.5) / 120])
    assert answer["warnings"] == [] and answer["texts"] == []
    expect_error(gvla.BackendError, "not_recorded", gvla.ReplayingLocator(tape).locate_objects, SCENE["rgb"], "another task")
