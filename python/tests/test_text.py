# SPDX-License-Identifier: Apache-2.0
"""The text protocols: parsers with their warnings and errors, prompts, grammars."""
import json

import numpy as np
import pytest

import gvla


def kinds(ws):
    return [(w.kind, w.offset) for w in ws]


def test_parse_path_steps_and_warnings():
    text = "<ANS>[(0.5, 0.1, 0.1), [0.2,0.3,0.4], <action>close gripper</action>]</ANS>"
    r = gvla.parse_path(text)
    assert [s.kind for s in r.steps] == ["point", "point", "action"]
    assert r.steps[0].p_unit == (0.5, 0.1, 0.1) and r.steps[0].action is None
    assert r.steps[2].action == "Close Gripper"
    assert [s.offset for s in r.steps] == [6, 23, 38]
    assert kinds(r.warnings) == [("case_normalised", 0), ("square_tuple", 23), ("case_normalised", 46)]
    assert r.block == (5, 69) and text[5:69].startswith("[(0.5")
    np.testing.assert_array_equal(r.points, [[0.5, 0.1, 0.1], [0.2, 0.3, 0.4]])


def test_parse_path_canonical_has_no_warnings():
    r = gvla.parse_path("<ans>[(0.5, 0.1, 0.1), <action>Close Gripper</action>]</ans>", strict=True)
    assert r.warnings == [] and len(r.steps) == 2


def test_parse_path_errors_carry_category_code_and_offset():
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_path("<ans>[(0.5, 0.1</ans>")
    err = e.value
    assert isinstance(err, gvla.Error)
    assert (err.category, err.code_name, err.offset, err.index) == ("gvla.parse", "bad_tuple", 6, None)
    assert "not closed" in err.message and "(at byte 6)" in str(err)
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_path("no answer here")
    assert e.value.code_name == "no_answer_block" and e.value.offset == 0
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_path("<ans>[(0.5, 0.1, 0.1)]</ans> hi", strict=True)
    assert e.value.code_name == "unexpected_character" and e.value.offset == 28
    with pytest.raises(gvla.Error) as e:
        gvla.parse_path("<ans>[(0.5, 0.1, 0.1)]</ans>", max_input_bytes=0)
    assert e.value.code_name == "invalid_settings" and e.value.category == "gvla.planning"
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_path("<ans>[" + "(0.5, 0.1, 0.1), " * 10 + "]</ans>", max_items=3)
    assert e.value.code_name == "too_many_items"


def test_parse_path_json_twin():
    r = gvla.parse_path("<ans>[(0.5, 0.1, 0.1), <action>Grasp</action>]</ans>")
    schema = json.loads(gvla.path_json_schema())
    assert schema["type"] == "object" and "steps" in schema["properties"]
    j = gvla.parse_path_json('{"steps": [{"point": [0.5, 0.1, 0.1]}, {"action": "Grasp"}]}')
    assert [s.kind for s in j.steps] == [s.kind for s in r.steps]
    with pytest.raises(gvla.Error):
        gvla.parse_path_json("{not json")


def test_parse_asm_answer():
    a = gvla.parse_asm_answer('<ans>[["red cube", (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)], [bowl, (.5, 0.5)]]</ans>')
    assert [o.label for o in a.objects] == ["red cube", "bowl"]
    np.testing.assert_array_equal(a.objects[0].points_n, [[0.1, 0.2], [0.2, 0.2], [0.3, 0.3]])
    assert [o.offset for o in a.objects] == [6, 56]
    assert kinds(a.warnings) == [("quoted_label", 7), ("leading_dot", 64)]
    # normalised (origin bottom-left) to pixel centres: x = xn W - 0.5, y = (1 - yn) H - 0.5
    np.testing.assert_allclose(a.objects[0].pixels(100, 50), [[9.5, 39.5], [19.5, 39.5], [29.5, 34.5]])
    g = gvla.parse_asm_answer("<ans>[[cube, (250, 210), (1000, 0)]]</ans>", coordinates="grid_1000")
    np.testing.assert_allclose(g.objects[0].points_n, [[0.25, 0.21], [1.0, 0.0]])
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_asm_answer("<ans>[[cube, (0.1, 0.2)</ans>")
    assert e.value.code_name == "unexpected_end" and e.value.offset == 23
    with pytest.raises(ValueError):
        gvla.parse_asm_answer("<ans>[]</ans>", coordinates="pixels")
    with pytest.raises(gvla.PerceptionError) as e:
        gvla.parse_asm_answer("<ans>[[cube, (0.1, 0.2)]]</ans>", min_points=5000)
    assert e.value.code_name == "invalid_settings"


def test_parse_asm_json_twin():
    schema = json.loads(gvla.asm_json_schema())
    assert schema["type"] in ("object", "array")
    assert "root ::=" in gvla.asm_json_gbnf()


def test_parse_judge():
    j = gvla.parse_judge("<think>hmm</think>Thoughts: ok.\nStatus: Success.")
    assert (j.status, j.thoughts) == ("success", "ok.")
    assert [w.kind for w in j.warnings] == ["reasoning_block", "case_normalised"]
    assert gvla.parse_judge('{"thoughts": "missed", "status": "failure"}').status == "failure"
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_judge("Thoughts: ok")
    assert e.value.code_name == "missing_field"
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_judge("<think>never closed")
    assert e.value.code_name == "unclosed_block"
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_judge("x" * 100, max_input_bytes=10)
    assert e.value.code_name == "too_large"


def test_parse_extraction():
    text = ("# Memory Item 1\n## Title A\n## Description B.\n## Content C.\n"
            "# Memory Item 2\n## Title D\n## Description E.\n## Content F.\n")
    x = gvla.parse_extraction(text)
    assert [(i.title, i.description, i.content) for i in x.items] == [("A", "B.", "C."), ("D", "E.", "F.")]
    assert x.items[1].offset == text.index("# Memory Item 2") and x.warnings == []
    with pytest.raises(gvla.ParseError) as e:
        gvla.parse_extraction(text, 1)
    assert e.value.code_name == "too_many_items" and e.value.index == 1 and e.value.offset == 59
    with pytest.raises(gvla.ParseError):
        gvla.parse_extraction("nothing here")


def test_prompts():
    p = gvla.build_asm_prompt("pick up the red cube")
    assert "<quest>pick up the red cube</quest>" in p
    assert gvla.build_asm_prompt("x", "Task: {quest}") == "Task: x"
    assert "{quest}" in gvla.default_asm_template
    with pytest.raises(gvla.PerceptionError) as e:
        gvla.build_asm_prompt("   ")
    assert e.value.code_name == "empty_query"
    with pytest.raises(gvla.PerceptionError) as e:
        gvla.build_asm_prompt("x", "no placeholder")
    assert e.value.code_name == "missing_placeholder"
    msgs = gvla.judge_messages("put the cube in the bowl", "cube at (0.1, 0.2)", "moved, closed")
    assert [m["role"] for m in msgs] == ["system", "user"] and "put the cube in the bowl" in msgs[1]["content"]
    msgs = gvla.extraction_messages("t", "s", "tr", "success", "it worked", max_items=2)
    assert len(msgs) == 2 and "Memory Item" in msgs[0]["content"] + msgs[1]["content"]
    with pytest.raises(ValueError):
        gvla.extraction_messages("t", "s", "tr", "maybe", "")


def test_grammars():
    g = gvla.path_gbnf(max_points=5)
    assert g.startswith("#") and "root ::=" in g and "{0,4}" in g
    assert "root ::=" in gvla.path_json_gbnf() and "root ::=" in gvla.asm_gbnf(max_objects=2)
    s = json.loads(gvla.path_json_schema(max_points=5))
    assert s["$schema"].startswith("https://json-schema.org/")


def test_build_agent_prompt():
    objs = [dict(label="green block", role="target", points_world=np.array([[0., 0., 0.], [0.1, 0., 0.], [0., 0.1, 0.05]])),
            dict(label="red mat", role="other", points_world=np.array([[0.2, 0.2, 0.], [0.25, 0.2, 0.], [0.2, 0.25, 0.]]))]
    lo, hi = np.array([-0.5, -0.5, 0.0]), np.array([0.5, 0.5, 0.5])
    msgs = gvla.build_agent_prompt(objs, lo, hi, "put the block on the mat")
    assert [m["role"] for m in msgs] == ["system", "user"]
    user = msgs[1]["content"]
    assert "<quest>put the block on the mat</quest>" in user
    # (x - lo) / (hi - lo): (0, 0, 0) -> (0.5, 0.5, 0), (0, 0.1, 0.05) -> (0.5, 0.6, 0.1)
    assert "[green block (target), (0.500, 0.500, 0.000), (0.600, 0.500, 0.000), (0.500, 0.600, 0.100)]" in user
    assert "[red mat (other), (0.700, 0.700, 0.000)" in user
    one = gvla.build_agent_prompt(objs, lo, hi, "t", "prefer top grasps", turn="user")
    assert len(one) == 1 and "prefer top grasps" in one[0]["content"]
    with pytest.raises(gvla.PlanningError) as e:
        gvla.build_agent_prompt(objs, lo, hi, "  ")
    assert e.value.code_name == "empty_task"
    short = objs + [dict(label="x", points_world=np.zeros((2, 3)))]
    with pytest.raises(gvla.PlanningError) as e:
        gvla.build_agent_prompt(short, lo, hi, "t")
    assert e.value.code_name == "too_few_object_points" and e.value.index == 2
    nan = [dict(label="x", points_world=np.full((3, 3), np.nan))]
    with pytest.raises(gvla.PlanningError) as e:
        gvla.build_agent_prompt(nan, lo, hi, "t")
    assert e.value.code_name == "non_finite_input" and e.value.index == 0
    with pytest.raises(gvla.CoreError):
        gvla.build_agent_prompt(objs, hi, lo, "t")
    with pytest.raises(gvla.PlanningError) as e:
        gvla.build_agent_prompt(objs, lo, hi, "t", decimals=0)
    assert e.value.code_name == "invalid_settings"
    for bad, exc in [([1], TypeError), ([dict(label="x")], ValueError), (None, TypeError),
                     ([dict(label="x", points_world=np.zeros((3, 3), np.float32))], TypeError),
                     ([dict(label="x", role="pet", points_world=np.zeros((3, 3)))], ValueError),
                     ([dict(label=3, points_world=np.zeros((3, 3)))], TypeError)]:
        with pytest.raises(exc):
            gvla.build_agent_prompt(bad, lo, hi, "t")
    with pytest.raises(ValueError):
        gvla.build_agent_prompt(objs, lo, hi, "t", turn="assistant")
