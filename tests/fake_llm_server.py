"""A real HTTP chat server on loopback, scripted to misbehave, for the llm client tests.

Speaks both wire formats on one port: OpenAI ``POST /v1/chat/completions`` and Ollama
``POST /api/chat``; the answer is shaped after the path. Each request takes the next behaviour from
the script (the last one repeats); a behaviour may also be a callable ``(path, body) -> dict``:

- ``{"content": str, "finish_reason": "stop"|"length", "prompt_tokens": n, "completion_tokens": n}``
- ``{"status": 500, "body": "..."}`` / ``{"status": 429, "retry_after": "1"}`` / ``{"status": 400}``
- ``{"hang_s": 10}``: read the request, answer nothing; return early once the client hangs up
- ``{"raw_body": "not json"}``: a 200 whose body is not a chat response
- ``{"drop": True}``: close the connection without any answer
- any behaviour may add ``"delay_s"`` before answering.

It records every request (path and JSON body) and counts connections: ``open_connections`` (live
now), ``max_open_connections`` and ``total_connections``.
"""
from __future__ import annotations

import json
import select
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


def free_port() -> int:
    """A loopback port nobody listens on (bound once, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive unless the client says close: a leaking client shows
    server: _Server

    def setup(self):
        super().setup()
        self.server.fake._opened()

    def finish(self):
        try:
            super().finish()
        finally:
            self.server.fake._closed()

    def log_message(self, *args):  # keep test output clean
        pass

    def _client_gone(self) -> bool:
        readable, _, _ = select.select([self.connection], [], [], 0.05)
        if not readable:
            return False
        try:
            return self.connection.recv(1, socket.MSG_PEEK) == b""
        except OSError:
            return True

    def _send(self, status: int, payload: bytes, headers: dict | None = None):
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(payload)))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(payload)
        self.wfile.flush()

    def do_POST(self):
        length = int(self.headers.get("Content-Length", "0"))
        raw = self.rfile.read(length)
        try:
            body = json.loads(raw)
        except ValueError:
            body = None
        fake = self.server.fake
        behaviour = fake._next(self.path, body)
        if behaviour.get("delay_s"):
            time.sleep(behaviour["delay_s"])
        if self.path not in ("/v1/chat/completions", "/api/chat"):
            self._send(404, json.dumps({"error": f"no route {self.path}"}).encode())
            return
        if "hang_s" in behaviour:
            end = time.monotonic() + behaviour["hang_s"]
            while time.monotonic() < end and not self._client_gone():
                pass
            self.close_connection = True
            return
        if behaviour.get("drop"):
            self.close_connection = True
            return
        if "raw_body" in behaviour:
            self._send(behaviour.get("status", 200), behaviour["raw_body"].encode())
            return
        if "status" in behaviour and behaviour["status"] != 200:
            headers = {"Retry-After": behaviour["retry_after"]} if "retry_after" in behaviour else {}
            self._send(behaviour["status"], json.dumps({"error": behaviour.get("body", "scripted error")}).encode(),
                       headers)
            return
        content = behaviour.get("content", "")
        finish = behaviour.get("finish_reason", "stop")
        ptok, ctok = behaviour.get("prompt_tokens", 123), behaviour.get("completion_tokens", 45)
        model = (body or {}).get("model", "fake")
        if self.path == "/api/chat":
            payload = {"model": model, "created_at": "2026-01-01T00:00:00Z",
                       "message": {"role": "assistant", "content": content}, "done": True,
                       "done_reason": finish, "prompt_eval_count": ptok, "eval_count": ctok}
        else:
            payload = {"id": "chatcmpl-fake", "object": "chat.completion", "model": model,
                       "choices": [{"index": 0, "message": {"role": "assistant", "content": content},
                                    "finish_reason": finish}],
                       "usage": {"prompt_tokens": ptok, "completion_tokens": ctok, "total_tokens": ptok + ctok}}
        self._send(200, json.dumps(payload).encode())


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True


class FakeLLMServer:
    def __init__(self, script):
        self.script = list(script) if isinstance(script, (list, tuple)) else [script]
        self.requests: list[dict] = []
        self.open_connections = 0
        self.max_open_connections = 0
        self.total_connections = 0
        self._lock = threading.Lock()
        self._httpd = _Server(("127.0.0.1", 0), _Handler)
        self._httpd.fake = self
        self.port = self._httpd.server_address[1]
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05},
                                        daemon=True)

    # endpoints in the form each client expects
    @property
    def openai_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/v1"

    @property
    def ollama_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def url(self, api: str) -> str:
        return self.openai_url if api == "openai" else self.ollama_url

    def _next(self, path, body) -> dict:
        with self._lock:
            i = len(self.requests)
            self.requests.append({"path": path, "body": body})
            b = self.script[min(i, len(self.script) - 1)]
        return b(path, body) if callable(b) else dict(b)

    def _opened(self):
        with self._lock:
            self.open_connections += 1
            self.total_connections += 1
            self.max_open_connections = max(self.max_open_connections, self.open_connections)

    def _closed(self):
        with self._lock:
            self.open_connections -= 1

    def wait_idle(self, timeout_s: float = 3.0) -> int:
        """Open connections once things settle (0 unless somebody keeps a socket open)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and self.open_connections:
            time.sleep(0.02)
        return self.open_connections

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)
