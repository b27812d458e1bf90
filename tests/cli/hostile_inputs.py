#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Hostile inputs through the gvla CLI: every run ends with exit 0, 1 or 2 (never 3, never a
signal), a failing run prints exactly one JSON error object with a code on stderr, stdout is
valid UTF-8 JSON, and the peak resident memory of each run (getrusage via wait4) stays under
its bound.

usage: hostile_inputs.py GVLA WORKDIR
"""
import json
import signal
import threading
import os
import subprocess
import sys
import time

GVLA, WORK = sys.argv[1], sys.argv[2]
os.makedirs(WORK, exist_ok=True)
failures = []


def path(name):
    return os.path.join(WORK, name)


def write(name, data):
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(path(name), mode) as f:
        f.write(data)
    return path(name)


def run(label, argv, stdin=b"", expect_code=None, max_rss_mb=200, timeout_s=60, expect_exit=None, stdin_file=None):
    """Runs the CLI; returns (exit, stdout, stderr, peak RSS in MiB of this run)."""
    t0 = time.monotonic()
    fin = open(stdin_file, "rb") if stdin_file else None
    p = subprocess.Popen([GVLA] + argv, stdin=fin if fin else subprocess.PIPE, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    chunks = {"out": [], "err": []}

    def pump(src, key):
        for b in iter(lambda: src.read(65536), b""):
            chunks[key].append(b)

    threads = [threading.Thread(target=pump, args=(p.stdout, "out")), threading.Thread(target=pump, args=(p.stderr, "err"))]
    if not fin:
        def feed():
            try:
                p.stdin.write(stdin)
                p.stdin.close()
            except (BrokenPipeError, OSError):
                pass
        threads.append(threading.Thread(target=feed))
    for t in threads:
        t.start()
    killer = threading.Timer(timeout_s, lambda: os.kill(p.pid, signal.SIGKILL))
    killer.start()
    _, status, usage = os.wait4(p.pid, 0)  # the rusage of this child alone
    killer.cancel()
    p.returncode = os.waitstatus_to_exitcode(status)
    for t in threads:
        t.join()
    if fin:
        fin.close()
    out, err = b"".join(chunks["out"]), b"".join(chunks["err"])
    rc = p.returncode
    rss_mb = usage.ru_maxrss / 1024.0
    dt = time.monotonic() - t0
    where = f"{label}: exit {rc}, {rss_mb:.0f} MiB, {dt:.2f} s"
    print(where)
    if dt >= timeout_s:
        failures.append(f"{where}: no answer within {timeout_s} s")
    if rc not in (0, 1, 2):
        failures.append(f"{where}: bad exit status; stderr={err[:300]!r}")
    if expect_exit is not None and rc != expect_exit:
        failures.append(f"{where}: expected exit {expect_exit}; stderr={err[:300]!r}")
    if rss_mb > max_rss_mb:
        failures.append(f"{where}: peak memory above {max_rss_mb} MiB")
    if rc in (1, 2) and err.strip():
        try:
            lines = err.decode("utf-8", "strict").strip().split("\n")
            if len(lines) != 1:
                raise ValueError(f"{len(lines)} lines")
            e = json.loads(lines[0])["error"]
            assert isinstance(e["code"], int) and e["category"]
            got = (e["category"], e["name"])
            if expect_code is not None and expect_code not in (got, e["category"]):
                failures.append(f"{where}: expected {expect_code}, got {got}: {e['message'][:200]}")
        except Exception as ex:  # noqa: BLE001
            failures.append(f"{where}: stderr is not one JSON error ({ex}): {err[:300]!r}")
    elif rc in (0, 1):
        try:
            json.loads(out.decode("utf-8", "strict"))
        except Exception as ex:  # noqa: BLE001
            failures.append(f"{where}: stdout is not UTF-8 JSON ({ex}): {out[:200]!r}")
    return rc, out, err, rss_mb


WS = ["--workspace-min", "0,0,0", "--workspace-max", "1,1,1"]

# 1. Extreme numbers in texts the library formats (no uninitialised bytes, no exit 3).
for v in ["1e61", "-1e61", "1e308", "-1e308", "4.9e-324", "1e-320"]:
    p = write(f"path_{v}.json", '{"steps":[{"point":[%s,0.5,0.5]},{"point":[0.5,%s,0.5]}]}' % (v, v))
    run(f"validate-path {v}", ["validate-path", "--path", p] + WS)
run("unknown option with invalid UTF-8", ["validate-path", "--\xff".encode("latin-1").decode("utf-8", "surrogateescape")],
    expect_exit=2)

if failures:
    print("\nFAILED:\n" + "\n".join(failures))
    sys.exit(1)
print("all hostile runs ended cleanly")
