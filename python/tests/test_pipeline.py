# SPDX-License-Identifier: Apache-2.0
"""The pipeline with Python backends on the built-in scene: a Python segmenter, LLM and grasp
proposer end to end; an exception in a backend is that stage's failure in the report."""
import re
import threading

import numpy as np
import pytest

import gvla

SCENE = gvla.synthetic_scene("tabletop", width=320, height=240)
LABELS = SCENE["labels"]


class Segmenter:
    """The scene's own labels as the model's masks (green block = target, red mat = goal)."""

    def __init__(self):
        self.queries = []

    def segment(self, rgb, query):
        assert rgb.shape == (240, 320, 3) and rgb.dtype == np.uint8
        np.testing.assert_array_equal(rgb, SCENE["rgb"])
        self.queries.append(query)
        return [dict(label="green block", mask=LABELS == 1, role="target", score=0.9),
                ("red mat", (LABELS == 2).astype(np.uint8), "other")]


class LLM:
    """Above the target, down to it, Grasp, lift: read from the prompt's target line."""

    def __init__(self):
        self.calls = 0
        self.threads = set()

    def complete(self, messages, options):
        self.calls += 1
        self.threads.add(threading.get_ident())
        assert [m["role"] for m in messages][-1] == "user" and isinstance(options, dict)
        m = re.search(r"\(target\), \(([-\d.]+), ([-\d.]+), ([-\d.]+)\)", messages[-1]["content"])
        x, y, z = map(float, m.groups())
        return (f"<ans>[({x:.3f}, {y:.3f}, {min(z + 0.2, 1):.3f}), ({x:.3f}, {y:.3f}, {z:.3f}), "
                f"<action>Grasp</action>, ({x:.3f}, {y:.3f}, {min(z + 0.3, 1):.3f})]</ans>")


class TopDownProposer:
    """One grasp straight down (approach -z) at the object's centre."""

    def __init__(self):
        self.query = None

    def propose(self, q):
        self.query = q
        c = np.array(q["object_centre_world"])
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T[:3, 3] = c
        return T[None], np.array([0.06]), np.array([0.8])


def run(**kw):
    args = dict(segmenter=Segmenter(), llm=LLM())
    args.update(kw)
    return gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], "lift the green block", **args)


def test_python_segmenter_and_llm_with_the_antipodal_proposer():
    seg, llm = Segmenter(), LLM()
    r = run(segmenter=seg, llm=llm)
    assert r["ok"] and r["failure"] is None and r["failed_stage"] is None
    assert seg.queries == ["lift the green block"] and llm.calls == 1
    assert r["target"] == "green block" and [o["label"] for o in r["objects"]] == ["green block", "red mat"]
    assert [s["kind"] for s in r["path"]] == ["point", "point", "action", "point"] and r["path"][2]["action"] == "Grasp"
    kinds = [w["kind"] for w in r["trajectory"]]
    assert "grasp" in kinds and "close" in kinds
    chosen = r["grasp"]["chosen"]
    centre = np.array(SCENE["objects"][0]["centre_world"])
    assert np.linalg.norm(chosen["T_world_grasp"][:2, 3] - centre[:2]) < 0.03
    assert r["grasp"]["counts"]["accepted"] >= 1
    assert set(r["timings"]) >= {"perceive", "lift", "plan", "grasp", "assemble"}


def test_python_proposer():
    prop = TopDownProposer()
    r = run(proposer=prop)
    assert r["ok"], r["failure"]
    q = prop.query
    assert q["object_cloud_world"].dtype == np.float32 and q["object_cloud_world"].shape[1] == 3
    assert len(q["scene_cloud_world"]) > len(q["object_cloud_world"]) > 20
    assert isinstance(q["camera"], gvla.Camera)
    assert r["grasp"]["candidates"] == 1 and r["grasp"]["chosen"]["width_m"] == 0.06
    np.testing.assert_allclose(r["grasp"]["chosen"]["T_world_grasp"][:3, 3], q["object_centre_world"])


def test_uint16_depth_and_a_workspace():
    r = gvla.run_pipeline(SCENE["rgb"], SCENE["depth_mm"], SCENE["camera"], "lift the green block",
                          segmenter=Segmenter(), llm=LLM(), depth_scale=1000.0,
                          workspace_lo=np.array([-0.4, -0.4, 0.0]), workspace_hi=np.array([0.4, 0.4, 0.5]))
    assert r["ok"], r["failure"]


class Raises:
    def __init__(self, method):
        setattr(self, method, self.boom)

    def boom(self, *args):
        raise ZeroDivisionError("the model fell over")


@pytest.mark.parametrize("which, method, stage", [("segmenter", "segment", "perceive"), ("llm", "complete", "plan"),
                                                  ("proposer", "propose", "grasp")])
def test_an_exception_in_a_backend_is_that_stages_failure(which, method, stage):
    r = run(**{which: Raises(method)})
    assert not r["ok"] and r["failed_stage"] == stage
    f = r["failure"]
    assert (f["category"], f["code_name"], f["stage"]) == ("gvla.backend", "internal", stage)
    assert "ZeroDivisionError" in f["message"] and "the model fell over" in f["message"]
    assert f"Python {method}() raised" in f["message"]


class BadSegmenter:
    def __init__(self, result):
        self.result = result

    def segment(self, rgb, query):
        return self.result


@pytest.mark.parametrize("result, text", [
    (42, "not iterable"),
    ([("green block", (LABELS == 1).astype(np.float32))], "dtype"),
    ([("green block",)], "(label, mask"),
    ([("green block", LABELS == 1, "pet")], "role"),
    ([dict(label="green block")], "mask"),
    ([("green block", (LABELS == 1)[::-1])], "ascontiguousarray"),
])
def test_bad_backend_results_are_failures_not_crashes(result, text):
    r = run(segmenter=BadSegmenter(result))
    assert not r["ok"] and r["failed_stage"] == "perceive"
    assert text in r["failure"]["message"]


def test_a_mask_of_the_wrong_size_is_the_perception_error():
    r = run(segmenter=BadSegmenter([("green block", np.ones((10, 10), np.uint8))]))
    assert not r["ok"] and r["failed_stage"] == "perceive" and r["failure"]["category"] != "gvla.backend"


class BadLLM:
    def complete(self, messages, options):
        return 7


def test_a_non_text_completion_is_the_plan_failure():
    r = run(llm=BadLLM())
    assert not r["ok"] and r["failed_stage"] == "plan" and r["failure"]["code_name"] == "internal"


def test_bad_arguments():
    with pytest.raises(TypeError):
        run(segmenter=object())
    with pytest.raises(TypeError):
        run(llm=object())
    with pytest.raises(TypeError):
        run(proposer=object())
    with pytest.raises(TypeError):
        gvla.run_pipeline(SCENE["rgb"].astype(np.float32), SCENE["depth"], SCENE["camera"], "x",
                          segmenter=Segmenter(), llm=LLM())
    with pytest.raises(ValueError):
        gvla.run_pipeline(SCENE["rgb"][:, :, :2].copy(), SCENE["depth"], SCENE["camera"], "x",
                          segmenter=Segmenter(), llm=LLM())
    with pytest.raises(ValueError):
        run(workspace_lo=np.zeros(3))
    with pytest.raises(gvla.CoreError):
        run(workspace_lo=np.ones(3), workspace_hi=np.zeros(3))
    with pytest.raises(ValueError, match="knowledge_k needs a retriever"):
        run(knowledge_k=3)
    assert run(knowledge_k=0)["ok"]


def test_a_frame_that_does_not_match_the_camera_fails_validation():
    r = gvla.run_pipeline(SCENE["rgb"][:, :300].copy(), SCENE["depth"], SCENE["camera"], "x",
                          segmenter=Segmenter(), llm=LLM())
    assert r["failed_stage"] == "validate" and r["failure"]["code_name"] == "shape_mismatch"


def test_other_python_threads_run_during_the_cpp_stages():
    """The GIL is released in the C++ stages: between the segmenter's return and the LLM's call
    (the lift stage, C++ only) a spinning Python thread keeps counting. The lift stage is given
    a 1280x720 frame and 12 objects, so it lasts a few milliseconds even on a fast machine:
    time for the spinner to be scheduled while the test suite runs two tests at once."""
    big = gvla.synthetic_scene("tabletop", width=1280, height=720)
    ticks = [0]
    stop = threading.Event()
    marks = {}

    def spin():
        while not stop.is_set():
            ticks[0] += 1

    class Seg:
        def segment(self, rgb, query):
            marks["segmented"] = ticks[0]
            block = big["labels"] == 1
            return [("green block", block, "target")] + [("green block %d" % i, block, "other") for i in range(11)]

    class MarkLLM(LLM):
        def complete(self, messages, options):
            marks["planning"] = ticks[0]
            return super().complete(messages, options)

    t = threading.Thread(target=spin)
    t.start()
    try:
        r = gvla.run_pipeline(big["rgb"], big["depth"], big["camera"], "lift the green block", segmenter=Seg(),
                              llm=MarkLLM())
    finally:
        stop.set()
        t.join()
    assert r["ok"], r["failure"]
    assert marks["planning"] - marks["segmented"] > 1000, (marks, r["timings"])


def test_concurrent_branches_call_the_backends_from_two_threads():
    class ThreadLLM(LLM):
        pass

    class ThreadProposer(TopDownProposer):
        def propose(self, q):
            self.thread = threading.get_ident()
            return super().propose(q)

    llm, prop = ThreadLLM(), ThreadProposer()
    r = run(llm=llm, proposer=prop, concurrent_branches=True)
    assert r["ok"], r["failure"]
    assert prop.thread != threading.get_ident()          # the grasp branch's thread
    sequential = run(proposer=TopDownProposer())
    np.testing.assert_array_equal(r["grasp"]["chosen"]["T_world_grasp"], sequential["grasp"]["chosen"]["T_world_grasp"])
    assert r["path"] == sequential["path"]
    r = run(proposer=Raises("propose"), concurrent_branches=True)
    assert r["failed_stage"] == "grasp" and "ZeroDivisionError" in r["failure"]["message"]


TASK = "pick up the green block and put it on the red mat"


def test_the_embedded_defaults_run_the_demo():
    """segmenter=None, llm=None: gvla's colour segmenter and template LLM (the CLI's demo)."""
    r = gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], TASK)
    assert r["ok"], r["failure"]
    assert [(o["label"], o["role"]) for o in r["objects"]] == [("green block", "target"), ("red mat", "other")]
    actions = [s["action"] for s in r["path"] if s["kind"] == "action"]
    assert actions == ["Grasp", "Open Gripper"]
    release = np.array([s["p_world"] for s in r["path"] if s["kind"] == "point"][-2])
    T = SCENE["objects"][1]["T_world_object"]               # the red mat, 0.16 x 0.12 m
    local = T[:3, :3].T @ (release - T[:3, 3])
    assert abs(local[0]) < 0.08 and abs(local[1]) < 0.06


def test_python_backends_mixed_with_the_defaults():
    seg_only = gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], TASK, segmenter=Segmenter())
    assert seg_only["ok"], seg_only["failure"]
    llm = LLM()
    llm_only = gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], TASK, llm=llm)
    assert llm_only["ok"], llm_only["failure"]
    assert llm.calls == 1 and llm_only["target"] == "green block"


def test_pipeline_gripper():
    narrow = dict(gvla.panda_gripper(), max_opening_m=0.01)       # narrower than the block
    r = run(gripper=narrow)
    assert not r["ok"] and r["failed_stage"] == "grasp"
    with pytest.raises(gvla.GraspError) as e:             # checked before the run
        run(gripper=dict(finger_width_m=0.0))
    assert e.value.code_name == "invalid_gripper"
    with pytest.raises(ValueError):
        run(gripper=dict(fingers=2))


class Interrupting:
    def __init__(self, exc):
        self.exc = exc

    def segment(self, rgb, query):
        raise self.exc


@pytest.mark.parametrize("exc", [KeyboardInterrupt, SystemExit])
def test_ctrl_c_in_a_backend_stops_the_caller(exc):
    # Not a backend failure in the report: the exception reaches the caller once the run stops.
    with pytest.raises(exc):
        run(segmenter=Interrupting(exc()))
    assert run()["ok"]  # and the next run is not affected


def test_a_segment_score_that_is_not_finite_is_refused():
    r = run(segmenter=BadSegmenter([dict(label="green block", mask=LABELS == 1, score=float("nan"))]))
    assert not r["ok"] and r["failure"]["code_name"] == "invalid_argument" and "score" in r["failure"]["message"], r["failure"]
