# SPDX-License-Identifier: Apache-2.0
"""End-to-end test of examples/http_vlm against a fake VLM on 127.0.0.1.

The fake server checks each request's shape (the OpenAI vision message: a text part and
a PNG data URL whose base64 decodes to a PNG of the built-in scene's 320x240), answers an
unreadable text first and a clean ASM answer second, so the example's output shows the
re-ask: two texts, the objects with normalised and pixel points. It also checks that a
malformed answer every time ends in the parser's error JSON with exit code 1.

Usage: http_vlm_fake_server.py <gvla_example_http_vlm binary>
"""
import base64
import http.server
import json
import struct
import subprocess
import sys
import threading

CLEAN = "<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)],[mat,(0.7, 0.5),(0.72, 0.52),(0.75, 0.55)]]</ans>"


class Fake(http.server.BaseHTTPRequestHandler):
    answers = []
    problems = []
    calls = 0

    def log_message(self, *args):
        pass

    def do_POST(self):
        n = int(self.headers.get("Content-Length", "0"))
        body = json.loads(self.rfile.read(n))
        Fake.problems.extend(check_request(body))
        text = Fake.answers[min(Fake.calls, len(Fake.answers) - 1)]
        Fake.calls += 1
        out = json.dumps({"choices": [{"index": 0, "message": {"role": "assistant", "content": text},
                                       "finish_reason": "stop"}]}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(out)))
        self.end_headers()
        self.wfile.write(out)


def check_request(body):
    problems = []
    user = body["messages"][0]
    if user["role"] != "user" or len(user["content"]) != 2:
        return [f"first message is not a user message with two parts: {user}"]
    text, image = user["content"]
    if text["type"] != "text" or "<quest>pick up the cube</quest>" not in text["text"]:
        problems.append("the text part is not the ASM prompt of the instruction")
    url = image["image_url"]["url"]
    prefix = "data:image/png;base64,"
    if image["type"] != "image_url" or not url.startswith(prefix):
        return problems + ["the image part is not a PNG data URL"]
    png = base64.b64decode(url[len(prefix):], validate=True)
    if png[:8] != b"\x89PNG\r\n\x1a\n" or png[12:16] != b"IHDR":
        return problems + ["the data URL is not a PNG"]
    w, h = struct.unpack(">II", png[16:24])
    if (w, h) != (320, 240):
        problems.append(f"the PNG is {w}x{h}, expected the built-in scene's 320x240")
    return problems


def run(binary, port, answers):
    Fake.answers, Fake.calls = answers, 0
    p = subprocess.run([binary, "--url", f"http://127.0.0.1:{port}", "--model", "fake-vlm",
                        "--instruction", "pick up the cube", "--locate-only", "--http-attempts", "1", "--timeout", "30"],
                       capture_output=True, text=True, timeout=120)
    return p


def main():
    binary = sys.argv[1]
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Fake)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    port = server.server_address[1]
    try:
        p = run(binary, port, ["I see a cube on a mat.", CLEAN])
        if p.returncode != 0:
            sys.exit(f"exit {p.returncode}: {p.stderr}")
        out = json.loads(p.stdout)
        assert Fake.calls == 2, Fake.calls
        assert out["texts"] == ["I see a cube on a mat.", CLEAN], out["texts"]
        assert [o["label"] for o in out["objects"]] == ["cube", "mat"], out["objects"]
        assert [o["role"] for o in out["objects"]] == ["target", "other"], out["objects"]
        cube = out["objects"][0]
        assert abs(cube["points_n"][0][0] - 0.25) < 1e-12 and abs(cube["points_n"][0][1] - 0.21) < 1e-12
        u, v = cube["points_px"][0]  # normalized_to_pixel: x * W - 0.5, (1 - y) * H - 0.5
        assert abs(u - 79.5) < 1e-9 and abs(v - 189.1) < 1e-9, (u, v)
        assert out["frame"] == {"source": "built-in synthetic scene", "width": 320, "height": 240}, out["frame"]

        p = run(binary, port, ["<ans>[[cube,(0.2, 0.3, 0.4)]]</ans>"])
        assert p.returncode == 1, p.returncode
        err = json.loads(p.stderr.strip().splitlines()[-1])["error"]
        assert err["category"] == "gvla.parse" and err["name"] == "bad tuple", err
        assert "after 3 attempts" in err["message"], err
        assert Fake.calls == 3, Fake.calls
    finally:
        server.shutdown()
    if Fake.problems:
        sys.exit("request problems: " + "; ".join(Fake.problems))
    print("http_vlm against the fake server: 2 runs, 5 requests, ok")


if __name__ == "__main__":
    main()
