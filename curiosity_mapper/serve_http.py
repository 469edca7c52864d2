"""The policy server's HTTP interface: one request logic, three servers.

:class:`HttpApi` decides every answer (``POST /act``, ``GET /health``,
``GET /info``, JSON errors with a reason). Three servers carry it, each
measured against the others by ``bench serve``:

- ``aiohttp``: one asyncio event loop on one thread, aiohttp's C parser; a
  request waiting for its inference pass is a future, not a thread, so
  hundreds of open connections cost no more threads than one.
- ``uvicorn``: the same model with less Python per request: uvicorn's
  httptools protocol on a uvloop event loop, and a bare ASGI callable (no
  framework) in front of :class:`HttpApi`.
- ``stdlib``: ``ThreadingHTTPServer``, one thread per connection, no
  dependency beyond Python.

All three have the listen backlog :data:`BACKLOG` and answer a full inference
queue with 503 and ``Retry-After``, never a reset.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import urlsplit

import numpy as np
from aiohttp import web

from curiosity_mapper.policy_server import (
    ANSWER_TIMEOUT_S,
    HTTP_SERVERS,
    BadRequest,
    Batcher,
    Overloaded,
    PolicyServer,
)

log = logging.getLogger("serve")

BACKLOG = 1024  # HTTP listen backlog (the stdlib's 5 reset connections under a burst)

Answer = tuple[int, dict, dict]  # status, JSON document, extra headers


ROUTES = {"/act": "POST", "/health": "GET", "/info": "GET"}  # path -> its one method
ENDPOINTS = ", ".join(f"{method} {path}" for path, method in ROUTES.items())


class HttpApi:
    """Every HTTP answer, whatever server carries it."""

    def __init__(self, server: PolicyServer, max_body: int) -> None:
        self.server, self.max_body = server, max_body

    def refuse(self, status: int, reason: str, headers: dict | None = None) -> Answer:
        self.server.refused()
        return status, {"error": reason}, headers or {}

    def refusal(self, exc: BadRequest) -> Answer:
        """The answer to a refused request (503 + Retry-After when overloaded)."""
        if isinstance(exc, Overloaded):
            return self.refuse(503, str(exc), {"Retry-After": "1"})
        return self.refuse(exc.status, str(exc))

    def before_body(self, method: str, path: str, length: str | None) -> Answer | None:
        """The answer decided by the request line and headers alone (every
        GET, every refusal), or None: a ``POST /act`` whose body is to be read."""
        allowed = ROUTES.get(path)
        if allowed is None:
            return self.refuse(404, f"no such endpoint: {method} {path} (try {ENDPOINTS})")
        if method != allowed:
            return self.refuse(405, f"{path} takes {allowed}, not {method}", {"Allow": allowed})
        if path == "/health":
            return 200, self.server.health(), {}
        if path == "/info":
            return 200, self.server.info(), {}
        if length is None or not length.isdigit():
            return self.refuse(411, "a Content-Length header is required")
        if int(length) > self.max_body:
            return self.refuse(413, f"body of {length} bytes exceeds {self.max_body}")
        return None

    @staticmethod
    def closes(answer: Answer) -> bool:
        """Whether an answer decided from the headers ends the connection: a
        refused body (413) is never read, and would poison the next request."""
        return answer[0] == 413

    def parse(self, raw: bytes) -> tuple[np.ndarray, bool]:
        """(rows, batched) from a body, or :class:`BadRequest` saying why."""
        try:
            doc = json.loads(raw, parse_constant=lambda c: math.nan)
        except (ValueError, UnicodeDecodeError, RecursionError) as exc:  # also [[[[... nested deep
            raise BadRequest(f"body is not JSON: {exc}") from None
        if not isinstance(doc, dict) or "observation" not in doc:
            raise BadRequest('expected a JSON object {"observation": [...]}')
        return self.server.observations(doc["observation"])

    @staticmethod
    def answer(actions: np.ndarray, version: int, batched: bool) -> Answer:
        if batched:
            return 200, {"actions": actions.tolist(), "policy_version": version}, {}
        return 200, {"action": actions[0].tolist(), "policy_version": version}, {}

    def act_sync(self, raw: bytes, infer) -> Answer:
        try:
            obs, batched = self.parse(raw)
            return self.answer(*infer(obs), batched)
        except BadRequest as exc:
            return self.refusal(exc)

    async def act_async(self, raw: bytes, batcher: Batcher | None) -> Answer:
        """``POST /act`` on an event loop: the request waits for its batch as a
        future, resolved from the inference thread."""
        if batcher is None:
            return self.act_sync(raw, self.server.act)
        loop = asyncio.get_running_loop()
        try:
            obs, batched = self.parse(raw)
            future = loop.create_future()

            def done(actions: np.ndarray, version: int) -> None:  # the inference thread
                loop.call_soon_threadsafe(_resolve, future, (actions, version))

            batcher.submit(obs, done)
            try:
                actions, version = await asyncio.wait_for(future, ANSWER_TIMEOUT_S)
            except asyncio.TimeoutError:  # not the builtin TimeoutError before Python 3.11
                raise Overloaded.no_answer(ANSWER_TIMEOUT_S) from None
            return self.answer(actions, version, batched)
        except BadRequest as exc:
            return self.refusal(exc)


# -- the stdlib server ---------------------------------------------------------------


class _ThreadingServer(ThreadingHTTPServer):
    request_queue_size = BACKLOG
    daemon_threads = True


def _stdlib_server(api: HttpApi, host: str, port: int, batcher: Batcher | None):
    infer = batcher.act if batcher is not None else api.server.act

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"  # keep-alive: a robot loop reuses one connection
        # Headers and body are two writes: with Nagle on, the second waits for
        # the keep-alive client's delayed ACK, 40 ms per request.
        disable_nagle_algorithm = True

        def log_message(self, fmt, *args) -> None:
            log.debug("%s " + fmt, self.client_address[0], *args)

        def _send(self, answer: Answer) -> None:
            status, doc, headers = answer
            body = json.dumps(doc).encode()
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            for name, value in headers.items():
                self.send_header(name, value)
            if self.close_connection:  # so that a keep-alive client opens a new one
                self.send_header("Connection", "close")
            self.end_headers()
            if self.command != "HEAD":  # a HEAD answer has the headers alone
                self.wfile.write(body)

        def _handle(self) -> None:
            length = self.headers.get("Content-Length")
            path = urlsplit(self.path).path  # the other servers match without the query
            early = api.before_body(self.command, path, length)
            if early is not None:
                # a body refused unread would be read as the next request
                if api.closes(early) or (length or "0") != "0":
                    self.close_connection = True
                self._send(early)
                return
            self._send(api.act_sync(self.rfile.read(int(length)), infer))

        do_GET = do_POST = do_PUT = do_DELETE = do_PATCH = do_HEAD = do_OPTIONS = _handle

    return _ThreadingServer((host, port), Handler)


# -- the aiohttp server --------------------------------------------------------------


class AioHttpServer:
    """aiohttp on its own event loop thread, with the stdlib server's methods
    (``serve_forever``, ``shutdown``, ``server_close``, ``server_address``)."""

    def __init__(self, api: HttpApi, host: str, port: int, batcher: Batcher | None) -> None:
        self.api, self.batcher = api, batcher
        self._sock = _listen(host, port)
        self.server_address = self._sock.getsockname()[:2]
        self._loop = asyncio.new_event_loop()
        self._stopped = threading.Event()
        self._stop: asyncio.Event | None = None
        app = web.Application(client_max_size=api.max_body + 1)
        app.router.add_route("*", "/{path:.*}", self._handle)
        # lingering_time 0: a refused body is not drained (the stdlib server closes too)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False, lingering_time=0.0)

    @staticmethod
    def _reply(answer: Answer) -> web.Response:
        status, doc, headers = answer
        return web.Response(
            status=status,
            body=json.dumps(doc).encode(),
            content_type="application/json",
            headers=headers,
        )

    async def _handle(self, request):
        early = self.api.before_body(
            request.method, request.path, request.headers.get("Content-Length")
        )
        if early is not None:
            response = self._reply(early)
            if self.api.closes(early):
                response.force_close()
            return response
        return self._reply(await self.api.act_async(await request.read(), self.batcher))

    def serve_forever(self) -> None:
        asyncio.set_event_loop(self._loop)

        async def main() -> None:
            self._stop = asyncio.Event()
            await self._runner.setup()
            await web.SockSite(self._runner, self._sock).start()
            await self._stop.wait()
            await self._runner.cleanup()

        try:
            self._loop.run_until_complete(main())
        finally:
            self._stopped.set()

    def shutdown(self) -> None:
        if self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
            self._stopped.wait(10)

    def server_close(self) -> None:
        self._sock.close()
        if self._stopped.is_set():
            self._loop.close()


# -- the uvicorn server --------------------------------------------------------------


class UvicornServer:
    """uvicorn (httptools, uvloop) on its own thread, with the stdlib server's
    methods, serving a bare ASGI callable."""

    KEEP_ALIVE_S = 75.0  # uvicorn's 5 s default would drop a robot that pauses

    def __init__(self, api: HttpApi, host: str, port: int, batcher: Batcher | None) -> None:
        import uvicorn

        self.api, self.batcher = api, batcher
        self._sock = _listen(host, port)
        self.server_address = self._sock.getsockname()[:2]
        config = uvicorn.Config(
            self._asgi,
            http="httptools",
            loop="none",  # serve_forever runs it on its own loop
            interface="asgi3",
            lifespan="off",
            ws="none",  # HTTP only: an upgrade request is not handed to the callable
            proxy_headers=False,  # no X-Forwarded-* rewriting: a bare server
            access_log=False,
            log_config=None,
            backlog=BACKLOG,
            timeout_keep_alive=self.KEEP_ALIVE_S,
            timeout_graceful_shutdown=5,  # a client stalled mid-body must not hold shutdown
        )
        self._server = uvicorn.Server(config)
        self._stopped = threading.Event()

    async def _asgi(self, scope, receive, send) -> None:
        length = None
        for name, value in scope["headers"]:
            if name == b"content-length":
                length = value.decode("latin-1")
        answer = self.api.before_body(scope["method"], scope["path"], length)
        close = answer is not None and self.api.closes(answer)
        if answer is None:
            chunks, more = [], True
            while more:
                message = await receive()
                if message["type"] == "http.disconnect":
                    return
                chunks.append(message.get("body", b""))
                more = message.get("more_body", False)
            answer = await self.api.act_async(b"".join(chunks), self.batcher)
        status, doc, extra = answer
        body = json.dumps(doc).encode()
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),  # else uvicorn sends it chunked
        ]
        headers += [(k.lower().encode(), str(v).encode()) for k, v in extra.items()]
        if close:
            headers.append((b"connection", b"close"))
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    def serve_forever(self) -> None:
        try:
            import uvloop

            loop = uvloop.new_event_loop()
        except ImportError:  # no uvloop on this platform: asyncio's own loop
            loop = asyncio.new_event_loop()
        try:
            loop.run_until_complete(self._server.serve(sockets=[self._sock]))
        finally:
            loop.close()
            self._stopped.set()

    def shutdown(self) -> None:
        self._server.should_exit = True
        self._stopped.wait(10)

    def server_close(self) -> None:
        self._sock.close()


def _listen(host: str, port: int) -> socket.socket:
    """The event-loop servers' listening socket, with the backlog of all three."""
    return socket.create_server((host, port), backlog=BACKLOG, reuse_port=False)


def _resolve(future: asyncio.Future, value) -> None:
    if not future.done():  # a request that timed out no longer waits
        future.set_result(value)


def make_http_server(
    server: PolicyServer,
    host: str,
    port: int,
    max_body: int,
    batcher: Batcher | None = None,
    kind: str = "aiohttp",
):
    """An HTTP server (not yet serving: run ``serve_forever`` on a thread)."""
    api = HttpApi(server, max_body)
    if kind == "aiohttp":
        return AioHttpServer(api, host, port, batcher)
    if kind == "uvicorn":
        return UvicornServer(api, host, port, batcher)
    if kind == "stdlib":
        return _stdlib_server(api, host, port, batcher)
    raise ValueError(f"unknown HTTP server {kind!r} (choose from {', '.join(HTTP_SERVERS)})")
