"""``monitor --foxglove`` during a real ``train --local`` run, seen through a
WebSocket client we did not write (``websockets``) speaking Foxglove's
protocol; protobuf messages decoded with the mcap protobuf decoder."""

import asyncio
import base64
import json
import socket
import struct
import subprocess
import time

import pytest
import websockets
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory

from curiosity_mapper.cli.base import cli_argv
from curiosity_mapper.common.transport import free_tcp_port
from tests.test_distributed import SMALL

pytestmark = pytest.mark.integration  # every test here starts processes

WANTED = {"/actor0/scan", "/actor0/path", "/actor0/map", "/learner/status", "/episodes"}


UNKNOWN = "Unknown channel ID: "


async def subscribe(ws, sub: int, channel_id: int) -> None:
    msg = {"op": "subscribe", "subscriptions": [{"id": sub, "channelId": channel_id}]}
    await ws.send(json.dumps(msg))


async def watch(url: str, deadline: float) -> tuple[dict, dict]:
    """Advertised channels by topic, and one decoded message per wanted topic.

    foxglove-sdk 0.30.3 can answer a subscribe sent right after an advertise
    with the status "Unknown channel ID: N" and drop it (seen here about once
    in eight runs, on any channel); the same subscribe 0.2 s later holds. So,
    as a client must, this one subscribes again to a channel it was
    advertised, at most 5 times."""
    channels, got, subscribed, retries = {}, {}, {}, 0
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
        while time.monotonic() < deadline and set(got) < WANTED:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                        if ch["topic"] in WANTED and ch["topic"] not in subscribed.values():
                            sub = len(subscribed) + 1
                            subscribed[sub] = ch["topic"]
                            await subscribe(ws, sub, ch["id"])
                elif msg.get("op") == "status" and msg.get("message", "").startswith(UNKNOWN):
                    channel_id = int(msg["message"][len(UNKNOWN) :])
                    mine = [s for s, t in subscribed.items() if channels[t]["id"] == channel_id]
                    assert mine and retries < 5, msg  # a channel it advertised, and not forever
                    retries += 1
                    await asyncio.sleep(0.2)
                    await subscribe(ws, mine[0], channel_id)
                continue
            opcode, sub = frame[0], struct.unpack_from("<I", frame, 1)[0]
            if opcode != 1 or sub not in subscribed:
                continue
            topic = subscribed[sub]
            payload = frame[13:]  # opcode, subscription id, log time (u64)
            ch = channels[topic]
            if ch["encoding"] == "json":
                got[topic] = json.loads(payload)
            else:
                schema = Schema(
                    id=1,
                    name=ch["schemaName"],
                    encoding=ch["schemaEncoding"],
                    data=base64.b64decode(ch["schema"]),
                )
                got[topic] = DecoderFactory().decoder_for("protobuf", schema)(payload)
    return channels, got


@pytest.mark.slow
def test_the_live_view_advertises_and_delivers_a_real_run(tmp_path):
    port, ws_port = free_tcp_port(), free_tcp_port()
    ns = f"live{port}"
    net = ["--connect", f"tcp/127.0.0.1:{port}", "--namespace", ns]
    procs = [
        subprocess.Popen(
            cli_argv(
                "train", "--local", "--actors", "2", "--steps", "100000",
                "--out", str(tmp_path / "run"), "--port", str(port), "--namespace", ns,
                "--quiet", "--json", "--set=actor.state_every=1", *SMALL,
            ),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ),
        subprocess.Popen(
            cli_argv("monitor", *net, "--foxglove", "--port", str(ws_port), "--map-every", "1"),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        ),
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:  # the server is up once it accepts
            try:
                socket.create_connection(("127.0.0.1", ws_port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        channels, got = asyncio.run(watch(f"ws://127.0.0.1:{ws_port}", deadline))
        assert set(got) == WANTED, (sorted(channels), sorted(got))
        assert channels["/actor0/scan"]["schemaName"] == "foxglove.LaserScan"
        assert channels["/actor1/scan"]["schemaName"] == "foxglove.LaserScan"  # every actor
        assert channels["/actor0/map"]["schemaName"] == "foxglove.Grid"
        scan = got["/actor0/scan"]
        assert scan.frame_id == "actor0/base_link" and len(scan.ranges) == 80
        assert got["/actor0/map"].column_count > 0 and len(got["/actor0/map"].data) > 0
        assert len(got["/actor0/path"].poses) >= 1
        assert "updates" in got["/learner/status"] and "completeness" in got["/episodes"]
        # a second live view on the same port says so instead of starting
        clash = subprocess.run(
            cli_argv("monitor", *net, "--foxglove", "--port", str(ws_port)),
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert clash.returncode == 2 and f"cannot listen on 127.0.0.1:{ws_port}" in clash.stderr
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
