# SPDX-License-Identifier: Apache-2.0
"""gvla.OpenAIChat, gvla.OpenAIEmbedder and gvla.OpenAIVisionLocator against a loopback
OpenAI-style server in this process: the request bodies, good and malformed answers, the
retries (5xx, 429 with Retry-After), the time-outs and a refused connection, the GIL released
during a request, and the pipeline with an OpenAIChat as its LLM."""
import base64
import json
import re
import shutil
import socket
import ssl
import struct
import subprocess
import threading
import time
import zlib
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

import gvla

pytestmark = pytest.mark.skipif(not hasattr(gvla, "OpenAIChat"), reason="the module was built without gvla::http")

NO_KEY = "GVLA_TEST_NO_SUCH_VARIABLE"     # api_key_env that is never set: no Authorization header


def chat_body(text, reasoning=None, finish="stop"):
    msg = {"role": "assistant", "content": text}
    if reasoning is not None:
        msg["reasoning_content"] = reasoning
    return json.dumps({"choices": [{"index": 0, "message": msg, "finish_reason": finish}],
                       "usage": {"prompt_tokens": 11, "completion_tokens": 7}}).encode()


class Loopback:
    """The server's script: answers are popped in order (then `default`); each is
    (status, body bytes, headers dict, delay s) or a function of the request body giving one."""

    def __init__(self):
        self.requests = []
        self.answers = []
        self.default = (200, chat_body("ok"), {}, 0.0)
        self.stop = threading.Event()

    def next_answer(self, body):
        a = self.answers.pop(0) if self.answers else self.default
        return a(body) if callable(a) else a


def handler_for(lb):
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, *args):
            pass

        def do_POST(self):
            raw = self.rfile.read(int(self.headers.get("Content-Length", "0")))
            try:
                body = json.loads(raw)
            except ValueError:
                body = None
            lb.requests.append(dict(path=self.path, headers={k.lower(): v for k, v in self.headers.items()},
                                    body=body, time=time.monotonic()))
            status, payload, headers, delay = lb.next_answer(body)
            if delay and lb.stop.wait(delay):
                return
            try:
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(payload)))
                self.send_header("Connection", "close")
                for k, v in headers.items():
                    self.send_header(k, v)
                self.end_headers()
                self.wfile.write(payload)
            except OSError:
                pass                    # the client gave up (a time-out test)

    return Handler


@pytest.fixture
def server():
    lb = Loopback()
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler_for(lb))
    httpd.daemon_threads = True
    t = threading.Thread(target=httpd.serve_forever, kwargs=dict(poll_interval=0.02), daemon=True)
    t.start()
    lb.url = "http://127.0.0.1:%d" % httpd.server_address[1]
    yield lb
    lb.stop.set()
    httpd.shutdown()
    httpd.server_close()


def client(lb, **kw):
    args = dict(model="test-model", api_key_env=NO_KEY, read_timeout_s=2.0, call_timeout_s=2.0, backoff_initial_s=0.01)
    args.update(kw)
    return gvla.OpenAIChat(lb.url, **args)


MESSAGES = [{"role": "system", "content": "You plan paths."}, {"role": "user", "content": "lift the cube"}]


def test_a_good_answer_and_the_request_body(server):
    server.answers = [(200, chat_body("<think>first this</think>\n<ans>[]</ans>", finish="length"), {}, 0)]
    out = client(server).complete(MESSAGES, dict(temperature=0.0, max_tokens=64, stop=["</ans>"], seed=5,
                                                 constraint="none"))
    assert out == dict(text="<ans>[]</ans>", reasoning="first this", finish="length",
                       usage=dict(prompt_tokens=11, completion_tokens=7))
    (req,) = server.requests
    assert req["path"] == "/v1/chat/completions" and "authorization" not in req["headers"]
    b = req["body"]
    assert b["model"] == "test-model" and b["messages"] == MESSAGES and b["stream"] is False
    assert b["temperature"] == 0.0 and b["max_tokens"] == 64 and b["stop"] == ["</ans>"] and b["seed"] == 5
    assert "grammar" not in b


def test_options_are_optional_and_constraints_go_in_the_dialect_field(server):
    server.answers = [(200, chat_body("a", reasoning="r"), {}, 0)] * 3
    c = client(server, api_key="sk-test", chat_path="/chat")
    assert c.complete(MESSAGES)["reasoning"] == "r"
    c.complete(MESSAGES, dict(constraint="gbnf", constraint_text='root ::= "a"', temperature=None))
    client(server, dialect="vllm").complete(MESSAGES, dict(constraint="json_schema", constraint_text='{"type": "object"}'))
    first, second, third = server.requests
    assert first["path"] == "/chat" and first["headers"]["authorization"] == "Bearer sk-test"
    assert set(first["body"]) == {"model", "messages", "stream"}
    assert second["body"]["grammar"] == 'root ::= "a"' and "temperature" not in second["body"]
    assert third["body"]["guided_json"] == {"type": "object"}
    assert c.settings()["api_key"] == "<set>" and "sk-test" not in repr(c.settings())


def test_bad_options_and_messages(server):
    c = client(server)
    with pytest.raises(gvla.BackendError) as e:
        c.complete(MESSAGES, dict(constraint="gbnf"))                       # a grammar constraint needs its text
    assert e.value.code_name == "invalid_settings"
    with pytest.raises(gvla.BackendError) as e:
        c.complete(MESSAGES, dict(max_tokens=0))
    assert e.value.code_name == "invalid_settings" and "max_tokens" in e.value.message
    with pytest.raises(gvla.BackendError):
        c.complete(MESSAGES, dict(temperature=float("nan")))
    for bad, exc in [(dict(constraint="regex"), ValueError), (dict(temprature=0.1), ValueError),
                     (dict(stop="x"), TypeError), ("fast", TypeError)]:
        with pytest.raises(exc):
            c.complete(MESSAGES, bad)
    for bad, exc in [([{"role": "robot", "content": "x"}], ValueError), ([{"role": "user"}], ValueError),
                     ([{"role": "user", "content": "x", "name": "n"}], ValueError), ("hello", TypeError),
                     ([("user", "x")], TypeError), ([{"role": "user", "content": 3}], TypeError)]:
        with pytest.raises(exc):
            c.complete(bad)
    assert server.requests == []                                            # none of these was sent


def test_bad_settings_name_their_field():
    for kw, field in [(dict(), "base_url"), (dict(max_attempts=0), "max_attempts"),
                      (dict(read_timeout_s=0.0), "read_timeout_s"), (dict(backoff_max_s=0.1, backoff_initial_s=1.0), "backoff_max_s"),
                      (dict(chat_path="v1"), "chat_path"), (dict(extra_headers={"X": "a\nb"}), "extra_headers"),
                      (dict(tls_ca_file="/nonexistent/ca.pem"), "tls_ca_file")]:
        url = "ftp://host" if not kw else "http://127.0.0.1:1"
        with pytest.raises(gvla.BackendError) as e:
            gvla.OpenAIChat(url, **kw)
        assert e.value.code_name == "invalid_settings" and field in e.value.message, kw
    with pytest.raises(ValueError):
        gvla.OpenAIChat("http://127.0.0.1:1", dialect="tgi")
    with pytest.raises(TypeError):
        gvla.OpenAIChat("http://127.0.0.1:1", timeout=3)                   # a misspelt keyword
    with pytest.raises(ValueError):
        gvla.OpenAIChat("http://127.0.0.1:1", api_key="")
    s = gvla.OpenAIChat("http://127.0.0.1:1").settings()
    assert s["max_attempts"] == 4 and s["read_timeout_s"] == 300.0 and s["dialect"] == "llama_cpp"
    assert s["call_timeout_s"] == 600.0 and s["api_key_env"] == "OPENAI_API_KEY" and s["api_key"] is None
    assert s["tls_verify_peer"] is True and s["tls_ca_file"] == ""


def test_a_malformed_body_is_bad_response_and_not_retried(server):
    server.answers = [(200, b"this is not json", {}, 0), (200, b'{"choices": []}', {}, 0)]
    c = client(server, max_attempts=3)
    with pytest.raises(gvla.BackendError) as e:
        c.complete(MESSAGES)
    assert e.value.code_name == "bad_response" and len(server.requests) == 1
    with pytest.raises(gvla.BackendError) as e:
        c.complete(MESSAGES)
    assert e.value.code_name == "bad_response" and "choices" in e.value.message


def test_a_server_error_is_retried(server):
    server.answers = [(500, b'{"error": "busy"}', {}, 0), (503, b"", {}, 0), (200, chat_body("third time"), {}, 0)]
    assert client(server, max_attempts=3).complete(MESSAGES)["text"] == "third time"
    assert len(server.requests) == 3
    server.answers = [(500, b'{"error": "down"}', {}, 0)] * 2
    with pytest.raises(gvla.BackendError) as e:
        client(server, max_attempts=2).complete(MESSAGES)
    assert e.value.code_name == "server_error" and "500" in e.value.message


def test_4xx_is_not_retried(server):
    server.answers = [(400, b'{"error": "bad"}', {}, 0), (401, b"{}", {}, 0)]
    with pytest.raises(gvla.BackendError) as e:
        client(server).complete(MESSAGES)
    assert e.value.code_name == "bad_request"
    with pytest.raises(gvla.BackendError) as e:
        client(server).complete(MESSAGES)
    assert e.value.code_name == "unauthorized" and len(server.requests) == 2


def test_429_waits_for_retry_after(server):
    server.answers = [(429, b"{}", {"Retry-After": "0.4"}, 0), (200, chat_body("after the wait"), {}, 0)]
    assert client(server, backoff_initial_s=0.0).complete(MESSAGES)["text"] == "after the wait"
    first, second = server.requests
    assert second["time"] - first["time"] >= 0.38
    server.requests.clear()
    server.answers = [(429, b"{}", {"Retry-After": "100"}, 0)] * 2     # capped at retry_after_max_s
    t0 = time.monotonic()
    with pytest.raises(gvla.BackendError) as e:
        client(server, max_attempts=2, retry_after_max_s=0.1).complete(MESSAGES)
    assert e.value.code_name == "rate_limited" and time.monotonic() - t0 < 1.5 and len(server.requests) == 2


def test_a_slow_answer_times_out(server):
    server.answers = [(200, chat_body("too late"), {}, 1.5)]
    t0 = time.monotonic()
    with pytest.raises(gvla.BackendError) as e:
        client(server, read_timeout_s=0.3, max_attempts=1).complete(MESSAGES)
    assert e.value.code_name == "timeout" and time.monotonic() - t0 < 1.2


def test_a_refused_connection_is_unavailable():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                                   # nothing listens there now
    c = gvla.OpenAIChat(f"http://127.0.0.1:{port}", api_key_env=NO_KEY, max_attempts=2, backoff_initial_s=0.01)
    with pytest.raises(gvla.BackendError) as e:
        c.complete(MESSAGES)
    assert e.value.code_name == "unavailable" and e.value.category == "gvla.backend"


@pytest.fixture
def tls_server(tmp_path):
    """The loopback server behind TLS, with a self-signed certificate for IP 127.0.0.1 made
    by the openssl command (skipped where it is not installed)."""
    if shutil.which("openssl") is None:
        pytest.skip("the openssl command is not installed")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
                    "-keyout", str(key), "-out", str(cert), "-days", "1", "-subj", "/CN=gvla loopback",
                    "-addext", "subjectAltName=IP:127.0.0.1"], check=True, capture_output=True)
    lb = Loopback()
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler_for(lb))
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.load_cert_chain(str(cert), str(key))
    httpd.socket = ctx.wrap_socket(httpd.socket, server_side=True, do_handshake_on_connect=False)
    httpd.daemon_threads = True
    t = threading.Thread(target=httpd.serve_forever, kwargs=dict(poll_interval=0.02), daemon=True)
    t.start()
    lb.url = "https://127.0.0.1:%d" % httpd.server_address[1]
    lb.ca_file = str(cert)
    yield lb
    lb.stop.set()
    httpd.shutdown()
    httpd.server_close()


def test_https_verifies_the_server_certificate(tls_server):
    tls_server.answers = [(200, chat_body("over TLS"), {}, 0)] * 3
    assert client(tls_server, tls_ca_file=tls_server.ca_file).complete(MESSAGES)["text"] == "over TLS"
    assert tls_server.requests[-1]["body"]["messages"][1]["content"] == "lift the cube"
    with pytest.raises(gvla.BackendError) as e:                 # the system's store does not know it
        client(tls_server, max_attempts=3).complete(MESSAGES)
    assert e.value.code_name == "unavailable" and "certificate verification failed" in e.value.message
    assert client(tls_server, tls_verify_peer=False).complete(MESSAGES)["text"] == "over TLS"


def test_https_to_a_plain_http_server_is_a_tls_error(server):
    server.answers = [(200, chat_body("plain"), {}, 0)]
    c = gvla.OpenAIChat(server.url.replace("http://", "https://"), api_key_env=NO_KEY, read_timeout_s=2.0,
                        call_timeout_s=5.0, max_attempts=3)
    with pytest.raises(gvla.BackendError) as e:
        c.complete(MESSAGES)
    assert e.value.code_name == "unavailable" and "TLS handshake" in e.value.message


def test_the_gil_is_released_during_the_request(server):
    server.answers = [(200, chat_body("slow"), {}, 0.6)]
    ticks, stop = [], threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.01)

    t = threading.Thread(target=tick)
    t.start()
    time.sleep(0.05)
    t0 = time.monotonic()
    assert client(server).complete(MESSAGES)["text"] == "slow"
    t1 = time.monotonic()
    stop.set()
    t.join()
    assert t1 - t0 >= 0.55
    assert sum(t0 + 0.1 < x < t1 - 0.1 for x in ticks) >= 10       # the other thread ran meanwhile


def test_the_embedder(server):
    server.answers = [(200, json.dumps({"data": [{"embedding": [3, 4]}]}).encode(), {}, 0),
                      (200, json.dumps({"data": [{"embedding": [1, 0, 0]}]}).encode(), {}, 0)]
    e = gvla.OpenAIEmbedder(server.url, model="emb", api_key_env=NO_KEY)
    assert e.dimension == 0
    np.testing.assert_allclose(e.embed("hello"), [0.6, 0.8], rtol=1e-6)
    assert e.dimension == 2 and server.requests[0]["path"] == "/v1/embeddings"
    assert server.requests[0]["body"] == {"input": "hello", "model": "emb"}
    with pytest.raises(gvla.BackendError) as err:
        e.embed("other length")
    assert err.value.code_name == "bad_response"


# ----- The vision locator ------------------------------------------------------------------

def decode_png(data):
    """An 8-bit RGB PNG's pixels (H, W, 3), by the PNG specification (zlib and the five filters)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        chunk = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", chunk[:10])
            assert depth == 8 and colour == 2
        elif kind == b"IDAT":
            idat += chunk
    raw, stride = zlib.decompress(idat), w * 3
    out = np.zeros((h, stride), np.int32)
    for y in range(h):
        f, line = raw[y * (stride + 1)], np.frombuffer(raw, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        prev = out[y - 1] if y > 0 else np.zeros(stride, np.int32)
        cur = out[y]
        for x in range(stride):
            a = cur[x - 3] if x >= 3 else 0
            b, c = prev[x], (prev[x - 3] if x >= 3 else 0)
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (line[x] + p) & 255
    return out.reshape(h, w, 3).astype(np.uint8)


ANSWER = "<ans>[[cube, (0.25, 0.5), (0.3, 0.5), (0.3, 0.6)], [bowl, (0.7, 0.2), (0.7, 0.3), (0.8, 0.3)]]</ans>"


def frame(seed=3, h=12, w=20):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def vision(lb, **kw):
    args = dict(model="vlm", api_key_env=NO_KEY, read_timeout_s=2.0, call_timeout_s=2.0, backoff_initial_s=0.01)
    args.update(kw)
    return gvla.OpenAIVisionLocator(lb.url, **args)


def test_locate_objects_sends_the_frame_and_reads_the_points(server):
    rgb = frame()
    server.answers = [(200, chat_body(ANSWER), {}, 0)]
    out = vision(server, system_prompt="You see.").locate_objects(rgb, "put the cube in the bowl")
    assert [(o["label"], o["role"]) for o in out["objects"]] == [("cube", "target"), ("bowl", "other")]
    np.testing.assert_allclose(out["objects"][0]["points_n"], [[0.25, 0.5], [0.3, 0.5], [0.3, 0.6]])
    assert out["objects"][0]["points_n"].dtype == np.float64 and out["objects"][1]["negatives_n"].shape == (0, 2)
    assert out["texts"] == [ANSWER] and out["warnings"] == []
    (req,) = server.requests
    b = req["body"]
    assert b["model"] == "vlm" and b["temperature"] == 0 and b["messages"][0] == {"role": "system", "content": "You see."}
    text, image = b["messages"][1]["content"]
    assert text["type"] == "text" and "put the cube in the bowl" in text["text"]
    url = image["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    np.testing.assert_array_equal(decode_png(base64.b64decode(url.split(",", 1)[1], validate=True)), rgb)


def test_locate_returns_the_named_objects_points(server):
    server.answers = [(200, chat_body(ANSWER), {}, 0)] * 2
    v = vision(server)
    pts = v.locate(frame(), "Bowl ")
    np.testing.assert_allclose(pts, [[0.7, 0.2], [0.7, 0.3], [0.8, 0.3]])
    assert "<quest>Bowl </quest>" in server.requests[0]["body"]["messages"][0]["content"][0]["text"]
    assert v.locate(frame(), "spoon").shape == (6, 2)                  # no such label: every point


def test_an_unreadable_answer_is_asked_again_with_feedback(server):
    server.answers = [(200, chat_body("I see a cube."), {}, 0), (200, chat_body(ANSWER), {}, 0)]
    out = vision(server).locate_objects(frame(), "the cube")
    assert out["texts"] == ["I see a cube.", ANSWER]
    msgs = server.requests[1]["body"]["messages"]
    assert [m["role"] for m in msgs] == ["user", "assistant", "user"] and msgs[1]["content"] == "I see a cube."
    server.answers = [(200, chat_body("no idea"), {}, 0)] * 2
    ex = vision(server, max_answer_attempts=2).ask(frame(), "the cube")
    assert not ex["ok"] and ex["answer"] is None and ex["texts"] == ["no idea"] * 2 and len(ex["attempt_errors"]) == 2
    server.answers = [(200, chat_body("no idea"), {}, 0)]
    with pytest.raises(gvla.Error) as e:
        vision(server, max_answer_attempts=1).locate_objects(frame(), "the cube")
    assert e.value.category in ("gvla.parse", "gvla.perception")


def test_vision_errors(server):
    v = vision(server)
    with pytest.raises(TypeError):
        v.locate_objects(frame().astype(np.float32), "x")
    with pytest.raises(ValueError):
        v.locate_objects(frame()[:, :, 0], "x")
    with pytest.raises(ValueError):
        v.locate_objects(frame()[:, ::2], "x")
    with pytest.raises(gvla.CoreError) as e:
        v.locate_objects(np.zeros((0, 0, 3), np.uint8), "x")
    assert e.value.code_name == "empty_input"
    with pytest.raises(gvla.PerceptionError) as e:
        v.locate_objects(frame(), "")
    assert e.value.code_name == "empty_query"
    assert server.requests == []
    server.answers = [(500, b"{}", {}, 0)]
    with pytest.raises(gvla.BackendError) as e:
        vision(server, max_attempts=1).locate_objects(frame(), "x")
    assert e.value.code_name == "server_error"
    for kw, field in [(dict(max_image_side=4), "max_image_side"), (dict(max_answer_attempts=0), "max_answer_attempts"),
                      (dict(objects_template="no placeholder"), "objects_template"), (dict(max_attempts=0), "max_attempts"),
                      (dict(image_detail="huge"), "image_detail")]:
        with pytest.raises(gvla.BackendError) as e:
            gvla.OpenAIVisionLocator("http://127.0.0.1:1", **kw)
        assert e.value.code_name == "invalid_settings" and field in e.value.message, kw
    with pytest.raises(ValueError):
        gvla.OpenAIVisionLocator("http://127.0.0.1:1", coordinates="pixels")
    s = gvla.OpenAIVisionLocator("http://127.0.0.1:1", temperature=None, seed=4).settings()
    assert s["temperature"] is None and s["seed"] == 4 and s["max_image_side"] == 1536 and s["constraint"] == "none"


# ----- The pipeline with an OpenAIChat as its LLM ------------------------------------------

SCENE = gvla.synthetic_scene("tabletop", width=320, height=240)


def path_answer(body):
    """Above the target, down to it, Grasp, lift: read from the prompt's target line."""
    m = re.search(r"\(target\), \(([-\d.]+), ([-\d.]+), ([-\d.]+)\)", body["messages"][-1]["content"])
    x, y, z = map(float, m.groups())
    text = (f"<ans>[({x:.3f}, {y:.3f}, {min(z + 0.2, 1):.3f}), ({x:.3f}, {y:.3f}, {z:.3f}), "
            f"<action>Grasp</action>, ({x:.3f}, {y:.3f}, {min(z + 0.3, 1):.3f})]</ans>")
    return 200, chat_body(text), {}, 0


def test_run_pipeline_with_an_openai_chat_llm(server):
    server.answers = [path_answer]
    llm = client(server)
    r = gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], "lift the green block", llm=llm)
    assert r["ok"], r["failure"]
    assert r["target"] == "green block" and len(server.requests) == 1
    assert [s["kind"] for s in r["path"]] == ["point", "point", "action", "point"]
    assert [m["role"] for m in server.requests[0]["body"]["messages"]][-1] == "user"
    server.answers = [(500, b"{}", {}, 0)]
    r = gvla.run_pipeline(SCENE["rgb"], SCENE["depth"], SCENE["camera"], "lift the green block",
                          llm=client(server, max_attempts=1))
    assert not r["ok"] and r["failed_stage"] == "plan" and r["failure"]["category"] == "gvla.backend"
    # The client's gvla.BackendError keeps its code through the Python LLM protocol.
    assert r["failure"]["code_name"] == "server_error" and "HTTP 500" in r["failure"]["message"]
