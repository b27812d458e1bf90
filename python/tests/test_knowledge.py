# SPDX-License-Identifier: Apache-2.0
"""gvla.KnowledgeBank: retrieval against a brute-force cosine oracle, the near-duplicate
rules, the JSONL file (reopen, corrupt and torn files), bad items and bad settings, and
concurrent adds and retrievals."""
import json
import threading

import numpy as np
import pytest

import gvla


def item(title, task="pick the cube", content=None, **kw):
    return dict(title=title, content=content or f"{title}: approach from above", source_task=task, **kw)


def plain(d):
    """An item dict without its embedding array (which == cannot compare)."""
    return {k: v for k, v in d.items() if k != "embedding"}


def oracle(E, q):
    """Indices best first by cosine (ties: the older first) and the scores."""
    E = E / np.linalg.norm(E, axis=1, keepdims=True)
    s = E @ (q / np.linalg.norm(q))
    return np.lexsort((np.arange(len(s)), -s)), s


def test_retrieve_by_vector_matches_the_brute_force_cosine():
    rng = np.random.default_rng(7)
    E = rng.standard_normal((60, 16)).astype(np.float32)
    bank = gvla.KnowledgeBank(dimension=16)
    ids = [bank.add(item(f"item {i}", embedding=E[i]))["id"] for i in range(len(E))]
    assert len(bank) == 60 and len(set(ids)) == 60
    for _ in range(20):
        q = rng.standard_normal(16).astype(np.float32)
        order, s = oracle(E.astype(np.float64), q.astype(np.float64))
        assert np.all(-np.diff(s[order])[:8] > 1e-5)        # no near-tie the float sums could swap
        hits = bank.retrieve_by_vector(q, 8)
        assert [h["id"] for h in hits] == [ids[i] for i in order[:8]]
        np.testing.assert_allclose([h["score"] for h in hits], s[order[:8]], atol=1e-5)
        assert all(h["embedding"].shape == (0,) for h in hits)  # returned items carry no embedding
    assert bank.retrieve_by_vector(q, 0) == []
    assert len(bank.retrieve_by_vector(q, 1000)) == 60


def test_retrieve_by_text_matches_the_oracle_over_the_embedder():
    tasks = ["pick up the red cube", "put the banana in the bowl", "open the drawer", "stack the green blocks",
             "pour water into the cup", "pick the blue cube from the shelf", "wipe the table", "close the lid"]
    bank = gvla.KnowledgeBank()
    ids = [bank.add(item(f"strategy {i}", task=t))["id"] for i, t in enumerate(tasks)]
    E = np.stack([bank.embed(t) for t in tasks]).astype(np.float64)
    assert E.shape == (8, 384) and np.allclose(np.linalg.norm(E, axis=1), 1, atol=1e-5)
    for query in ["pick up the cube", "put the fruit in a bowl", "drawer"]:
        q = bank.embed(query).astype(np.float64)
        order, s = oracle(E, q)
        hits = bank.retrieve(query, 3)
        assert [h["id"] for h in hits] == [ids[i] for i in order[:3]]
        np.testing.assert_allclose([h["score"] for h in hits], s[order[:3]], atol=1e-5)
        assert hits[0]["source_task"] == tasks[order[0]]


def test_equal_scores_keep_insertion_order_and_empty_banks_retrieve_nothing():
    bank = gvla.KnowledgeBank()
    assert bank.retrieve("anything", 5) == [] and len(bank) == 0
    a = bank.add(item("first", task="same task"))["id"]
    b = bank.add(item("second", task="same task"))["id"]
    hits = bank.retrieve("same task", 2)
    assert [h["id"] for h in hits] == [a, b] and hits[0]["score"] == hits[1]["score"]
    assert bank.retrieve("same task", 0) == []


def test_item_fields_round_trip_and_ids_are_stable():
    bank = gvla.KnowledgeBank()
    it = dict(title="Grip low", description="one sentence", content="Grip the mug by its body.", outcome="failure",
              source_task="lift the mug", tags=["mug", "grip"], created_unix_ms=1700000000000)
    r = bank.add(it)
    assert r["action"] == "added" and len(r["id"]) == 16
    got = bank.find(r["id"])
    assert {k: got[k] for k in it} == it and got["revision"] == 0 and got["id"] == r["id"]
    assert r["id"] in bank and "nope" not in bank and bank.find("nope") is None
    assert gvla.KnowledgeBank().add(it)["id"] == r["id"]          # the id is a hash of the fields
    assert bank.add(dict(it, id="my-id"))["id"] == "my-id"
    assert bank.stats() == dict(items=2, successes=0, failures=2, dimension=384, persistent=False)
    assert [i["id"] for i in bank.items()] == [r["id"], "my-id"]


def test_a_retrieved_dict_is_a_valid_item_for_another_bank():
    """The retriever protocol's shapes: what retrieve returns, add takes (score and all)."""
    a, b = gvla.KnowledgeBank(), gvla.KnowledgeBank()
    a.add(item("x", tags=["t"]))
    hit = a.retrieve("pick the cube", 1)[0]
    assert "score" in hit
    assert b.add(hit) == dict(id=hit["id"], action="added")
    assert b.items()[0]["tags"] == ["t"]


def test_dedup_skip_and_merge_follow_the_threshold():
    skip = gvla.KnowledgeBank(dedup="skip", dedup_threshold=0.9)
    first = skip.add(item("first", task="pick the red cube", tags=["a"]))
    assert first["action"] == "added"
    assert skip.add(item("again", task="pick the red cube")) == dict(id=first["id"], action="skipped")
    other = "open the top drawer slowly"
    assert float(skip.embed(other) @ skip.embed("pick the red cube")) < 0.9
    assert skip.add(item("other", task=other))["action"] == "added"
    assert len(skip) == 2

    merge = gvla.KnowledgeBank(dedup="merge", dedup_threshold=0.9)
    first = merge.add(item("first", task="pick the red cube", content="Approach from above.", tags=["a"]))
    r = merge.add(item("second", task="pick the red cube", content="Close slowly.", tags=["a", "b"]))
    assert r == dict(id=first["id"], action="merged") and len(merge) == 1
    m = merge.find(first["id"])
    assert m["revision"] == 1 and m["tags"] == ["a", "b"] and m["content"] == "Approach from above.\nClose slowly."
    assert m["title"] == "first"

    off = gvla.KnowledgeBank()                                     # the default: pure addition
    off.add(item("first", task="pick the red cube"))
    assert off.add(item("second", task="pick the red cube"))["action"] == "added" and len(off) == 2


def test_add_batch_is_all_or_nothing():
    bank = gvla.KnowledgeBank()
    out = bank.add_batch([item("a"), item("b")])
    assert [o["action"] for o in out] == ["added", "added"]
    with pytest.raises(gvla.KnowledgeError) as e:
        bank.add_batch([item("c"), dict(title="no content", content="")])
    assert e.value.code_name == "bad_item" and e.value.index == 1
    assert len(bank) == 2


def test_the_file_survives_close_and_reopen(tmp_path):
    path = str(tmp_path / "bank.jsonl")
    with gvla.KnowledgeBank(path, sync="none") as bank:
        ids = [bank.add(item(f"item {i}", task=f"task number {i}", tags=[str(i)]))["id"] for i in range(5)]
        before = bank.items()
        hits = bank.retrieve("task number 3", 2)
        assert bank.stats()["persistent"] and bank.path == path
    assert bank.closed and "closed" in repr(bank)
    with pytest.raises(ValueError):
        len(bank)
    with pytest.raises(ValueError):
        bank.retrieve("x", 1)
    again = gvla.KnowledgeBank(path)
    after = again.items()
    assert [i["id"] for i in after] == ids
    assert [plain(x) for x in after] == [plain(x) for x in before]
    assert [plain(h) for h in again.retrieve("task number 3", 2)] == [plain(h) for h in hits]
    assert again.load_report == dict(lines=5, torn_tail=False, issues=[])
    again.add(item("sixth"))
    again.close()
    assert len(gvla.KnowledgeBank(tmp_path / "bank.jsonl")) == 6             # a pathlib.Path too
    with pytest.raises(TypeError):
        gvla.KnowledgeBank(42)
    assert gvla.KnowledgeBank(path, store_embeddings=False).stats()["items"] == 6


def write_bank(path, n=3):
    with gvla.KnowledgeBank(str(path)) as bank:
        return [bank.add(item(f"item {i}", task=f"task {i}"))["id"] for i in range(n)]


def test_a_corrupt_line_is_skipped_and_reported_or_fails_a_strict_load(tmp_path):
    path = tmp_path / "bank.jsonl"
    ids = write_bank(path)
    lines = path.read_bytes().splitlines(keepends=True)
    bad = lines[:1] + [b'{"v":1,"id":"x","title": oops}\n'] + lines[1:]
    path.write_bytes(b"".join(bad))
    with pytest.raises(gvla.KnowledgeError) as e:
        gvla.KnowledgeBank(str(path), strict=True)
    assert e.value.code_name == "corrupt_line" and e.value.index == 2
    assert path.read_bytes() == b"".join(bad)                        # a failed open writes nothing
    bank = gvla.KnowledgeBank(str(path))
    assert [i["id"] for i in bank.items()] == ids                    # nothing already stored is lost
    rep = bank.load_report
    assert rep["lines"] == 4 and not rep["torn_tail"]
    assert [(i["code_name"], i["index"]) for i in rep["issues"]] == [("corrupt_line", 2)]


def test_a_torn_last_line_is_repaired_and_the_earlier_items_kept(tmp_path):
    path = tmp_path / "bank.jsonl"
    ids = write_bank(path)
    data = path.read_bytes()
    path.write_bytes(data[:-20])                                     # a crash in the middle of the last write
    bank = gvla.KnowledgeBank(str(path), strict=True)                # torn tails are not strict failures
    assert [i["id"] for i in bank.items()] == ids[:2]
    assert bank.load_report["torn_tail"]
    assert bank.load_report["issues"][0]["code_name"] == "torn_line"
    bank.add(item("new"))
    bank.close()
    assert [i["title"] for i in gvla.KnowledgeBank(str(path)).items()] == ["item 0", "item 1", "new"]


def test_files_the_bank_cannot_read_raise_their_codes(tmp_path):
    newer = tmp_path / "newer.jsonl"
    write_bank(newer, 1)
    row = json.loads(newer.read_text())
    newer.write_text(newer.read_text() + json.dumps(dict(row, v=99, id="later")) + "\n")
    before = newer.read_bytes()
    for strict in (False, True):
        with pytest.raises(gvla.KnowledgeError) as e:
            gvla.KnowledgeBank(str(newer), strict=strict)
        assert e.value.code_name == "unsupported_version" and e.value.index == 2
    assert newer.read_bytes() == before

    other_dim = tmp_path / "dim.jsonl"
    write_bank(other_dim, 2)
    with pytest.raises(gvla.KnowledgeError) as e:
        gvla.KnowledgeBank(str(other_dim), dimension=8)
    assert e.value.code_name == "dimension_mismatch"
    assert len(gvla.KnowledgeBank(str(other_dim))) == 2

    with pytest.raises(gvla.KnowledgeError) as e:
        gvla.KnowledgeBank(str(tmp_path / "no" / "such" / "dir.jsonl"))
    assert e.value.code_name == "io_error"

    big = tmp_path / "big.jsonl"
    write_bank(big, 2)
    with pytest.raises(gvla.KnowledgeError) as e:
        gvla.KnowledgeBank(str(big), max_file_bytes=10)
    assert e.value.code_name == "too_large"


@pytest.mark.parametrize("bad, exc", [
    ("not a dict", TypeError),
    (dict(title="t", content="c", colour="red"), ValueError),          # unknown key: never dropped silently
    (dict(title=3, content="c"), TypeError),
    (dict(title="t", content="c", tags="one"), TypeError),
    (dict(title="t", content="c", tags=[1]), TypeError),
    (dict(title="t", content="c", outcome="meh"), ValueError),
    (dict(title="t", content="c", created_unix_ms="now"), TypeError),
    (dict(title="t", content="c", revision=-1), ValueError),
    (dict(title="t", content="c", revision=True), TypeError),
    (dict(title="t", content="c", embedding=np.zeros(384)), TypeError),  # float64
    (dict(title="t", content="c", embedding=[0.0] * 384), TypeError),
    (dict(title="t", content="c", embedding=np.zeros((2, 192), np.float32)), ValueError),
])
def test_bad_item_dicts_are_python_errors(bad, exc):
    bank = gvla.KnowledgeBank()
    with pytest.raises(exc):
        bank.add(bad)
    assert len(bank) == 0


@pytest.mark.parametrize("bad, code", [
    (dict(title="", content="c"), "bad_item"),
    (dict(title="t", content=""), "bad_item"),
    (dict(title="t" * 600, content="c"), "bad_item"),
    (dict(title="t", content="c", id="has space"), "bad_item"),
    (dict(title="t", content="c", embedding=np.ones(5, np.float32)), "dimension_mismatch"),
    (dict(title="t", content="c", embedding=np.full(384, np.nan, np.float32)), "bad_embedding"),
])
def test_items_the_bank_refuses_raise_knowledge_errors(bad, code):
    bank = gvla.KnowledgeBank()
    with pytest.raises(gvla.KnowledgeError) as e:
        bank.add(bad)
    assert e.value.code_name == code and e.value.category == "gvla.knowledge"
    assert len(bank) == 0


def test_a_repeated_id_is_refused():
    bank = gvla.KnowledgeBank()
    bank.add(dict(title="t", content="c", id="abc"))
    with pytest.raises(gvla.KnowledgeError) as e:
        bank.add(dict(title="u", content="d", id="abc"))
    assert e.value.code_name == "duplicate_id" and len(bank) == 1


def test_query_vectors_are_checked():
    bank = gvla.KnowledgeBank(dimension=4)
    bank.add(item("a", embedding=np.ones(4, np.float32)))
    with pytest.raises(gvla.KnowledgeError) as e:
        bank.retrieve_by_vector(np.ones(3, np.float32), 1)
    assert e.value.code_name == "dimension_mismatch"
    with pytest.raises(gvla.KnowledgeError) as e:
        bank.retrieve_by_vector(np.array([1, np.inf, 0, 0], np.float32), 1)
    assert e.value.code_name == "bad_embedding"
    with pytest.raises(TypeError):
        bank.retrieve_by_vector(np.ones(4), 1)
    with pytest.raises(ValueError, match="k must be >= 0"):
        bank.retrieve("a", -1)


def test_the_settings_are_the_cpp_defaults_and_bad_ones_name_their_field():
    s = gvla.KnowledgeBank().settings()
    assert s["embed"] == "source_task" and s["dedup"] == "off" and s["dimension"] == 384
    assert s["dedup_threshold"] == pytest.approx(0.95) and s["sync"] == "each_write" and s["strict"] is False
    assert s["max_title_bytes"] == 512 and s["max_id_bytes"] == 128 and s["store_embeddings"] is True
    assert gvla.KnowledgeBank(embed="item_text", dedup="merge", seed=3).settings()["seed"] == 3
    for kw, field in [(dict(dedup_threshold=1.5), "bank_settings::dedup_threshold"),
                      (dict(dedup_threshold=float("nan")), "bank_settings::dedup_threshold"),
                      (dict(dimension=0), "hashing_embedder_settings::dimension"),
                      (dict(unigram_weight=-1.0), "hashing_embedder_settings::unigram_weight"),
                      (dict(max_title_bytes=0), "max_title_bytes"),
                      (dict(max_id_bytes=8), "max_id_bytes"),
                      (dict(max_depth=1), "jsonl_options::max_depth"),
                      (dict(max_line_bytes=0), "jsonl_options::max_line_bytes")]:
        with pytest.raises(gvla.KnowledgeError) as e:
            gvla.KnowledgeBank(**kw)
        assert e.value.code_name == "invalid_settings" and field in e.value.message, kw
    for kw in [dict(embed="title"), dict(dedup="maybe"), dict(sync="sometimes")]:
        with pytest.raises(ValueError):
            gvla.KnowledgeBank(**kw)
    with pytest.raises(TypeError):
        gvla.KnowledgeBank(dedup_treshold=0.9)                       # a misspelt keyword
    with pytest.raises(ValueError, match="dimension must be >= 0"):
        gvla.KnowledgeBank(dimension=-1)
    with pytest.raises(TypeError):
        gvla.KnowledgeBank(dedup_threshold="high")


def test_concurrent_adds_and_retrievals(tmp_path):
    bank = gvla.KnowledgeBank(str(tmp_path / "bank.jsonl"), sync="none")
    errors = []

    def work(t):
        try:
            for i in range(40):
                bank.add(item(f"t{t} item {i}", task=f"thread {t} task {i}"))
                hits = bank.retrieve(f"thread {t} task {i}", 3)
                assert hits and hits[0]["title"] == f"t{t} item {i}"
        except Exception as e:  # noqa: BLE001 (reported below)
            errors.append(e)

    threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(bank) == 160
    bank.close()
    assert len(gvla.KnowledgeBank(str(tmp_path / "bank.jsonl"))) == 160
