#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""gvla's JSON schemas against a standard JSON Schema validator (python3-jsonschema).

Generates valid and invalid JSON answers (seeded), validates each with
jsonschema's Draft 2020-12 validator against the schema gvla prints, and asks gvla's
JSON parsers (through json_answer_tool) for their verdicts. Passes when, for every
answer, strict parsing accepts exactly the schema-valid documents, and the tolerant
parser accepts every schema-valid document.

usage: check_schemas.py TOOL [--count N] [--seed S]
"""
import argparse
import json
import random
import subprocess
import sys

import jsonschema

ACTIONS = ["Open Gripper", "Close Gripper", "Grasp"]


def num_text(rng, valid=True):
    """A JSON number literal; in [0, 1] when valid, else (mostly) outside."""
    if valid:
        v = rng.random()
        form = rng.randrange(7)
        if form == 0:
            return rng.choice(["0", "1", "0.0", "1.0", "-0.0", "1.000", "0.5"])
        if form == 1:
            return repr(v)  # up to 17 significant digits
        if form == 2:
            return "%.*f" % (rng.randrange(1, 20), v)
        if form == 3:
            return "%.3e" % v
        if form == 4:
            return "%dE-%d" % (rng.randrange(0, 10), rng.randrange(1, 4))
        return "%.3f" % v
    return rng.choice(["1.5", "-0.1", "1.0000001", "2", "-1", "708.129e28", "6e70461905", "1e400", "-1e400",
                       "1" + "0" * 30, "10", "1.0e1", "-0.001"])


def label_text(rng, valid=True):
    if valid:
        n = rng.choice([1, 1, 2, 5, 11, 40, 255, 256])
        pool = "abcXYZ 019_-!é中😀\"\\/\t"
        s = "".join(rng.choice(pool) for _ in range(n))
        return s
    return rng.choice(["", "a" * 257, "é" * 257])


def path_doc(rng):
    steps = []
    for _ in range(rng.choice([1, 1, 2, 5, 20, 40, 83])):
        if rng.random() < 0.6:
            steps.append({"point": [num_text(rng), num_text(rng), num_text(rng)]})
        else:
            steps.append({"action": rng.choice(ACTIONS)})
    return {"steps": steps}


def asm_doc(rng):
    objs = []
    for _ in range(rng.choice([1, 1, 2, 3, 64]) if rng.random() < 0.05 else rng.choice([1, 2, 3])):
        pts = [[num_text(rng), num_text(rng)] for _ in range(rng.choice([3, 3, 4, 10, 63]))]
        objs.append({"label": label_text(rng), "points": pts})
    return {"objects": objs}


def break_path(rng, d):
    steps = d["steps"]
    i = rng.randrange(len(steps))
    k = rng.randrange(12)
    if k == 0:
        steps[i] = {"point": [num_text(rng), num_text(rng, False), num_text(rng)]}
    elif k == 1:
        steps[i] = {"point": [num_text(rng), num_text(rng)]}
    elif k == 2:
        steps[i] = {"action": rng.choice(["grasp", "Grab", "", "Open  Gripper", 3])}
    elif k == 3:
        steps[i] = {"point": [num_text(rng)] * 3, "action": "Grasp"}
    elif k == 4:
        steps[i] = {"pose": [num_text(rng)] * 3}
    elif k == 5:
        steps.extend([{"action": "Grasp"}] * (84 - len(steps)))
    elif k == 6:
        d["steps"] = []
    elif k == 7:
        d["why"] = "x"
    elif k == 8:
        steps[i] = {"point": [num_text(rng), None, num_text(rng)]}
    elif k == 9:
        steps[i]["note"] = 1
    elif k == 10:
        steps[i] = [0.1, 0.2, 0.3]
    else:
        return "raw", rng.choice(["", "{", "[]", "null", "{\"steps\": [}", "```json\n{\"steps\": []}\n```"])
    return "doc", d


def break_asm(rng, d):
    objs = d["objects"]
    i = rng.randrange(len(objs))
    o = objs[i]
    k = rng.randrange(12)
    if k == 0:
        o["points"][rng.randrange(len(o["points"]))] = [num_text(rng, False), num_text(rng)]
    elif k == 1:
        o["points"] = o["points"][:2]
    elif k == 2:
        o["points"] = o["points"] + [[num_text(rng), num_text(rng)]] * (64 - len(o["points"]))
    elif k == 3:
        o["label"] = label_text(rng, False)
    elif k == 4:
        del o["label"]
    elif k == 5:
        objs.extend([objs[0]] * (65 - len(objs)))
    elif k == 6:
        o["points"][0] = [num_text(rng)]
    elif k == 7:
        o["color"] = "red"
    elif k == 8:
        o["label"] = 7
    elif k == 9:
        d["objects"] = []
    elif k == 10:
        o["points"][0] = [num_text(rng), True]
    else:
        return "raw", rng.choice(["", "{", "{\"objects\": [}", "[]", "<think>x</think>{\"objects\": []}"])
    return "doc", d


def render(rng, value):
    """JSON text with the number literals written as they are (strings marked N:)."""
    sep = rng.choice([(",", ":"), (", ", ": "), (",\n  ", " : ")])

    def go(v):
        if isinstance(v, dict):
            return "{" + sep[0].join(json.dumps(k) + sep[1] + go(x) for k, x in v.items()) + "}"
        if isinstance(v, list):
            return "[" + sep[0].join(go(x) for x in v) + "]"
        if isinstance(v, str) and v.startswith("N:"):
            return v[2:]
        return json.dumps(v, ensure_ascii=rng.random() < 0.5)

    ws = rng.choice(["", " ", "\n", "\t\r\n "])
    return ws + go(value) + rng.choice(["", "\n", " "])


def reject_constant(name):
    raise ValueError("not JSON: " + name)


def schema_valid(validator, text):
    try:
        doc = json.loads(text, parse_constant=reject_constant)
    except ValueError:
        return False
    return validator.is_valid(doc)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tool")
    ap.add_argument("--count", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=42)
    args = ap.parse_args()
    failed = False
    for which, make, breaker in (("path", path_doc, break_path), ("asm", asm_doc, break_asm)):
        rng = random.Random(args.seed)
        schema = json.loads(subprocess.run([args.tool, "schema", which], check=True, capture_output=True, text=True).stdout)
        jsonschema.Draft202012Validator.check_schema(schema)
        validator = jsonschema.Draft202012Validator(schema)
        texts = []
        for n in range(args.count):
            d = make(rng)
            # Numbers are generated as literal text: mark them so render() writes them raw.
            def mark(v):
                if isinstance(v, dict):
                    return {k: (("N:" + x) if k != "label" and k != "action" and isinstance(x, str) else mark(x)) for k, x in v.items()}
                if isinstance(v, list):
                    return [("N:" + x) if isinstance(x, str) else mark(x) for x in v]
                return v
            if n % 2:
                kind, d = breaker(rng, d)
                if kind == "raw":
                    texts.append(d)
                    continue
            texts.append(render(rng, mark(d)))
        lines = "".join(json.dumps(t) + "\n" for t in texts)
        out = subprocess.run([args.tool, "check", which], input=lines, check=True, capture_output=True, text=True).stdout
        verdicts = [tuple(int(x) for x in l.split()) for l in out.splitlines()]
        assert len(verdicts) == len(texts), "tool answered %d of %d" % (len(verdicts), len(texts))
        valid = agree = tolerant_ok = 0
        for t, (strict, tolerant) in zip(texts, verdicts):
            v = schema_valid(validator, t)
            valid += v
            if v == bool(strict):
                agree += 1
            else:
                failed = True
                print("DISAGREE (%s) schema %s, gvla strict %s: %r" % (which, v, bool(strict), t[:300]))
            if v:
                if tolerant:
                    tolerant_ok += 1
                else:
                    failed = True
                    print("DISAGREE (%s) schema-valid, tolerant parser rejects: %r" % (which, t[:300]))
        print("%s schema: %d answers (%d schema-valid, %d invalid); strict == schema on %d/%d; "
              "tolerant accepts %d/%d valid" % (which, len(texts), valid, len(texts) - valid, agree, len(texts),
                                                tolerant_ok, valid))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
