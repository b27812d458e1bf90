# SPDX-License-Identifier: Apache-2.0
"""Scalar arguments from Python: an integer out of its C++ range, text without a UTF-8 form, a
value of the wrong type inside a dict, impossible grammar forms. Each is a ValueError or a
TypeError that names the argument (never pybind11's "incompatible function arguments")."""
import numpy as np
import pytest

import gvla
from conftest import CX, CY, FX, FY, H, W, make_depth

CAM = gvla.Camera(FX, FY, CX, CY, W, H)
PTS = np.random.default_rng(0).uniform(-1, 1, (50, 3)).astype(np.float32)
TREE = gvla.KDTree(PTS)
MASK = np.ones((H, W), np.uint8)
SCENE = gvla.synthetic_scene("tabletop", width=160, height=120)
INSTRUCTION = "lift the green block"
POSES = np.eye(4)[None].repeat(2, 0)
CANDS = gvla.candidates_from_poses(POSES, np.full(2, 0.05), convention="canonical")


def run(instruction=INSTRUCTION, **kw):
    return gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], instruction, **kw)


# f(value) for an integer argument, and the start of its message when the value is out of range.
INT_TAKERS = {
    "Camera.width": (lambda v: gvla.Camera(FX, FY, CX, CY, v, H), "width must be"),
    "Camera.height": (lambda v: gvla.Camera(FX, FY, CX, CY, W, v), "height must be"),
    "backproject.stride": (lambda v: gvla.backproject(make_depth(), CAM, stride=v), "stride must be"),
    "backproject.roi": (lambda v: gvla.backproject(make_depth(), CAM, roi=(0, 0, v, v)), r"roi\.width must be"),
    "sample_mask_points.k": (lambda v: gvla.sample_mask_points(make_depth(), MASK, CAM, v), "k must be"),
    "farthest_point_sampling.k": (lambda v: gvla.farthest_point_sampling(PTS, v), "k must be"),
    "farthest_point_sampling.start": (lambda v: gvla.farthest_point_sampling(PTS, 1, start=v), "start must be"),
    "KDTree.leaf_size": (lambda v: gvla.KDTree(PTS, leaf_size=v), "leaf_size must be"),
    "KDTree.knn": (lambda v: TREE.knn(PTS[0], k=v), "k must be"),
    "KDTree.knn_batch": (lambda v: TREE.knn_batch(PTS, k=v), "k must be"),
    "filter_grasps.min_points": (lambda v: gvla.filter_grasps(CANDS, PTS, PTS, min_points=v), "min_points must be"),
    "synthetic_scene.seed": (lambda v: gvla.synthetic_scene(seed=v), "seed must be"),
    "synthetic_scene.width": (lambda v: gvla.synthetic_scene(width=v), "width must be"),
    "run_pipeline.knowledge_k": (lambda v: run(knowledge_k=v), "knowledge_k must be"),
    "run_pipeline.refine_iterations": (lambda v: run(refine_iterations=v), "refine_iterations must be"),
    "parse_path.max_input_bytes": (lambda v: gvla.parse_path("<ans>[]</ans>", max_input_bytes=v),
                                   "max_input_bytes must be"),
    "path_gbnf.max_action_run": (lambda v: gvla.path_gbnf(max_action_run=v), "max_action_run must be"),
    "KnowledgeBank.retrieve": (lambda v: gvla.KnowledgeBank().retrieve("a", v), "k must be"),
}


@pytest.mark.parametrize("name", INT_TAKERS)
@pytest.mark.parametrize("value", [-2 ** 40, 2 ** 70, -10 ** 5000, 10 ** 5000], ids=["-2**40", "2**70", "-10**5000", "10**5000"])
def test_an_integer_out_of_range_is_a_value_error_naming_the_argument(name, value):
    f, message = INT_TAKERS[name]
    with pytest.raises(ValueError, match=message) as e:
        f(value)
    assert "incompatible function arguments" not in str(e.value)
    assert len(str(e.value)) < 200                      # a huge int is shown by its size, not its digits


@pytest.mark.parametrize("name, value", [(n, v) for n in INT_TAKERS for v in ("3", 3.0, True, None, [3])
                                         if not (v is None and n.startswith("run_pipeline"))])  # None = its default
def test_an_integer_argument_of_another_type_is_a_type_error(name, value):
    f, message = INT_TAKERS[name]
    with pytest.raises(TypeError, match=message.replace("must be", "must be an int")):
        f(value)


def test_the_range_is_stated():
    with pytest.raises(ValueError, match=r"^k must be >= 0, got -3$"):
        gvla.sample_mask_points(make_depth(), MASK, CAM, -3)
    with pytest.raises(ValueError, match=r"^start must be >= 0, got -1$"):
        gvla.farthest_point_sampling(PTS, 1, start=-1)
    with pytest.raises(ValueError, match=r"^k must be >= 0, got -1$"):
        TREE.knn(PTS[0], k=-1)
    with pytest.raises(ValueError, match=r"^knowledge_k must be >= 0, got -1$"):
        run(knowledge_k=-1)
    with pytest.raises(ValueError, match=r"^seed must be >= 0, got -1$"):
        gvla.synthetic_scene(seed=-1)
    with pytest.raises(ValueError, match=r"^seed must be <= 4294967295, got 4294967296$"):
        gvla.synthetic_scene(seed=2 ** 32)
    with pytest.raises(ValueError, match=r"^width must be <= 2147483647, got 1099511627776$"):
        gvla.Camera(FX, FY, CX, CY, 2 ** 40, H)
    with pytest.raises(ValueError, match=r"^stride must be <= 2147483647, got 1000000000000$"):
        gvla.backproject(make_depth(), CAM, stride=10 ** 12)
    with pytest.raises(ValueError, match=r"^leaf_size must be >= 1, got 0$"):
        gvla.KDTree(PTS, leaf_size=0)
    with pytest.raises(ValueError, match=r"^k must be <= 18446744073709551615, got 1180591620717411303424$"):
        TREE.knn(PTS[0], k=2 ** 70)
    with pytest.raises(ValueError, match=r"^k must be >= 0, got an integer of 16610 bits$"):
        TREE.knn(PTS[0], k=-10 ** 5000)


def test_integers_in_range_keep_their_meaning():
    # numpy integers are integers; the C++ checks still answer for in-range values
    assert len(TREE.knn(PTS[0], k=np.int64(3))[0]) == 3
    assert len(gvla.farthest_point_sampling(PTS, np.uint8(4), start=np.int32(2))) == 4
    assert gvla.synthetic_scene(width=32, height=24, seed=2 ** 32 - 1)["rgb"].shape == (24, 32, 3)
    with pytest.raises(gvla.CoreError) as e:
        gvla.Camera(FX, FY, CX, CY, 40000, H)
    assert e.value.code_name == "too_large"
    with pytest.raises(gvla.CoreError) as e:
        gvla.backproject(make_depth(), CAM, stride=0)
    assert e.value.code_name == "invalid_settings"


def test_a_label_out_of_range_is_a_value_error():
    with pytest.raises(ValueError, match="label"):
        gvla.backproject(make_depth(), CAM, labels=np.ones((H, W), np.uint8), label=2 ** 70)
    with pytest.raises(TypeError, match="label must be an int"):
        gvla.backproject(make_depth(), CAM, labels=np.ones((H, W), np.uint8), label="1")


# ----- Text ---------------------------------------------------------------------------------

def test_an_instruction_without_a_utf8_form_is_a_value_error():
    with pytest.raises(ValueError, match="instruction is not valid Unicode text"):
        run("lift the \ud800 block")
    with pytest.raises(TypeError, match="instruction must be a str, got int"):
        run(3)
    assert run(INSTRUCTION.encode())["instruction"] == INSTRUCTION     # bytes are UTF-8 as they are


@pytest.mark.parametrize("f", [
    lambda t: gvla.parse_asm_answer(t), lambda t: gvla.parse_judge(t), lambda t: gvla.parse_extraction(t),
    lambda t: gvla.build_asm_prompt(t), lambda t: gvla.judge_messages(t, "s", "t"),
    lambda t: gvla.KnowledgeBank().retrieve(t, 1),
])
def test_text_without_a_utf8_form_is_a_value_error(f):
    with pytest.raises(ValueError, match="not valid Unicode text"):
        f("a \udfff b")


# ----- Values inside dicts ------------------------------------------------------------------

class Segmenter:
    def __init__(self, **segment):
        self.segment_fields = segment

    def segment(self, rgb, query):
        return [dict(mask=SCENE["labels"] == 1, **self.segment_fields)]


@pytest.mark.parametrize("fields, message", [
    (dict(label=5), "segment label must be a str, got int"),
    (dict(label="block", role=1), "segment role must be a str, got int"),
    (dict(label="block", score="high"), "segment score must be a number, got str"),
    (dict(label="block", score=True), "segment score must be a number, got bool"),
])
def test_a_segment_field_of_the_wrong_type_names_the_field(fields, message):
    r = run(segmenter=Segmenter(**fields))
    assert r["failed_stage"] == "perceive"
    assert message in r["failure"]["message"] and "Unable to cast" not in r["failure"]["message"]


def test_a_gripper_field_is_known_and_a_number():
    with pytest.raises(ValueError, match=r"unknown gripper key 'max_width' \(known: max_opening_m, finger_width_m"):
        gvla.filter_grasps(CANDS, PTS, PTS, gripper={"max_width": 0.1})
    for bad in (True, "0.1", None):
        with pytest.raises(TypeError, match=r"gripper\['max_opening_m'\] must be a number"):
            gvla.filter_grasps(CANDS, PTS, PTS, gripper={"max_opening_m": bad})
    wide = gvla.filter_grasps(CANDS, PTS, PTS, gripper={"max_opening_m": np.float32(0.2), "finger_width_m": 1})
    assert len(wide.reasons) == 2
    with pytest.raises(TypeError, match="must be a number"):
        run(gripper={"max_opening_m": False})


@pytest.mark.parametrize("item, message", [
    (dict(title="t", content="c", revision=True), "revision'] must be an int, got bool"),
    (dict(title="t", content="c", created_unix_ms=False), "created_unix_ms'] must be an int, got bool"),
    (dict(title="t", content="c", revision=2 ** 32), "revision'] must be <= 4294967295"),
    (dict(title=b"t", content="\ud800"), "content'] is not valid Unicode text"),
])
def test_a_knowledge_item_field_names_itself(item, message):
    with pytest.raises((TypeError, ValueError), match=message):
        gvla.KnowledgeBank().add(item)


def test_numeric_settings_refuse_bools():
    with pytest.raises(TypeError, match="dedup_threshold must be a number, got bool"):
        gvla.KnowledgeBank(dedup_threshold=True)
    with pytest.raises(TypeError, match="dimension must be an int, got bool"):
        gvla.KnowledgeBank(dimension=True)
    with pytest.raises(TypeError, match="max_tags must be an int, got bool"):
        gvla.KnowledgeBank(max_tags=True)


def test_a_three_vector_takes_three_numbers():
    f = gvla.filter_grasps(CANDS, PTS, PTS)
    for centre in ([0.0, 0.0], (0.0, 0.0, 0.0, 0.0), []):
        with pytest.raises(ValueError, match="centre must have 3 values"):
            gvla.select_nearest_centre(CANDS, f, centre)
    with pytest.raises(TypeError, match=r"centre must be 3 numbers \(a tuple, a list or a \(3,\) numpy.ndarray\)"):
        gvla.select_nearest_centre(CANDS, f, "abc")
    with pytest.raises(TypeError, match=r"centre\[1\] must be a number, got bool"):
        gvla.select_nearest_centre(CANDS, f, [0.0, False, 0.0])
    with pytest.raises(ValueError, match="shape"):
        gvla.select_nearest_centre(CANDS, f, np.zeros(2))


# ----- Grammar and parser forms -------------------------------------------------------------

@pytest.mark.parametrize("f", [
    lambda **kw: gvla.path_gbnf(**kw), lambda **kw: gvla.path_json_gbnf(**kw), lambda **kw: gvla.path_json_schema(**kw),
    lambda **kw: gvla.parse_path("<ans>[(0.5, 0.5, 0.5)]</ans>", strict=True, **kw),
    lambda **kw: gvla.parse_path_json('{"steps": [{"point": [0.5, 0.1, 0.1]}]}', **kw),
])
def test_a_path_form_has_a_point(f):
    with pytest.raises(ValueError, match=r"^max_points must be >= 1, got 0$"):
        f(max_points=0)
    f(max_points=1, max_action_run=0)


@pytest.mark.parametrize("f", [gvla.asm_gbnf, gvla.asm_json_gbnf, gvla.asm_json_schema])
def test_an_object_form_is_possible(f):
    with pytest.raises(ValueError, match=r"^min_points must be <= max_points, got min_points=10 and max_points=3$"):
        f(min_points=10, max_points=3)
    with pytest.raises(ValueError, match=r"^min_points must be >= 1, got 0$"):
        f(min_points=0)
    with pytest.raises(ValueError, match=r"^max_objects must be >= 1, got 0$"):
        f(max_objects=0)
    assert f(min_points=3, max_points=3)
