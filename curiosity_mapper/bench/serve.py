"""``bench serve``: latency of one action request, over HTTP and over Zenoh;
with ``--connections``, throughput and latency under N concurrent clients.

A real ``serve`` process (its own OS process, loopback only) serves the
policy file; this process sends ``requests`` sequential requests through each
interface (HTTP with one keep-alive connection, as a robot loop would; Zenoh
``get`` on the server's queryable) and times each from send to decoded reply.
Observations are real ones, taken from env1 episodes under a random policy.
"""

from __future__ import annotations

import http.client
import json
import os
import subprocess
import sys
import time

import numpy as np
import torch

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import decode, encode
from curiosity_mapper.common.errors import RunFailed
from curiosity_mapper.common.policy import load_policy
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session


def _observations(n: int, seed: int = 0) -> np.ndarray:
    from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig

    env = ApartmentExploreEnv(EnvConfig(world="env1", pose_source="truth"))
    rng = np.random.default_rng(seed)
    out, (obs, _) = [], env.reset(seed=seed)
    while len(out) < n:
        out.append(obs)
        obs, _, term, trunc, _ = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        if term or trunc:
            obs, _ = env.reset()
    env.close()
    return np.asarray(out, dtype=np.float32)


def start_server(checkpoint: str, port: int, namespace: str, timeout: float = 60.0, extra=()):
    """A serve process on loopback; returns (process, its 'up' line)."""
    cmd = [
        sys.executable,
        "-m",
        "curiosity_mapper",
        "serve",
        "--checkpoint",
        checkpoint,
        "--http-port",
        "0",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--namespace",
        namespace,
        *extra,
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + timeout
    line = proc.stdout.readline()
    if not line or time.monotonic() > deadline:
        proc.kill()
        raise RunFailed(f"serve did not start: {proc.stderr.read()[-2000:]}")
    return proc, json.loads(line)


def _stop(proc) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()


def _percentiles(ms: list[float]) -> tuple[float, float]:
    return round(float(np.percentile(ms, 50)), 3), round(float(np.percentile(ms, 99)), 3)


def _http_sequential(port: int, obs, requests: int, batch: int, served: list) -> list[float]:
    """Milliseconds of ``requests`` POST /act, one at a time on one connection."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    ms = []
    for i in range(requests):
        rows = obs[(i * batch) % len(obs) :][:batch]
        body = json.dumps({"observation": rows[0].tolist() if batch == 1 else rows.tolist()})
        t0 = time.perf_counter()
        conn.request("POST", "/act", body, {"Content-Type": "application/json"})
        reply = json.loads(conn.getresponse().read())
        ms.append(1000 * (time.perf_counter() - t0))
        if i < 50:
            got = reply["action"] if batch == 1 else reply["actions"]
            served.append((rows, np.asarray(got)))
    conn.close()
    return ms


def _zenoh_sequential(session, key: str, obs, requests: int, batch: int, served: list):
    """Milliseconds of ``requests`` act queries, one at a time."""
    ms = []
    for i in range(requests):
        rows = obs[(i * batch) % len(obs) :][:batch]
        t0 = time.perf_counter()
        replies = list(session.get(key, payload=encode("act", observation=rows), timeout=10.0))
        msg = decode(replies[0].ok.payload.to_bytes(), expect="act.reply")
        ms.append(1000 * (time.perf_counter() - t0))
        if i < 50:
            served.append((rows, msg["actions"].reshape(len(rows), 2)))
    return ms


def bench_serve(checkpoint: str, requests: int = 2000, batch: int = 1, log=print) -> dict:
    obs = _observations(min(requests * batch, 5000))
    actor, _ = load_policy(checkpoint)
    port = free_tcp_port()
    ns = f"benchserve{port}"
    proc, up = start_server(checkpoint, port, ns)
    log(f"[bench serve] server pid {proc.pid}: http port {up['http_port']}, key {up['key']}")
    served = []  # (observations, the actions served for them): the first 50 of each
    try:
        http_ms = _http_sequential(up["http_port"], obs, requests, batch, served)
        log(
            f"[bench serve] http: p50 {np.percentile(http_ms, 50):.2f} ms, "
            f"p99 {np.percentile(http_ms, 99):.2f} ms"
        )
        zopts = ZenohOptions(mode="client", connect=[f"tcp/127.0.0.1:{port}"], namespace=ns)
        with open_session(zopts) as session:
            key = keys.serve_act(ns, up["server_id"])
            zenoh_ms = _zenoh_sequential(session, key, obs, requests, batch, served)
        log(
            f"[bench serve] zenoh: p50 {np.percentile(zenoh_ms, 50):.2f} ms, "
            f"p99 {np.percentile(zenoh_ms, 99):.2f} ms"
        )
    finally:
        _stop(proc)
    with torch.no_grad():
        err = max(
            float(
                np.abs(actor(torch.from_numpy(r)).numpy().reshape(-1, 2) - a.reshape(-1, 2)).max()
            )
            for r, a in served
        )
    http_p50, http_p99 = _percentiles(http_ms)
    zenoh_p50, zenoh_p99 = _percentiles(zenoh_ms)
    return {
        "p50_ms": http_p50,
        "p99_ms": http_p99,
        "requests": requests,
        "batch": batch,
        "http_p50_ms": http_p50,
        "http_p99_ms": http_p99,
        "zenoh_p50_ms": zenoh_p50,
        "zenoh_p99_ms": zenoh_p99,
        "zenoh_requests": requests,
        "max_abs_diff_vs_checkpoint": err,
        "server_exit_code": proc.returncode,
    }


# -- under load -------------------------------------------------------------------


async def _http_client(port: int, body: bytes, stop_at: float, lat: list, errors: list) -> None:
    """One keep-alive connection sending POST /act back to back until
    ``stop_at``; a reset or a non-200 answer counts as an error (then it
    connects again)."""
    import asyncio

    head = (
        f"POST /act HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    ).encode()
    request = head + body
    reader = writer = None
    while time.perf_counter() < stop_at:
        try:
            if writer is None:
                reader, writer = await asyncio.open_connection("127.0.0.1", port)
            t0 = time.perf_counter()
            writer.write(request)
            status_line = await reader.readline()
            length = 0
            while (line := await reader.readline()) not in (b"\r\n", b""):
                if line.lower().startswith(b"content-length:"):
                    length = int(line.split(b":")[1])
            await reader.readexactly(length)
            if not status_line.startswith(b"HTTP/1.1 200"):
                errors.append(status_line.decode(errors="replace").strip() or "closed")
                continue
            lat.append(1000 * (time.perf_counter() - t0))
        except (OSError, asyncio.IncompleteReadError, ValueError) as exc:
            errors.append(type(exc).__name__)
            if writer is not None:
                writer.close()
            reader = writer = None
    if writer is not None:
        writer.close()


_WRK_UNITS = {"us": 1e-3, "ms": 1.0, "s": 1000.0, "m": 60_000.0}


def _wrk_ms(text: str) -> float:
    """wrk's '1.23ms' / '850.00us' / '1.02s' as milliseconds."""
    for unit in ("us", "ms", "s", "m"):
        if text.endswith(unit):
            return float(text[: -len(unit)]) * _WRK_UNITS[unit]
    raise ValueError(f"not a wrk latency: {text!r}")


def parse_wrk(out: str) -> dict:
    """requests, requests/s, p50, p99 and errors from ``wrk --latency`` output."""
    import re

    found = {}
    for name, pattern in (("p50", r"^\s+50%\s+(\S+)"), ("p99", r"^\s+99%\s+(\S+)")):
        m = re.search(pattern, out, re.M)
        if m is None:
            raise RunFailed(f"wrk printed no {name} latency:\n{out[-1500:]}")
        found[name] = round(_wrk_ms(m.group(1)), 3)
    m = re.search(r"^\s+(\d+) requests in", out, re.M)
    rate = re.search(r"^Requests/sec:\s+([\d.]+)", out, re.M)
    if m is None or rate is None:
        raise RunFailed(f"wrk printed no request count:\n{out[-1500:]}")
    errors, kinds = 0, []
    sock = re.search(r"Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)", out)
    if sock:
        for kind, n in zip(("connect", "read", "write", "timeout"), sock.groups(), strict=True):
            if int(n):
                errors += int(n)
                kinds.append(f"socket {kind}")
    non2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    if non2xx:
        errors += int(non2xx.group(1))
        kinds.append("non-2xx")
    return {
        "requests": int(m.group(1)),
        "requests_per_s": float(rate.group(1)),
        "p50_ms": found["p50"],
        "p99_ms": found["p99"],
        "errors": errors,
        "error_kinds": kinds,
    }


def _wrk_point(port: int, body: bytes, n: int, seconds: float, script_dir) -> dict:
    """One point with wrk (a load generator none of us wrote): n connections
    over min(n, 2) threads, the same POST /act with one observation."""
    from pathlib import Path

    body_file = Path(script_dir) / "body.json"
    body_file.write_bytes(body)
    script = Path(script_dir) / "post.lua"
    script.write_text(
        'wrk.method = "POST"\nwrk.headers["Content-Type"] = "application/json"\n'
        f'local f = io.open("{body_file}", "rb")\nwrk.body = f:read("*a")\nf:close()\n'
    )
    cmd = [
        "wrk",
        f"-t{min(n, 2)}",
        f"-c{n}",
        f"-d{seconds:g}s",
        "--latency",
        "--timeout",
        "10s",
        "-s",
        str(script),
        f"http://127.0.0.1:{port}/act",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 60)
    if done.returncode != 0:
        raise RunFailed(f"wrk failed ({done.returncode}): {done.stderr[-1500:]}")
    return parse_wrk(done.stdout)


def _health(port: int) -> dict:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", "/health")
    doc = json.loads(conn.getresponse().read())
    conn.close()
    return doc


def _mean_batch(before: dict, after: dict) -> float:
    """Requests per forward pass between two /health answers."""
    forwards = max(after["forwards"] - before["forwards"], 1)
    return round((after["requests"] - before["requests"]) / forwards, 2)


def _point(interface: str, n: int, seconds: float, lat: list, errors: list, before, after):
    p50, p99 = _percentiles(lat) if lat else (None, None)
    return {
        "interface": interface,
        "connections": n,
        "seconds": seconds,
        "requests": len(lat),
        "requests_per_s": round(len(lat) / seconds, 1),
        "p50_ms": p50,
        "p99_ms": p99,
        "errors": len(errors),
        "error_kinds": sorted(set(errors))[:5],
        "mean_batch": _mean_batch(before, after),
    }


def load_generator(name: str) -> str:
    """``auto``: wrk where it is installed, else the built-in asyncio client."""
    import shutil

    if name == "auto":
        return "wrk" if shutil.which("wrk") else "python"
    if name == "wrk" and not shutil.which("wrk"):
        raise RunFailed("--load-generator wrk: no wrk on PATH (apt install wrk)")
    if name not in ("wrk", "python"):
        raise RunFailed(f"unknown load generator {name!r} (auto, wrk, python)")
    return name


def _http_load_point(
    generator: str, http_port: int, body: bytes, n: int, seconds: float, scratch: str
) -> dict:
    """One HTTP point: ``n`` closed-loop clients for ``seconds`` (wrk or asyncio)."""
    import asyncio

    before = _health(http_port)
    if generator == "wrk":
        point = _wrk_point(http_port, body, n, seconds, scratch)
        return {
            "interface": "http",
            "connections": n,
            "seconds": seconds,
            **point,
            "mean_batch": _mean_batch(before, _health(http_port)),
            "load_generator": "wrk",
        }
    lat, errors = [], []
    stop_at = time.perf_counter() + seconds

    async def clients():
        await asyncio.gather(
            *(_http_client(http_port, body, stop_at, lat, errors) for _ in range(n))
        )

    asyncio.run(clients())
    point = _point("http", n, seconds, lat, errors, before, _health(http_port))
    return {**point, "load_generator": "python"}


def _zenoh_load_point(session, key: str, payload: bytes, n: int, seconds: float, http_port: int):
    """One Zenoh point: ``n`` threads, one ``get`` at a time each, for ``seconds``."""
    import threading

    lat, errors = [], []
    before = _health(http_port)
    stop_at = time.perf_counter() + seconds

    def client():
        while time.perf_counter() < stop_at:
            t0 = time.perf_counter()
            replies = list(session.get(key, payload=payload, timeout=10.0))
            if len(replies) == 1 and replies[0].ok is not None:
                lat.append(1000 * (time.perf_counter() - t0))
            else:
                errors.append("error reply" if replies else "no reply")

    threads = [threading.Thread(target=client) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    point = _point("zenoh", n, seconds, lat, errors, before, _health(http_port))
    return {**point, "load_generator": "python threads"}


def bench_serve_load(
    checkpoint: str,
    connections: list[int],
    seconds: float = 10.0,
    log=print,
    extra=(),
    generator: str = "auto",
) -> list[dict]:
    """Closed-loop load, N concurrent clients per point, for HTTP (wrk, or one
    asyncio loop with N keep-alive connections) and Zenoh (N threads, one
    ``get`` at a time each) against one ``serve`` process: one record per point."""
    import tempfile

    generator = load_generator(generator)
    obs = _observations(64)
    body = json.dumps({"observation": obs[0].tolist()}).encode()
    port = free_tcp_port()
    ns = f"benchload{port}"
    proc, up = start_server(checkpoint, port, ns, extra=extra)
    http_port = up["http_port"]
    log(f"[bench serve] server pid {proc.pid}: http port {http_port}, key {up['key']}")
    out = []
    scratch = tempfile.TemporaryDirectory(prefix="bench-serve-")
    try:
        for n in connections:
            point = _http_load_point(generator, http_port, body, n, seconds, scratch.name)
            out.append({**point, "http_server": up["http_server"]})
            log(f"[bench serve] {json.dumps(out[-1])}")
        zopts = ZenohOptions(mode="client", connect=[f"tcp/127.0.0.1:{port}"], namespace=ns)
        with open_session(zopts) as session:
            key = keys.serve_act(ns, up["server_id"])
            payload = encode("act", observation=obs[:1])
            for n in connections:
                out.append(_zenoh_load_point(session, key, payload, n, seconds, http_port))
                log(f"[bench serve] {json.dumps(out[-1])}")
    finally:
        _stop(proc)
        scratch.cleanup()
    return out
