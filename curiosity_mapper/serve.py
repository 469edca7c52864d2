"""``curiosity-mapper serve``: a trained policy behind Zenoh and HTTP.

The policy comes from a file (``--checkpoint``: a shipped policy or a training
checkpoint) or follows a live learner (``--follow``: the newest published
weights, fetched at start from ``weights_query``). The network and its version
are one immutable pair swapped by a single assignment, so a request is always
answered by one consistent version, never by weights half-way through a swap.

Interfaces (the contract):

- Zenoh queryable ``<ns>/serve/<id>/act``: an ``act`` message (observations,
  one row each) in, an ``act.reply`` (actions, policy version) or an error
  reply saying why out.
- HTTP (:mod:`serve_http`: aiohttp by default, ``--http-server stdlib`` for the
  standard library's; HTTP/1.1 keep-alive): ``POST /act`` with
  ``{"observation": [...]}`` (or a list of observations for a batch) ->
  ``{"action": [v, w], "policy_version": n}`` (``"actions"`` for a batch);
  ``GET /health``; ``GET /info`` (observation layout, action bounds, version,
  checkpoint). Bad input gets a 4xx with ``{"error": reason}``.

Under load, requests from every client, HTTP and Zenoh, go into
one queue; one inference thread takes whatever is waiting (up to
``--max-batch`` observations; ``--batch-window`` ms more for stragglers,
default 0: only what is already there) and answers all of them with one
forward pass, as SEED RL's central inference and Triton's dynamic batcher do.
The pass is :mod:`~curiosity_mapper.common.rowwise`'s kernel, which computes
every row on its own in a fixed order: an answer never depends on the
requests it shared a pass with (bit for bit, tests/test_serve.py), and it is
within 1e-6 of torch's network. (Torch's matrix product takes other MKL
kernels for other row counts, 3.9e-7 apart; padding every pass to 16 rows
made it batch-independent but cost a 16-row product for one client.) A full
queue (``--max-queue``) answers 503 with ``Retry-After`` (Zenoh: an error
reply), never a reset; the HTTP listen backlog is 1024.
"""

from __future__ import annotations

import copy
import gc
import json
import logging
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode, error_payload
from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError, RunFailed
from curiosity_mapper.common.policy import load_policy
from curiosity_mapper.policy_server import (
    HTTP_SERVERS,
    BadRequest,
    Batcher,
    Overloaded,
    PolicyServer,
)

log = logging.getLogger("serve")


@dataclass
class ServeConfig:
    """The policy server."""

    checkpoint: str = param("", "policy file or training checkpoint to serve")
    follow: bool = param(False, "serve the live learner's newest weights instead")
    server_id: str = param("policy0", "this server's id (Zenoh key <ns>/serve/<id>/act)")
    http_host: str = param("127.0.0.1", "HTTP address to bind (0.0.0.0: every interface)")
    http_port: int = param(8080, "HTTP port (0: pick a free one; -1: no HTTP)")
    http_server: str = param(
        "aiohttp",
        "aiohttp (one event loop, C parser), uvicorn (httptools on uvloop, a bare ASGI "
        "callable) or stdlib (a thread per connection); bench serve measures each",
    )
    max_batch: int = param(1024, "most observations in one forward pass (and so in one request)")
    batch_window: float = param(
        0.0,
        "ms the inference loop waits for more requests once one is there (0: it takes only "
        "what is already waiting)",
    )
    max_queue: int = param(1024, "requests waiting for inference before new ones get 503")
    max_body: int = param(4_000_000, "largest HTTP request body, bytes")
    weights_timeout: float = param(60.0, "--follow: wait this long for the first weights, s")
    verify_key: str = param(
        "", "--follow: load only weights signed by the learner's key (PEM)", metavar="PEM"
    )
    threads: int = param(
        1, "torch threads (loading only: inference runs the one-thread row-wise kernel)"
    )

    def __post_init__(self) -> None:
        if bool(self.checkpoint) == bool(self.follow):
            raise ConfigError("give exactly one of --checkpoint PATH or --follow")
        if self.checkpoint:
            from curiosity_mapper.actors.explorer import is_explorer_file

            if is_explorer_file(self.checkpoint):  # a planner over a map, not obs -> action
                raise ConfigError(
                    f"{self.checkpoint} is an explorer file: it plans on the SLAM map and "
                    "pose, not from one observation, so serve cannot answer for it; run it "
                    "with `curiosity-mapper ros2 explore --policy FILE`, or evaluate and compare"
                )
        if self.max_batch < 1 or self.max_body < 1 or self.threads < 1 or self.max_queue < 1:
            raise ConfigError("--max-batch, --max-body, --max-queue and --threads must be >= 1")
        if not self.batch_window >= 0:
            raise ConfigError("--batch-window must be >= 0 ms")
        if self.http_port > 65535:
            raise ConfigError(f"--http-port {self.http_port}: a port is 0-65535 (or -1: no HTTP)")
        if self.http_server not in HTTP_SERVERS:
            raise ConfigError(
                f"--http-server must be one of {', '.join(HTTP_SERVERS)}, got {self.http_server!r}"
            )
        keys.check_id(self.server_id, "server id")


def on_zenoh_query(server: PolicyServer, query, batcher: Batcher | None = None) -> None:
    """Answer one act query; with a batcher, from the inference thread (the
    query is held until then, never blocking Zenoh's callback thread)."""
    payload = query.payload.to_bytes() if query.payload is not None else b""
    try:
        msg = decode(payload, expect="act")
        obs = server.check(np.asarray(msg["observation"], dtype=np.float64))
    except (CodecError, BadRequest) as exc:
        server.refused()
        query.reply_err(error_payload(str(exc)))
        return

    def reply(actions: np.ndarray, version: int) -> None:
        query.reply(query.key_expr, encode("act.reply", actions=actions, policy_version=version))

    if batcher is None:
        reply(*server.act(obs))
        return
    try:
        batcher.submit(obs, reply)
    except Overloaded as exc:  # full, or shutting down
        query.reply_err(error_payload(str(exc)))


# -- the process ----------------------------------------------------------------


def _initial(cfg: ServeConfig, session, namespace: str, hint: str = "", stop=None):
    """(server, follow): ``follow`` is (receiver, local policy) with --follow, else
    None; (None, None) when ``stop`` came before a learner's first weights."""
    if cfg.checkpoint:
        actor, meta = load_policy(cfg.checkpoint)
        return PolicyServer(
            actor,
            meta,
            int(meta["policy_version"]),
            f"checkpoint {Path(cfg.checkpoint)}",
            cfg.max_batch,
        ), None
    from curiosity_mapper.actors.weights import WeightReceiver
    from curiosity_mapper.common.policy import LocalPolicy
    from curiosity_mapper.common.signing import WeightsVerifier

    verifier = WeightsVerifier(cfg.verify_key) if cfg.verify_key else None
    receiver = WeightReceiver(session, namespace, verifier=verifier)
    policy = LocalPolicy()
    log.info("--follow: waiting up to %.0f s for a learner's weights", cfg.weights_timeout)
    if not receiver.fetch(policy, cfg.weights_timeout, stop):
        receiver.close()
        if stop is not None and stop.is_set():
            return None, None
        raise RunFailed(
            f"--follow: no weights from a learner within {cfg.weights_timeout:.0f} s{hint}"
        )
    first = policy.actor.body[0]
    meta = {
        "obs_dim": first.in_features,
        "hidden": first.out_features,
        "layers": len(policy.actor.body) // 2,
    }
    if receiver.obs_spec is not None:  # the learner says what its network takes
        meta["spec"] = receiver.obs_spec
    server = PolicyServer(
        copy.deepcopy(policy.actor), meta, policy.version, "following the learner", cfg.max_batch
    )
    return server, (receiver, policy)


def _start_http(cfg: ServeConfig, server: PolicyServer, batcher: Batcher):
    """The HTTP server, serving on its own thread (None with --http-port -1)."""
    if cfg.http_port < 0:
        return None
    from curiosity_mapper.serve_http import make_http_server

    try:
        httpd = make_http_server(
            server, cfg.http_host, cfg.http_port, cfg.max_body, batcher, cfg.http_server
        )
    except OSError as exc:  # the port is taken, or the host is not this machine's
        raise RunFailed(f"cannot serve HTTP on {cfg.http_host}:{cfg.http_port}: {exc}") from None
    threading.Thread(target=httpd.serve_forever, daemon=True, name="http").start()
    return httpd


def _follow_until(stop: threading.Event, server: PolicyServer, follow) -> None:
    """Wait for ``stop``; with --follow, swap in each newer version the learner publishes."""
    while not stop.wait(0.2):
        if follow is not None:
            receiver, policy = follow
            if receiver.poll(policy):
                server.swap(copy.deepcopy(policy.actor), policy.version)
                log.info("now serving version %d", policy.version)


def serve(cfg: ServeConfig, zopts, stop: threading.Event, ready=None) -> dict:
    """Serve until ``stop``; ``ready(info)`` is called once both interfaces are up."""
    from curiosity_mapper.common.presence import claim, ensure_free
    from curiosity_mapper.common.transport import access_hint, open_session

    torch.set_num_threads(cfg.threads)
    with open_session(zopts, stop=stop) as session:
        ensure_free(session, zopts.namespace, "serve", cfg.server_id)  # before serving
        flows = [
            ("query", keys.learner_weights_query(zopts.namespace)),
            ("declare_subscriber", keys.learner_weights(zopts.namespace)),
        ]
        server, follow = _initial(cfg, session, zopts.namespace, access_hint(zopts, flows), stop)
        if server is None:  # told to stop while it waited for a learner
            return {"server_id": cfg.server_id, "requests": 0, "rejected": 0}
        batcher = Batcher(server, cfg.max_batch, cfg.batch_window, cfg.max_queue)
        queryable = session.declare_queryable(
            keys.serve_act(zopts.namespace, cfg.server_id),
            lambda q: on_zenoh_query(server, q, batcher),
        )
        token, _ = claim(session, zopts.namespace, "serve", cfg.server_id)  # once it serves
        httpd = _start_http(cfg, server, batcher)
        port = httpd.server_address[1] if httpd else None
        up = {
            "server_id": cfg.server_id,
            "http_port": port,
            "policy_version": server.current.version,
            "source": server.source,
            "key": keys.serve_act(zopts.namespace, cfg.server_id),
            "http_server": cfg.http_server if httpd else None,
        }
        log.info(
            "serving %s (version %d) on %s%s",
            server.source,
            server.current.version,
            up["key"],
            f" and http://{cfg.http_host}:{port}" if httpd else "",
        )
        # Everything loaded so far (torch, numba, the networks: ~270k objects)
        # lives as long as the process. Frozen, the collector's full passes no
        # longer walk it: one took 144 ms under load, every request then in
        # flight waiting behind it; 3 ms once frozen (measured, 128 connections).
        gc.collect()
        gc.freeze()
        if ready is not None:
            ready(up)
        _follow_until(stop, server, follow)
        if httpd is not None:
            httpd.shutdown()
            httpd.server_close()
        if follow is not None:
            follow[0].close()
        token.undeclare()
        queryable.undeclare()
        batcher.close()
    return {**up, "requests": server.requests, "rejected": server.rejected}


def main(cfg: ServeConfig, zopts) -> None:
    from curiosity_mapper.common.process import serve_role

    def body(stop):
        def ready(up):
            print(json.dumps(up), flush=True)  # one line for scripts: the port it took

        serve(cfg, zopts, stop, ready)

    serve_role(body)
