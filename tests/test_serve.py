"""Policy serving, as a client sees it: a real ``serve`` process, HTTP and Zenoh."""

import http.client
import json
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from curiosity_mapper.bench.serve import start_server
from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import decode, encode, pack_weights
from curiosity_mapper.common.policy import load_policy
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session

ROOT = Path(__file__).resolve().parent.parent

POLICY = "results/policies/curiosity_env1.pt"
GENERAL = "results/policies/curiosity_general.pt"  # the shipped general explorer
ORACLE_GENERAL = "results/policies/oracle_general.pt"  # run 21: the oracle reward, clearance 0.25


@pytest.fixture(scope="module", params=["aiohttp", "uvicorn", "stdlib"])
def server(request):
    port = free_tcp_port()
    ns = f"serve{port}"
    proc, up = start_server(POLICY, port, ns, extra=["--http-server", request.param])
    actor, meta = load_policy(POLICY)
    zopts = ZenohOptions(mode="client", connect=[f"tcp/127.0.0.1:{port}"], namespace=ns)
    with open_session(zopts) as session:
        yield up, actor, meta, session, keys.serve_act(ns, up["server_id"])
    proc.terminate()
    assert proc.wait(timeout=20) == 0


def http_call(up, method, path, body=None, headers=None):
    conn = http.client.HTTPConnection("127.0.0.1", up["http_port"], timeout=10)
    conn.request(method, path, body, headers or {"Content-Type": "application/json"})
    r = conn.getresponse()
    doc = json.loads(r.read())
    conn.close()
    return r.status, doc


def observation(seed=0, dim=87):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(0.2, 6.0, dim - 7), rng.uniform(-1, 1, 7)]).astype(
        np.float32
    )


def expected(actor, obs):
    with torch.no_grad():
        return actor(torch.from_numpy(np.atleast_2d(obs))).numpy()


@pytest.mark.integration
def test_http_action_equals_the_checkpoint_network(server):
    up, actor, _, _, _ = server
    obs = observation(1)
    status, doc = http_call(up, "POST", "/act", json.dumps({"observation": obs.tolist()}))
    assert status == 200
    np.testing.assert_allclose(doc["action"], expected(actor, obs)[0], atol=1e-6)
    assert doc["policy_version"] == up["policy_version"] > 0
    batch = np.stack([observation(s) for s in range(5)])
    status, doc = http_call(up, "POST", "/act", json.dumps({"observation": batch.tolist()}))
    assert status == 200 and len(doc["actions"]) == 5
    np.testing.assert_allclose(doc["actions"], expected(actor, batch), atol=1e-6)


@pytest.mark.integration
def test_health_and_info(server):
    up, _, meta, _, _ = server
    status, doc = http_call(up, "GET", "/health")
    assert status == 200 and doc["status"] == "ok"
    status, doc = http_call(up, "GET", "/info")
    assert status == 200 and doc["observation_size"] == meta["obs_dim"] == 87
    assert [s["name"] for s in doc["observation_layout"]][0] == "ranges"
    assert doc["action"]["low"] == [0.0, -1.0] and doc["action"]["high"] == [1.0, 1.0]
    assert POLICY in doc["source"] and doc["policy_version"] == up["policy_version"]


@pytest.mark.integration
@pytest.mark.parametrize(
    "body, status, reason",
    [
        (json.dumps({"observation": [0.5] * 86}), 400, "has 86 values, expected 87"),
        ('{"observation": [' + ", ".join(["NaN"] + ["1.0"] * 86) + "]}", 400, "NaN"),
        ("this is not json", 400, "not JSON"),
        (json.dumps({"obs": [0.5] * 87}), 400, '{"observation"'),
        (json.dumps({"observation": [[0.5] * 87] * 1025}), 413, "exceeds 1024"),
        (json.dumps({"observation": ["a"] * 87}), 400, "not a number"),
        (json.dumps({"observation": []}), 400, "non-empty"),
        ('{"observation": [1' + "0" * 400 + ", 1.0" * 86 + "]}", 400, "too large"),
        ('{"observation": ' + "[" * 100_000 + "]" * 100_000 + "}", 400, "not JSON"),
    ],
)
def test_http_refuses_bad_input_and_keeps_serving(server, body, status, reason):
    up, actor, _, _, _ = server
    got, doc = http_call(up, "POST", "/act", body)
    assert got == status and reason in doc["error"]
    obs = observation(2)
    got, doc = http_call(up, "POST", "/act", json.dumps({"observation": obs.tolist()}))
    assert got == 200
    np.testing.assert_allclose(doc["action"], expected(actor, obs)[0], atol=1e-6)


@pytest.mark.integration
def test_http_refuses_huge_bodies_and_unknown_endpoints(server):
    up = server[0]
    # The server answers from the headers, before a 5 MB body is sent at all.
    with socket.create_connection(("127.0.0.1", up["http_port"]), timeout=10) as sock:
        sock.sendall(b"POST /act HTTP/1.1\r\nHost: x\r\nContent-Length: 5000000\r\n\r\n")
        head = b""
        while chunk := sock.recv(4096):  # the server closes after refusing
            head += chunk
        head = head.decode()
    assert head.startswith("HTTP/1.1 413") and "exceeds" in head
    status, doc = http_call(up, "GET", "/nowhere")
    assert status == 404 and "POST /act, GET /health, GET /info" in doc["error"], doc
    # a known endpoint asked with another method: 405, and which one it takes
    for method, path, allowed in (("GET", "/act", "POST"), ("PUT", "/act", "POST"),
                                  ("POST", "/health", "GET")):  # fmt: skip
        conn = http.client.HTTPConnection("127.0.0.1", up["http_port"], timeout=10)
        conn.request(method, path, b"{}", {"Content-Type": "application/json"})
        r = conn.getresponse()
        doc = json.loads(r.read())
        conn.close()
        assert (r.status, r.getheader("Allow")) == (405, allowed), (method, path, doc)
        assert doc["error"] == f"{path} takes {allowed}, not {method}"
    # one keep-alive connection: a refused body does not become the next request,
    # HEAD and OPTIONS are refused like any other method, a query is no other path
    conn = http.client.HTTPConnection("127.0.0.1", up["http_port"], timeout=10)
    for method, path, body, want in (
        ("POST", "/health", b'{"x": 1}', 405),
        ("GET", "/health", None, 200),
        ("HEAD", "/act", None, 405),
        ("OPTIONS", "/act", None, 405),
        ("GET", "/health?verbose=1", None, 200),
    ):
        conn.request(method, path, body, {"Content-Type": "application/json"})
        r = conn.getresponse()
        r.read()
        assert r.status == want, (method, path, r.status)
    conn.close()
    assert http_call(up, "GET", "/health")[0] == 200


def _zenoh_act(session, key, payload):
    replies = list(session.get(key, payload=payload, timeout=10.0))
    assert len(replies) == 1
    return replies[0]


@pytest.mark.integration
def test_zenoh_action_equals_the_checkpoint_network(server):
    up, actor, _, session, key = server
    batch = np.stack([observation(s) for s in range(3)])
    reply = _zenoh_act(session, key, encode("act", observation=batch))
    msg = decode(reply.ok.payload.to_bytes(), expect="act.reply")
    np.testing.assert_allclose(msg["actions"], expected(actor, batch), atol=1e-6)
    assert msg["policy_version"] == up["policy_version"]


@pytest.mark.integration
@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"\x00garbage", "not a msgpack message"),
        (encode("act", observation=np.zeros((1, 5))), "expected (n, 87)"),
        (encode("act", observation=np.full((1, 87), np.nan)), "NaN"),
        (encode("ok", detail="wrong kind"), "expected act"),
    ],
)
def test_zenoh_refuses_bad_requests_and_keeps_serving(server, payload, reason):
    _, actor, _, session, key = server
    reply = _zenoh_act(session, key, payload)
    assert reply.ok is None
    assert reason in decode(reply.err.payload.to_bytes(), expect="error")["reason"]
    obs = observation(3)[None]
    good = _zenoh_act(session, key, encode("act", observation=obs))
    np.testing.assert_allclose(
        decode(good.ok.payload.to_bytes())["actions"], expected(actor, obs), atol=1e-6
    )


def _weights(version, seed):
    torch.manual_seed(seed)
    from curiosity_mapper.common.policy import Actor
    from curiosity_mapper.common.spec import EnvironmentSpec

    actor = Actor(87, 16, 2, EnvironmentSpec(80).scale())
    flat, spec = pack_weights({k: v.numpy() for k, v in actor.state_dict().items()})
    return actor.eval(), encode(
        "weights", version=version, updates=10 * version, flat=flat, spec=spec
    )


@pytest.mark.integration
def test_follow_without_a_learner_stops_when_told():
    """SIGINT while --follow waits for a learner ends the server now, cleanly."""
    from tests.test_distributed import interrupted_while_waiting

    port = free_tcp_port()
    argv = cli_argv(
        "serve",
        "--follow",
        "--http-port",
        "-1",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--namespace",
        f"nolearner{port}",
    )
    interrupted_while_waiting(argv, "for a learner's weights")


@pytest.mark.integration
def test_follow_swaps_to_the_newest_learner_weights(tmp_path):
    """A stand-in learner (the real weights protocol: queryable + publications)."""
    port = free_tcp_port()
    ns = f"follow{port}"
    first, first_payload = _weights(1, 0)
    second, second_payload = _weights(2, 1)
    current = {"payload": first_payload}

    def on_query(query):
        query.reply(query.key_expr, current["payload"])
        del query

    with open_session(ZenohOptions(listen=[f"tcp/127.0.0.1:{port}"], namespace=ns)) as learner:
        q = learner.declare_queryable(keys.learner_weights_query(ns), on_query)
        pub = learner.declare_publisher(keys.learner_weights(ns))
        proc = subprocess.Popen(
            cli_argv(
                "serve",
                "--follow",
                "--http-port",
                "0",
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "--namespace",
                ns,
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            up = json.loads(proc.stdout.readline())
            assert up["policy_version"] == 1 and up["source"] == "following the learner"
            obs = observation(4)
            _, doc = http_call(up, "POST", "/act", json.dumps({"observation": obs.tolist()}))
            np.testing.assert_allclose(doc["action"], expected(first, obs)[0], atol=1e-6)
            current["payload"] = second_payload
            deadline = time.monotonic() + 30
            while doc["policy_version"] != 2 and time.monotonic() < deadline:
                pub.put(second_payload)
                time.sleep(0.3)
                _, doc = http_call(up, "POST", "/act", json.dumps({"observation": obs.tolist()}))
            assert doc["policy_version"] == 2
            np.testing.assert_allclose(doc["action"], expected(second, obs)[0], atol=1e-6)
        finally:
            proc.terminate()
            proc.wait(timeout=20)
        pub.undeclare()
        q.undeclare()
    assert proc.returncode == 0, proc.stderr.read()[-2000:]


@pytest.mark.integration
def test_serve_refuses_a_missing_file_and_an_ambiguous_source():
    run = subprocess.run(
        cli_argv("serve", "--checkpoint", "nope.pt"),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode != 0 and "no such policy file: nope.pt" in run.stderr
    run = subprocess.run(
        cli_argv("serve"),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode != 0 and "exactly one of --checkpoint PATH or --follow" in run.stderr
    run = subprocess.run(
        cli_argv("serve", "--checkpoint", "results/policies/explorer.pt"),
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert run.returncode == 2 and "is an explorer file" in run.stderr, run.stderr[-2000:]
    assert "Traceback" not in run.stderr


# -- under load: in-process server, real HTTP sockets ------------------------------


@pytest.fixture(params=["aiohttp", "uvicorn", "stdlib"])
def batched(request):
    from curiosity_mapper.policy_server import Batcher, PolicyServer
    from curiosity_mapper.serve_http import make_http_server

    actor, meta = load_policy(POLICY)
    server = PolicyServer(actor.eval(), meta, 7, "test", max_batch=1024)
    batcher = Batcher(server, 1024)
    httpd = make_http_server(server, "127.0.0.1", 0, 4_000_000, batcher, request.param)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield server, batcher, httpd.server_address[1]
    httpd.shutdown()
    httpd.server_close()
    batcher.close()


def test_an_answer_is_the_same_alone_or_batched_with_others(batched):
    server, batcher, _ = batched
    rows = np.stack([observation(s) for s in range(64)])
    alone = [batcher.act(rows[i : i + 1])[0] for i in range(64)]
    assert server.forwards == 64
    answers = [None] * 64
    # A pass that is still answering holds the others back: all 64 queue.
    answering, release = threading.Event(), threading.Event()

    def held(actions, version):
        answering.set()
        release.wait(10)

    threading.Thread(target=batcher.submit, args=(rows[:1], held)).start()
    assert answering.wait(10)

    def client(i):
        answers[i] = batcher.act(rows[i : i + 1])[0]

    threads = [threading.Thread(target=client, args=(i,)) for i in range(64)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + 10
    while len(batcher._queue) < 64 and time.monotonic() < deadline:
        time.sleep(0.01)
    release.set()
    for t in threads:
        t.join()
    assert server.forwards == 64 + 1 + 1  # ... then shared one pass
    assert all(np.array_equal(a, b) for a, b in zip(alone, answers, strict=True))  # bit for bit
    mixed = batcher.act(rows[:5])[0]  # one request of several rows: the same again
    assert np.array_equal(mixed, np.concatenate(alone[:5]))
    np.testing.assert_allclose(mixed, expected(server.current.actor, rows[:5]), atol=1e-6)


def test_a_batch_window_gathers_stragglers_into_one_pass():
    from curiosity_mapper.policy_server import Batcher, PolicyServer

    actor, meta = load_policy(POLICY)
    server = PolicyServer(actor.eval(), meta, 3, "test", max_batch=64)
    batcher = Batcher(server, 64, window_ms=300.0)
    answers = []
    try:
        for s in range(3):  # 3 requests 20 ms apart: inside one 300 ms window
            batcher.submit(observation(s)[None], lambda a, v: answers.append((a, v)))
            time.sleep(0.02)
        deadline = time.monotonic() + 5
        while len(answers) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        batcher.close()
    assert len(answers) == 3 and server.forwards == 1
    assert all(v == 3 for _, v in answers)


def test_a_burst_of_connections_queues_instead_of_resetting(batched):
    _, _, port = batched
    body = json.dumps({"observation": observation(1).tolist()}).encode()
    request = (
        f"POST /act HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    ).encode() + body
    t0 = time.monotonic()
    socks = [socket.create_connection(("127.0.0.1", port), timeout=30) for _ in range(300)]
    # The kernel completes them all at once (a backlog of 5 took SYN retries: 44 s here).
    assert time.monotonic() - t0 < 3.0
    for s in socks:  # every connection open before any is served: the backlog holds them
        s.sendall(request)
    statuses = []
    for s in socks:
        statuses.append(s.makefile("rb").readline().split()[1])
        s.close()
    assert statuses == [b"200"] * 300


@pytest.mark.parametrize("kind", ["aiohttp", "uvicorn", "stdlib"])
def test_a_full_queue_answers_503_with_retry_after(kind):
    from curiosity_mapper.policy_server import Batcher, Overloaded, PolicyServer
    from curiosity_mapper.serve_http import make_http_server

    actor, meta = load_policy(POLICY)
    release = threading.Event()

    class Slow(PolicyServer):
        def act(self, obs, requests=1):
            release.wait(10)  # the inference thread is busy while the queue fills
            return super().act(obs, requests)

    server = Slow(actor.eval(), meta, 1, "test", max_batch=1)
    batcher = Batcher(server, max_rows=1, max_queue=2)
    httpd = make_http_server(server, "127.0.0.1", 0, 4_000_000, batcher, kind)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        row = observation(2)[None]
        for _ in range(3):  # one in the pass, two waiting
            batcher.submit(row, lambda a, v: None)
            time.sleep(0.05)
        with pytest.raises(Overloaded):
            batcher.submit(row, lambda a, v: None)
        conn = http.client.HTTPConnection("127.0.0.1", httpd.server_address[1], timeout=10)
        conn.request("POST", "/act", json.dumps({"observation": row[0].tolist()}))
        reply = conn.getresponse()
        assert reply.status == 503 and reply.getheader("Retry-After") == "1"
        assert "retry" in json.loads(reply.read())["error"]
        release.set()
    finally:
        release.set()
        httpd.shutdown()
        httpd.server_close()
        batcher.close()


WRK_SAMPLE = """Running 2s test @ http://127.0.0.1:18081/act
  1 threads and 4 connections
  Thread Stats   Avg      Stdev     Max   +/- Stdev
    Latency    40.69ms   12.36ms  83.64ms   71.07%
    Req/Sec    97.95     24.16   141.00     70.00%
  Latency Distribution
     50%  839.00us
     75%   48.45ms
     90%   55.18ms
     99%    1.21s
  196 requests in 2.00s, 42.11KB read
  Socket errors: connect 0, read 3, write 0, timeout 2
  Non-2xx or 3xx responses: 4
Requests/sec:     97.84
Transfer/sec:     21.02KB
"""


def test_wrk_output_is_read_in_milliseconds_with_every_error_counted():
    from curiosity_mapper.bench.serve import parse_wrk

    got = parse_wrk(WRK_SAMPLE)
    assert got["p50_ms"] == 0.839 and got["p99_ms"] == 1210.0
    assert got["requests"] == 196 and got["requests_per_s"] == 97.84
    assert got["errors"] == 3 + 2 + 4
    assert got["error_kinds"] == ["socket read", "socket timeout", "non-2xx"]
    clean = WRK_SAMPLE.replace("  Socket errors: connect 0, read 3, write 0, timeout 2\n", "")
    assert parse_wrk(clean.replace("  Non-2xx or 3xx responses: 4\n", ""))["errors"] == 0


@pytest.mark.integration
@pytest.mark.parametrize("kind", ["aiohttp", "uvicorn", "stdlib"])
def test_bench_serve_under_load_reports_one_line_per_point(kind):
    out = subprocess.run(
        cli_argv(
            "bench",
            "serve",
            "--connections",
            "1,8",
            "--seconds",
            "1",
            "--load-generator",
            "python",
            f"--server-arg=--http-server={kind}",
            "--json",
        ),
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    records = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    assert [(r["interface"], r["connections"]) for r in records] == [
        ("http", 1),
        ("http", 8),
        ("zenoh", 1),
        ("zenoh", 8),
    ]
    for r in records:
        assert r["requests"] > 0 and r["errors"] == 0 and r["mean_batch"] >= 1.0
    assert records[0]["http_server"] == kind and records[0]["load_generator"] == "python"


@pytest.mark.integration
@pytest.mark.parametrize("path, clearance", [(GENERAL, 0.0), (ORACLE_GENERAL, 0.25)])
def test_the_shipped_general_explorers_are_served_with_their_layout(path, clearance):
    """The general explorers' files: actor only, 328 values (Eq. 8 + 8 frontier sectors + 8
    field directions + a 15 x 15 map crop), the frontier clearance they were
    trained with in the spec, answered over HTTP as their own network answers."""
    assert set(torch.load(path, map_location="cpu", weights_only=False)) == {
        "format",
        "actor",
        "meta",
    }  # no critic, no optimiser: what a robot needs and no more
    actor, meta = load_policy(path)
    assert meta["obs_dim"] == 328
    assert (meta["spec"]["frontier_sectors"], meta["spec"]["frontier_field"]) == (8, 8)
    assert (meta["spec"]["map_crop"], meta["spec"]["map_crop_cell"]) == (15, 0.1)
    assert EnvironmentSpec.from_meta(meta).frontier_clearance == clearance
    port = free_tcp_port()
    proc, up = start_server(path, port, f"serve{port}")
    try:
        status, doc = http_call(up, "GET", "/info")
        assert status == 200 and doc["observation_size"] == 328
        assert doc["observation_spec"] == meta["spec"]
        assert [s["name"] for s in doc["observation_layout"]] == [
            s["name"] for s in meta["observation_layout"]
        ]
        obs = np.random.default_rng(3).uniform(-1, 1, 328).astype(np.float32)
        status, doc = http_call(up, "POST", "/act", json.dumps({"observation": obs.tolist()}))
        assert status == 200
        np.testing.assert_allclose(doc["action"], expected(actor, obs)[0], atol=1e-6)
        status, doc = http_call(up, "POST", "/act", json.dumps({"observation": obs[:87].tolist()}))
        assert status == 400  # the paper's 87 values are not this policy's observation
    finally:
        proc.terminate()
        assert proc.wait(timeout=20) == 0
