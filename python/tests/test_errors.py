# SPDX-License-Identifier: Apache-2.0
"""gvla.Error and its subclasses: one per category, with the enumerator names."""
import pathlib
import re

import pytest

import gvla

INCLUDE = pathlib.Path(__file__).resolve().parents[2] / "include" / "gvla"


def header_enums():
    """{category: {value: enumerator}} read from the headers' `enum class *_errc`."""
    out = {}
    for f in INCLUDE.rglob("*.hpp"):
        s = f.read_text()
        for m in re.finditer(r"enum class (\w+_errc)\s*:\s*[\w:]+\s*\{(.*?)\};", s, re.S):
            cat = re.search(r'category_name\(%s\) noexcept \{ return "([\w.]+)"' % m.group(1), s).group(1)
            body = re.sub(r"///<.*|//.*", "", m.group(2))
            names, v = {}, 0
            for item in body.split(","):
                item = item.strip()
                if not item:
                    continue
                if "=" in item:
                    item, val = (x.strip() for x in item.split("="))
                    v = int(val)
                names[v] = item
                v += 1
            out[cat] = names
    return out


def test_every_enumerator_of_the_known_categories_has_its_name():
    known = gvla._error_code_names()
    enums = header_enums()
    assert set(known) >= {"gvla.core", "gvla.parse", "gvla.planning", "gvla.perception", "gvla.grasp"}
    for cat, names in known.items():
        assert names == enums[cat], cat


def test_one_subclass_per_category():
    for name in ["CoreError", "ParseError", "PlanningError", "PerceptionError", "GraspError", "KnowledgeError",
                 "BackendError", "PipelineError", "TrajectoryError", "CollisionError"]:
        cls = getattr(gvla, name)
        assert issubclass(cls, gvla.Error) and cls.__module__ == "gvla"
    assert issubclass(gvla.Error, Exception)


def test_error_attributes():
    with pytest.raises(gvla.CoreError) as e:
        gvla.Camera(float("nan"), 1.0, 0.0, 0.0, 4, 4)
    err = e.value
    assert (err.category, err.code, err.code_name) == ("gvla.core", 1, "invalid_argument")
    assert err.message == "fx must be in [1e-3, 1e7] pixels"
    assert err.offset is None and err.index is None
    assert str(err) == "gvla.core: invalid argument: fx must be in [1e-3, 1e7] pixels"


def test_stubs_name_every_public_name():
    stub = (pathlib.Path(__file__).resolve().parents[1] / "gvla.pyi").read_text()
    declared = set(re.findall(r"^(?:def|class) (\w+)", stub, re.M)) | set(re.findall(r"^(\w+): ", stub, re.M))
    public = {n for n in dir(gvla) if not n.startswith("_")}
    assert public == declared - {"F32", "F64", "U32"}
