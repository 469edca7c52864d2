"""``bench serve``: latency of one action request, over HTTP and over Zenoh.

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


def start_server(checkpoint: str, port: int, namespace: str, timeout: float = 60.0):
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


def _percentiles(ms: list[float]) -> tuple[float, float]:
    return round(float(np.percentile(ms, 50)), 3), round(float(np.percentile(ms, 99)), 3)


def bench_serve(checkpoint: str, requests: int = 2000, batch: int = 1, log=print) -> dict:
    obs = _observations(min(requests * batch, 5000))
    actor, _ = load_policy(checkpoint)
    port = free_tcp_port()
    ns = f"benchserve{port}"
    proc, up = start_server(checkpoint, port, ns)
    log(f"[bench serve] server pid {proc.pid}: http port {up['http_port']}, key {up['key']}")
    try:
        conn = http.client.HTTPConnection("127.0.0.1", up["http_port"], timeout=10)
        http_ms, served = [], []
        for i in range(requests):
            rows = obs[(i * batch) % len(obs) :][:batch]
            body = json.dumps({"observation": rows[0].tolist() if batch == 1 else rows.tolist()})
            t0 = time.perf_counter()
            conn.request("POST", "/act", body, {"Content-Type": "application/json"})
            reply = json.loads(conn.getresponse().read())
            http_ms.append(1000 * (time.perf_counter() - t0))
            if i < 50:
                got = reply["action"] if batch == 1 else reply["actions"]
                served.append((rows, np.asarray(got)))
        conn.close()
        log(
            f"[bench serve] http: p50 {np.percentile(http_ms, 50):.2f} ms, "
            f"p99 {np.percentile(http_ms, 99):.2f} ms"
        )
        zenoh_ms = []
        zopts = ZenohOptions(mode="client", connect=[f"tcp/127.0.0.1:{port}"], namespace=ns)
        with open_session(zopts) as session:
            key = keys.serve_act(ns, up["server_id"])
            for i in range(requests):
                rows = obs[(i * batch) % len(obs) :][:batch]
                t0 = time.perf_counter()
                replies = list(
                    session.get(key, payload=encode("act", observation=rows), timeout=10.0)
                )
                msg = decode(replies[0].ok.payload.to_bytes(), expect="act.reply")
                zenoh_ms.append(1000 * (time.perf_counter() - t0))
                if i < 50:
                    served.append((rows, msg["actions"].reshape(len(rows), 2)))
        log(
            f"[bench serve] zenoh: p50 {np.percentile(zenoh_ms, 50):.2f} ms, "
            f"p99 {np.percentile(zenoh_ms, 99):.2f} ms"
        )
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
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
