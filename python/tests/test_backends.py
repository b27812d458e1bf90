# SPDX-License-Identifier: Apache-2.0
"""run_pipeline's other plug-in points from Python: the point front end (a VLM answering points,
a SAM-like predictor, the embedded region grower), a click refiner with an interactive
segmenter, a knowledge retriever (and learning into it), proposers in the GraspNet and
Contact-GraspNet conventions in the camera frame, and the occluded-space test of the filter."""
import functools
import re

import numpy as np
import pytest

import gvla

SCENE = gvla.synthetic_scene("tabletop", width=320, height=240)
LABELS = SCENE["labels"]
H, W = LABELS.shape
INSTRUCTION = "lift the green block"


@functools.lru_cache(maxsize=None)
def interior_pixel(label):
    """The pixel of the label farthest from its border (brute force over the mask's
    neighbourhood: the nearest other pixel is within the object's bounding box grown by 1)."""
    ys, xs = np.nonzero(LABELS == label)
    y0, y1, x0, x1 = max(ys.min() - 1, 0), ys.max() + 2, max(xs.min() - 1, 0), xs.max() + 2
    sub = LABELS[y0:y1, x0:x1]
    by, bx = np.nonzero(sub != label)
    by, bx = by + y0, bx + x0
    d = ((ys[:, None] - by[None, :]) ** 2 + (xs[:, None] - bx[None, :]) ** 2).min(axis=1)
    i = int(np.argmax(d))
    return float(xs[i]), float(ys[i])


def normalised(px):
    """Pixel (u, v) to the ASM convention: [0, 1], origin bottom-left (pixel centres)."""
    u, v = px
    return (u + 0.5) / W, 1.0 - (v + 0.5) / H


class LLM:
    """Above the target, down to it, Grasp, lift; records the prompts it saw."""

    def __init__(self):
        self.prompts = []

    def complete(self, messages, options):
        self.prompts.append("\n".join(m["content"] for m in messages))
        m = re.search(r"\(target\), \(([-\d.]+), ([-\d.]+), ([-\d.]+)\)", messages[-1]["content"])
        if m is None:  # the judge or the extractor of learn=True
            return self.learn_answer(messages[-1]["content"])
        x, y, z = map(float, m.groups())
        return (f"<ans>[({x:.3f}, {y:.3f}, {min(z + 0.2, 1):.3f}), ({x:.3f}, {y:.3f}, {z:.3f}), "
                f"<action>Grasp</action>, ({x:.3f}, {y:.3f}, {min(z + 0.3, 1):.3f})]</ans>")

    @staticmethod
    def learn_answer(prompt):
        if "Did the robot achieve the task?" in prompt:
            return "Thoughts: the block was lifted.\nStatus: success"
        return ("# Memory Item 1\n## Title Approach from above\n## Description Come down on the block vertically.\n"
                "## Content A vertical approach keeps the fingers clear of the mat.\n")


def run(**kw):
    args = dict(llm=LLM())
    args.update(kw)
    return gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], INSTRUCTION, **args)


def iou(a, b):
    a, b = a != 0, b != 0
    return (a & b).sum() / max((a | b).sum(), 1)


# ----- The point front end -------------------------------------------------------------

class TextLocator:
    """A VLM answering the ASM format: the block, then the mat."""

    def __init__(self):
        self.calls = []

    def locate_objects(self, rgb, instruction):
        assert rgb.shape == (H, W, 3)
        self.calls.append(instruction)
        (bu, bv), (mu, mv) = normalised(interior_pixel(1)), normalised(interior_pixel(2))
        return f'<ans>[["green block", ({bu:.4f}, {bv:.4f})], ["red mat", ({mu:.4f}, {mv:.4f})]]</ans>'


class LabelPredictor:
    """SAM's interface: the label under the first positive click as one mask (multimask: three,
    the best second), scores as an array; records the prompts."""

    def __init__(self):
        self.prompts = []
        self.frames = []

    def predict(self, frame, prompt):
        self.frames.append(frame)
        self.prompts.append(prompt)
        pos = prompt["point_coords"][prompt["point_labels"] == 1][0]
        mask = LABELS == LABELS[int(round(pos[1])), int(round(pos[0]))]
        if prompt["multimask_output"]:
            return np.stack([np.zeros_like(mask), mask, mask & (np.arange(W)[None, :] < pos[0])]), np.array([0.1, 0.9, 0.5]), None
        return mask[None], np.array([0.95]), None


def test_a_python_vlm_and_a_sam_like_predictor():
    loc, pred = TextLocator(), LabelPredictor()
    r = run(locator=loc, predictor=pred)
    assert r["ok"], r["failure"]
    assert loc.calls == [INSTRUCTION] and r["target"] == "green block"
    assert [o["label"] for o in r["objects"]] == ["green block", "red mat"]
    segs = r["perception"]["segments"]
    assert iou(segs[0]["mask"], LABELS == 1) == 1.0 and iou(segs[1]["mask"], LABELS == 2) == 1.0
    assert r["perception"]["texts"] and "green block" in r["perception"]["texts"][0]
    # The prompt: SAM's names and dtypes; the block's click first, the mat's as a negative.
    p = pred.prompts[0]
    assert p["point_coords"].dtype == np.float64 and p["point_coords"].shape[1] == 2
    assert p["point_labels"].dtype == np.int32 and list(p["point_labels"]) == [1, 0]
    np.testing.assert_allclose(p["point_coords"][0], interior_pixel(1), atol=0.51)
    assert p["mask_input"] is None and p["multimask_output"] is False
    f = pred.frames[0]
    assert f["depth_m"].dtype == np.float32 and f["depth_m"].shape == (H, W) and isinstance(f["camera"], gvla.Camera)
    np.testing.assert_array_equal(f["rgb"], SCENE["rgb"])
    located = r["perception"]["located"][0]
    np.testing.assert_allclose(located["points_px"][0], interior_pixel(1), atol=0.51)


def test_multimask_keeps_the_best_scored_mask():
    r = run(locator=TextLocator(), predictor=LabelPredictor(), multimask=True)
    assert r["ok"], r["failure"]
    assert iou(r["perception"]["segments"][0]["mask"], LABELS == 1) == 1.0


class DictLocator:
    def locate_objects(self, rgb, instruction):
        return [dict(label="green block", points_n=[normalised(interior_pixel(1))]),
                dict(label="red mat", points_n=np.array([normalised(interior_pixel(2))]), role="other")]


def test_a_locator_answering_dicts_and_the_embedded_region_grower():
    r = run(locator=DictLocator())
    assert r["ok"], r["failure"]
    assert r["target"] == "green block"
    # The weight-free predictor on the synthetic scene: the block's mask is close to its label.
    assert iou(r["perception"]["segments"][0]["mask"], LABELS == 1) > 0.8


class ZoomLocator(DictLocator):
    def __init__(self):
        self.crops = []

    def locate(self, rgb, query):
        self.crops.append(rgb.shape)
        return [(0.5, 0.5)]


def test_zoom_calls_the_locators_locate_on_crops():
    loc = ZoomLocator()
    r = run(locator=loc, zoom=True)
    assert r["ok"], r["failure"]
    assert loc.crops and all(h < H and w < W for h, w, _ in loc.crops)


@pytest.mark.parametrize("answer, category, code", [
    ("no points at all", "gvla.parse", "no_answer_block"),
    ([], "gvla.perception", "no_points"),
    ([dict(label="green block", points_n=[(1.5, 0.5)])], "gvla.perception", "bad_feedback"),
])
def test_bad_locator_answers_are_the_perceive_failure(answer, category, code):
    class L:
        def locate_objects(self, rgb, instruction):
            return answer
    r = run(locator=L())
    assert not r["ok"] and r["failed_stage"] == "perceive"
    assert (r["failure"]["category"], r["failure"]["code_name"]) == (category, code), r["failure"]


@pytest.mark.parametrize("answer, text", [
    ((np.ones((2, H, W), bool), np.array([0.5])), "2 masks and 1 scores"),
    ((np.ones((H, W), np.float32), np.array([0.5])), "dtype"),
    ((np.ones((1, 3, 3), bool), np.array([0.5])), ""),
    (np.ones((H, W), bool), ""),
])
def test_bad_predictor_answers_are_the_perceive_failure(answer, text):
    class P:
        def predict(self, frame, prompt):
            return answer
    r = run(locator=DictLocator(), predictor=P())
    assert not r["ok"] and r["failed_stage"] == "perceive"
    assert text in r["failure"]["message"]


def test_a_misspelt_key_in_a_backends_dict_is_an_error_not_ignored():
    class L:
        def locate_objects(self, rgb, instruction):
            return [dict(label="green block", points_n=[normalised(interior_pixel(1))], negatives=[(0.1, 0.1)])]
    r = run(locator=L())
    assert not r["ok"] and r["failed_stage"] == "perceive"
    assert "unknown located object key 'negatives'" in r["failure"]["message"], r["failure"]
    assert "negatives_n" in r["failure"]["message"]

    class S:
        def segment(self, rgb, query):
            return [dict(label="green block", mask=LABELS == 1, roles="target")]
    r = run(segmenter=S())
    assert not r["ok"] and "unknown segment key 'roles'" in r["failure"]["message"], r["failure"]

    class Chat(LLM):
        def complete(self, messages, options):
            return dict(txt=super().complete(messages, options))
    r = run(llm=Chat())
    assert not r["ok"] and "unknown complete() result key 'txt'" in r["failure"]["message"], r["failure"]

    class Critic:
        def refine(self, rgb, query, segment, history):
            return dict(click=[(1.0, 1.0, False)])
    r = run(segmenter=SloppySegmenter(), refiner=Critic())
    ref = r["perception"]["refinement"][0]
    assert ref["stop"] == "refiner_error" and "unknown refine() result key 'click'" in ref["stop_error"]["message"]


def test_an_llm_dict_with_reasoning_none_is_read():
    class Chat(LLM):
        def complete(self, messages, options):
            return dict(text=super().complete(messages, options), reasoning=None, finish="stop", usage={})
    r = run(llm=Chat())
    assert r["ok"], r["failure"]


def test_front_end_argument_errors():
    with pytest.raises(ValueError, match="not both"):
        run(locator=DictLocator(), segmenter=SloppySegmenter())
    with pytest.raises(ValueError, match="needs a locator"):
        run(predictor=LabelPredictor())
    with pytest.raises(TypeError, match="locate_objects"):
        run(locator=object())
    with pytest.raises(TypeError, match="predict"):
        run(locator=DictLocator(), predictor=object())
    with pytest.raises(TypeError, match="zoom=True needs"):
        run(locator=DictLocator(), zoom=True)


# ----- Click refinement ----------------------------------------------------------------

class SloppySegmenter:
    """First answer: the block and the mat merged; re-segmenting keeps the label under the
    positive clicks that no negative click hits."""

    def __init__(self):
        self.resegments = []

    def segment(self, rgb, query):
        return [("green block", (LABELS == 1) | (LABELS == 2), "target"), ("red mat", LABELS == 2, "other")]

    def resegment(self, rgb, query, clicks, previous):
        self.resegments.append((list(clicks), previous))
        neg = {LABELS[int(v), int(u)] for u, v, positive in clicks if not positive}
        keep = np.isin(LABELS, [1, 2]) & ~np.isin(LABELS, list(neg))
        return dict(label="green block", mask=keep, role="target", score=0.9)


class MatCritic:
    """A negative click on the mat while the segment covers it."""

    def __init__(self):
        self.seen = []

    def refine(self, rgb, query, segment, history):
        self.seen.append((segment["label"], len(history)))
        u, v = interior_pixel(2)
        if segment["label"] == "green block" and segment["mask"][int(v), int(u)]:
            return dict(clicks=[(u, v, False)])
        return None


def test_a_refiner_with_an_interactive_segmenter():
    seg, critic = SloppySegmenter(), MatCritic()
    r = run(segmenter=seg, refiner=critic)
    assert r["ok"], r["failure"]
    assert iou(r["perception"]["segments"][0]["mask"], LABELS == 1) == 1.0
    clicks, previous = seg.resegments[0]
    assert clicks[-1][2] is False and previous.shape == (H, W) and previous.dtype == np.uint8
    ref = r["perception"]["refinement"]
    assert ref[0]["resegmentations"] == 1 and ref[0]["stop"] == "converged"


def test_refine_iterations_caps_the_refiner():
    class Never:
        def refine(self, rgb, query, segment, history):
            return [(1.0, 1.0, False)]
    r = run(segmenter=SloppySegmenter(), refiner=Never(), refine_iterations=2)
    assert r["perception"]["refinement"][0]["iterations"] == 2
    assert r["perception"]["refinement"][0]["stop"] == "iteration_limit"


def test_a_refiner_needs_an_interactive_segmenter():
    class Plain:
        def segment(self, rgb, query):
            return []
    with pytest.raises(TypeError, match="resegment"):
        run(segmenter=Plain(), refiner=MatCritic())
    with pytest.raises(TypeError, match="resegment"):
        run(refiner=MatCritic())  # gvla's colour segmenter does not re-segment


def test_a_refiner_that_raises_keeps_the_last_mask():
    class Boom:
        def refine(self, *args):
            raise RuntimeError("critic down")
    r = run(segmenter=SloppySegmenter(), refiner=Boom())
    ref = r["perception"]["refinement"][0]
    assert ref["stop"] == "refiner_error" and "critic down" in ref["stop_error"]["message"]


# ----- Knowledge -----------------------------------------------------------------------

class DictBank:
    """A retriever in plain Python: every item scores 1 - rank / 10; add() keeps the item."""

    def __init__(self, items):
        self.items = list(items)
        self.queries = []

    def retrieve(self, query, k):
        self.queries.append((query, k))
        return [dict(item, score=1.0 - i / 10) for i, item in enumerate(self.items[:k])]

    def add(self, item):
        self.items.append(item)
        return dict(id=item["id"] or f"item-{len(self.items)}", action="added")


ITEM = dict(title="Grip blocks low", description="Close the fingers below the block's middle.",
            content="Blocks slip when they are gripped at the top edge.", outcome="success",
            source_task="lift the red block", tags=["blocks"])


def test_a_python_retriever_reaches_the_prompt():
    bank, llm = DictBank([ITEM]), LLM()
    r = run(retriever=bank, llm=llm, knowledge_k=2)
    assert r["ok"], r["failure"]
    assert bank.queries == [(INSTRUCTION, 2)]
    assert "Blocks slip when they are gripped at the top edge." in llm.prompts[0]
    assert [k["title"] for k in r["knowledge"]] == ["Grip blocks low"] and r["knowledge"][0]["score"] == 1.0


def test_learn_adds_the_extracted_items_to_the_retriever():
    bank = DictBank([])
    r = run(retriever=bank, learn=True)
    assert r["ok"], r["failure"]
    learned = r["learned"]
    assert learned is not None and learned["status"] == "success"
    assert [a["action"] for a in learned["added"]] == ["added"] * len(learned["items"]) and learned["items"]
    assert bank.items[0]["title"] == learned["items"][0]["title"] and bank.items[0]["source_task"] == INSTRUCTION


@pytest.mark.parametrize("answer", [[dict(title="x", colour="red")], [dict(title="x", outcome="meh")], 5, [5]])
def test_bad_retriever_answers_are_the_retrieve_failure(answer):
    class R(DictBank):
        def retrieve(self, query, k):
            return answer
    r = run(retriever=R([]))
    assert not r["ok"] and r["failed_stage"] == "retrieve" and r["failure"]["category"] == "gvla.backend"


def test_a_misspelt_key_in_add_results_is_not_ignored():
    class R(DictBank):
        def add(self, item):
            return dict(id="x", actions="skipped")
    r = run(retriever=R([]), learn=True)
    assert not r["ok"] and r["failed_stage"] == "learn", r["failure"]
    assert "unknown add() result key 'actions' (known: id, action)" in r["failure"]["message"]
    long_key = "k" * 1000 + "é"
    class Long(DictBank):
        def retrieve(self, query, k):
            return [{"title": "t", long_key: 1}]
    r = run(retriever=Long([]))
    assert not r["ok"] and len(r["failure"]["message"]) < 400, r["failure"]["message"][:100]
    assert "(known: id, title," in r["failure"]["message"]


def test_retriever_argument_errors():
    class NoAdd:
        def retrieve(self, q, k):
            return []
    with pytest.raises(TypeError, match="add"):
        run(retriever=NoAdd())
    with pytest.raises(ValueError, match="learn=True needs a retriever"):
        run(learn=True)


# ----- Proposers in other conventions and frames ---------------------------------------

def top_down_world(q):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = q["object_centre_world"]
    return T


def camera_pose():
    return SCENE["camera"].T_world_camera


class GraspNetCameraProposer:
    """graspnet-baseline's answer: (N, 17) rows in the camera frame, with one broken row."""
    convention = "graspnet"
    frame = "camera"

    def __init__(self):
        self.query = None

    def propose(self, q):
        self.query = q
        T_cam = np.linalg.inv(camera_pose()) @ top_down_world(q)
        rows = gvla.candidates_from_poses(T_cam[None], np.array([0.06]), np.array([0.7]),
                                            convention="canonical").to_graspnet(depth_m=0.03)
        bad = rows.copy()
        bad[0, 4:13] = [1, 0, 0, 0, 1, 0, 0, 0, 2]  # not a rotation
        return np.vstack([bad, rows])


def test_graspnet_rows_in_the_camera_frame():
    prop = GraspNetCameraProposer()
    r = run(segmenter=None, locator=DictLocator(), proposer=prop)
    assert r["ok"], r["failure"]
    g = r["grasp"]
    assert g["candidates"] == 1 and g["counts"]["invalid"] == 1 and g["chosen"]["index"] == 0
    np.testing.assert_allclose(g["chosen"]["T_world_grasp"], top_down_world(prop.query), atol=1e-9)
    q = prop.query
    assert q["target_label"] == "green block" and q["target_mask"].shape == (H, W)
    assert q["depth_m"].dtype == np.float32 and q["target_pixels"].dtype == np.uint32 and len(q["target_pixels"]) > 20


class ContactGraspNetCameraProposer:
    convention = "contact_graspnet"
    frame = "camera"

    def __init__(self):
        self.query = None

    def propose(self, q):
        self.query = q
        T_cam = np.linalg.inv(camera_pose()) @ top_down_world(q)
        hand = gvla.candidates_from_poses(T_cam[None], np.array([0.06]), convention="canonical").to_contact_graspnet()
        return hand, np.array([0.06]), np.array([0.9])


def test_contact_graspnet_poses_in_the_camera_frame():
    prop = ContactGraspNetCameraProposer()
    r = run(locator=DictLocator(), proposer=prop)
    assert r["ok"], r["failure"]
    np.testing.assert_allclose(r["grasp"]["chosen"]["T_world_grasp"], top_down_world(prop.query), atol=1e-9)


def test_canonical_poses_declared_as_graspnet_are_refused():
    class Wrong:
        convention = "graspnet"

        def propose(self, q):
            return np.zeros((0, 17))  # no rows: not refused, just no candidate
    r = run(locator=DictLocator(), proposer=Wrong())
    assert r["failed_stage"] == "grasp" and r["failure"]["code_name"] == "no_candidates"

    class ZeroDepth:
        convention = "graspnet"

        def propose(self, q):
            rows = gvla.candidates_from_poses(top_down_world(q)[None], np.array([0.06]),
                                               convention="canonical").to_graspnet(depth_m=0.0)
            return rows
    r = run(locator=DictLocator(), proposer=ZeroDepth())
    assert r["failed_stage"] == "grasp" and r["failure"]["code_name"] == "convention_mismatch"


@pytest.mark.parametrize("attrs, error", [(dict(convention="m2t2"), "convention"), (dict(frame="base"), "frame")])
def test_bad_proposer_declarations(attrs, error):
    P = type("P", (), dict(attrs, propose=lambda self, q: None))
    with pytest.raises(ValueError, match=error):
        run(locator=DictLocator(), proposer=P())


def test_rows_from_a_proposer_not_declared_graspnet_are_its_failure():
    class P:
        def propose(self, q):
            return np.zeros((1, 17))
    r = run(locator=DictLocator(), proposer=P())
    assert r["failed_stage"] == "grasp" and "convention = 'graspnet'" in r["failure"]["message"]


# ----- The occluded-space test ---------------------------------------------------------

def test_filter_grasps_occlusion_counts_and_rejects():
    cam, depth = SCENE["camera"], SCENE["depth"]
    scene = gvla.backproject(depth, cam, frame="world")
    obj = gvla.backproject(depth, cam, labels=LABELS, label=1, frame="world")
    centre = obj.mean(axis=0)
    above, below = np.eye(4), np.eye(4)
    above[:3, :3] = below[:3, :3] = np.diag([1.0, -1.0, -1.0])
    above[:3, 3] = centre + [0, 0, 0.3]   # in free space above the block
    below[:3, 3] = centre - [0, 0, 0.15]  # under the table, behind the observed surface
    cands = gvla.candidates_from_poses(np.stack([above, below]), np.array([0.05, 0.05]), convention="canonical")
    # min_object_points=0: neither pose closes on the block, and the empty-grasp rule would
    # reject both before the occlusion test runs.
    kw = dict(on_invalid="reject", min_object_points=0)
    off = gvla.filter_grasps(cands, scene, obj, **kw)
    assert off.reasons == ["none", "none"] and off.occlusion.shape == (0, 4)
    counted = gvla.filter_grasps(cands, scene, obj, depth=depth, camera=cam, occlusion="count_only", **kw)
    assert counted.reasons == ["none", "none"]
    occ = counted.occlusion
    assert occ.dtype == np.uint64 and occ.shape == (2, 4)
    assert occ[0, 0] == occ[1, 0] > 0 and (occ[:, 1:].sum(axis=1) <= occ[:, 0]).all()
    np.testing.assert_allclose(counted.occluded_fraction, occ[:, 1] / occ[:, 0])
    frac = counted.occluded_fraction
    assert frac[0] == 0.0 and frac[1] > 0.5  # free space above the block / behind the table's surface
    rej = gvla.filter_grasps(cands, scene, obj, depth=depth, camera=cam, occlusion="reject_above_fraction",
                             occlusion_max_fraction=0.05, **kw)
    assert rej.reasons == ["none", "occluded"]
    # uint16 depth with its scale gives the same counts.
    mm = gvla.filter_grasps(cands, scene, obj, depth=SCENE["depth_mm"], camera=cam, depth_scale=1000.0,
                            occlusion="count_only", **kw)
    assert mm.reasons == ["none", "none"] and mm.occluded_fraction[0] == 0.0 and mm.occluded_fraction[1] > 0.5


def test_filter_grasps_occlusion_argument_errors():
    cam, depth = SCENE["camera"], SCENE["depth"]
    pts = np.zeros((4, 3), np.float32)
    cands = gvla.candidates_from_poses(np.eye(4)[None], np.array([0.05]), convention="canonical")
    with pytest.raises(ValueError, match="both depth and camera"):
        gvla.filter_grasps(cands, pts, pts, depth=depth)
    with pytest.raises(ValueError, match="occlusion must be"):
        gvla.filter_grasps(cands, pts, pts, depth=depth, camera=cam, occlusion="sometimes")
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, pts, pts, occlusion="count_only")
    assert e.value.code_name == "invalid_settings"
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, pts, pts, depth=depth[:10], camera=cam, occlusion="count_only")
    assert e.value.code_name == "size_mismatch"
    with pytest.raises(gvla.GraspError) as e:
        gvla.filter_grasps(cands, pts, pts, depth=depth, camera=cam, occlusion="count_only", occlusion_max_fraction=2.0)
    assert e.value.code_name == "invalid_settings"


def test_the_pipelines_occlusion_setting():
    r = run(locator=DictLocator(), occlusion="count_only")
    assert r["ok"], r["failure"]
    assert r["grasp"]["counts"]["occluded"] == 0
    with pytest.raises(ValueError, match="occlusion must be"):
        run(occlusion="maybe")


def test_a_gvla_error_raised_in_a_backend_keeps_its_category_and_code():
    class ParsesItself:
        def complete(self, messages, options):
            gvla.parse_path("<ans>[(0.5, 0.1</ans>")  # raises gvla.ParseError
    r = run(llm=ParsesItself())
    f = r["failure"]
    assert r["failed_stage"] == "plan" and f["category"] == "gvla.parse" and f["code_name"] != "internal"
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_path("<ans>[(0.5, 0.1</ans>")
    assert (f["code_name"], f["message"], f["offset"]) == (e.value.code_name, e.value.message, e.value.offset)
