"""The wire codec: msgpack maps with a schema version, a message kind and
typed fields; numpy arrays travel as {dtype, shape, bytes}.

Every message kind has a schema here. :func:`decode` checks size, version,
kind, field names, types, array dtypes and shapes and finiteness, and raises
:class:`CodecError` with a reason a person can act on; nothing malformed gets
past it into a role.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from curiosity_mapper.common.errors import CuriosityMapperError

SCHEMA_VERSION = 1
MAX_MESSAGE_BYTES = 64 * 1024 * 1024


class CodecError(CuriosityMapperError, ValueError):
    """A payload that cannot be accepted, and why."""


@dataclass(frozen=True)
class Field:
    kind: str  # array | float | int | str | bool | map | list
    dtype: str = ""  # arrays: f (any float, delivered as float64/32 per `cast`), i, u, b
    shape: tuple = ()  # arrays: ints or None (any length)
    optional: bool = False
    finite: bool = True
    cast: str = ""  # arrays: dtype to deliver, e.g. "float64"
    max_len: int = 256  # str/list lengths

    def check(self, name: str, value: Any) -> Any:
        if self.kind == "array":
            return _check_array(name, value, self)
        if self.kind == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise CodecError(f"field '{name}' must be a number, got {type(value).__name__}")
            if self.finite and not math.isfinite(value):
                raise CodecError(f"field '{name}' must be finite, got {value}")
            return float(value)
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise CodecError(f"field '{name}' must be an integer, got {type(value).__name__}")
            return value
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise CodecError(f"field '{name}' must be true/false, got {type(value).__name__}")
            return value
        if self.kind == "str":
            if not isinstance(value, str):
                raise CodecError(f"field '{name}' must be a string, got {type(value).__name__}")
            if len(value) > self.max_len:
                raise CodecError(f"field '{name}' is longer than {self.max_len} characters")
            return value
        if self.kind == "map":
            if not isinstance(value, dict):
                raise CodecError(f"field '{name}' must be a map, got {type(value).__name__}")
            return value
        if self.kind == "list":
            if not isinstance(value, list) or len(value) > self.max_len:
                raise CodecError(f"field '{name}' must be a list of at most {self.max_len}")
            return value
        raise AssertionError(self.kind)


def array(dtype: str, *shape, cast: str = "", optional: bool = False, finite: bool = True) -> Field:
    return Field("array", dtype, tuple(shape), optional, finite, cast)


def scalar(kind: str, optional: bool = False, max_len: int = 256) -> Field:
    return Field(kind, optional=optional, max_len=max_len)


_KIND_OF = {"f": "f", "i": "iu", "u": "u", "b": "b"}


def _check_array(name: str, value: Any, f: Field) -> np.ndarray:
    if not isinstance(value, dict) or set(value) != {"dtype", "shape", "data"}:
        raise CodecError(f"field '{name}' must be an array (dtype, shape, data)")
    dtype, shape, data = value["dtype"], value["shape"], value["data"]
    try:
        dt = np.dtype(dtype)
    except (TypeError, ValueError) as exc:
        raise CodecError(f"field '{name}': unknown dtype {dtype!r}") from exc
    if dt.kind not in _KIND_OF[f.dtype] or dt.hasobject or dt.itemsize > 8:
        raise CodecError(f"field '{name}': dtype {dt.str} is not allowed (want kind '{f.dtype}')")
    if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
        raise CodecError(f"field '{name}': shape must be a list of non-negative integers")
    if len(shape) != len(f.shape) or any(
        want is not None and got != want for got, want in zip(shape, f.shape, strict=True)
    ):
        want = tuple("*" if s is None else s for s in f.shape)
        raise CodecError(f"field '{name}': shape {tuple(shape)} does not match {want}")
    if not isinstance(data, bytes):
        raise CodecError(f"field '{name}': data must be bytes")
    count = math.prod(shape)
    if count * dt.itemsize != len(data):
        raise CodecError(f"field '{name}': {len(data)} bytes for shape {tuple(shape)} {dt.str}")
    arr = np.frombuffer(data, dtype=dt).reshape(shape)
    if f.finite and dt.kind == "f" and not np.isfinite(arr).all():
        raise CodecError(f"field '{name}' contains NaN or infinity")
    if f.cast:
        arr = arr.astype(f.cast)
    elif not arr.flags.writeable:
        arr = arr.copy()
    return arr


SCHEMAS: dict[str, dict[str, Field]] = {
    # -- SLAM service (request / reply) -------------------------------------------
    "slam.open": {
        "session": scalar("str"),
        "initial_pose": array("f", 3, cast="float64"),
        "odometry": array("f", 3, cast="float64"),
        "ranges": array("f", None, cast="float64"),
        "shape": array("i", 2, cast="int64"),
        "resolution": scalar("float"),
        "origin": array("f", 2, cast="float64"),
        "complete_cells": scalar("int"),
        "seed": scalar("int", optional=True),
    },
    "slam.update": {
        "session": scalar("str"),
        "seq": scalar("int"),
        "odometry": array("f", 3, cast="float64"),
        "ranges": array("f", None, cast="float64"),
    },
    "slam.close": {"session": scalar("str")},
    "slam.map": {"session": scalar("str")},
    "slam.stats": {},
    "slam.result": {
        "session": scalar("str"),
        "seq": scalar("int"),
        "pose": array("f", 3, cast="float64"),
        "completeness": scalar("float"),
        "entropy": scalar("float"),
        "neff": scalar("float"),
        "processed": scalar("bool"),
        "resampled": scalar("bool"),
        "seconds": scalar("float"),
    },
    "slam.map_reply": {
        "session": scalar("str"),
        "hits": array("i", None, None),
        "visits": array("i", None, None),
        "origin": array("f", 2, cast="float64"),
        "resolution": scalar("float"),
        "occupied_threshold": scalar("float"),
        "pose": array("f", 3, cast="float64"),
        "trajectory": array("f", None, 3, cast="float64", optional=True),
    },
    "slam.stats_reply": {"stats": scalar("map")},
    # -- actors -> learner (request / ack) ------------------------------------------
    "transitions": {
        "actor": scalar("str"),
        "incarnation": scalar("str"),  # new for every actor process: its seq restarts at 0
        "seq": scalar("int"),  # per actor incarnation, from 0, one per batch
        "policy_version": scalar("int"),  # the weights version that acted
        "obs": array("f", None, None, cast="float32"),
        "action": array("f", None, 2, cast="float32"),
        "reward": array("f", None, cast="float32"),
        "next_obs": array("f", None, None, cast="float32"),
        "terminated": array("f", None, cast="float32"),
        # 1 where the episode ended after this step (terminated or truncated): where
        # the learner's n-step returns stop. Optional: a one-step learner needs none.
        "episode_end": array("f", None, cast="float32", optional=True),
        "episodes": scalar("list", optional=True, max_len=1000),
        # The actor env's observation spec (common/spec.py); the learner checks it.
        "spec": scalar("map", optional=True),
    },
    # An actor that stops collecting and only flushes: the learner stops pacing its acks.
    "leaving": {"actor": scalar("str"), "incarnation": scalar("str")},
    "ack": {
        "actor": scalar("str"),
        "seq": scalar("int"),
        "duplicate": scalar("bool"),
        "received": scalar("int"),  # transitions from this actor so far
    },
    # The learner takes each actor's batches in order: one that came before an
    # earlier one is answered with this (as an error reply, which a sender that
    # does not know this kind also sends again) and neither inserted nor acked.
    "resend": {
        "actor": scalar("str"),
        "seq": scalar("int"),
        "expected": scalar("int"),  # the sequence number the learner waits for
    },
    # -- the explorer's collectors <-> its learner (request / reply) ---------------------
    "explorer.job_query": {"actor": scalar("str"), "incarnation": scalar("str")},
    # One training flat to drive, from start 0, until ``goal``, mapping with ``poses``.
    "explorer.job": {
        "seed": scalar("int"),
        "driver": scalar("str"),  # oracle (the rule told the truth) | open (all judged open)
        "tiny": scalar("float"),  # m2 of unseen floor under which a frontier leads nowhere
        "decay": scalar("float"),
        "goal": scalar("float"),
        "merge": scalar("int"),  # SLAM cells per planning cell, each side (crops cut there)
        "poses": scalar("str"),  # truth (known poses) | rbpf (the filter's map and pose)
    },
    # No flat to drive now: every shard is in (finished), or the rest are leased (wait).
    "explorer.no_job": {"finished": scalar("bool"), "left": scalar("int")},
    # One episode's samples, in ``parts`` messages (a long episode's exceed one
    # message's limit): per candidate of every replan its two crops, its
    # features and the true unseen floor behind it (actors/explorer/region.py),
    # with the job it was driven for, which the learner checks.
    "explorer.shard": {
        "actor": scalar("str"),
        "incarnation": scalar("str"),
        "seed": scalar("int"),
        "driver": scalar("str"),
        "tiny": scalar("float"),
        "decay": scalar("float"),
        "goal": scalar("float"),
        "merge": scalar("int"),
        "poses": scalar("str"),
        "part": scalar("int"),  # 0 .. parts - 1
        "parts": scalar("int"),
        "fine": array("u", None, None, None),
        "coarse": array("u", None, None, None, None),
        "phi": array("f", None, None, cast="float32"),
        "area": array("f", None, cast="float32"),
        "replan": array("i", None, cast="int32"),
    },
    # ``stored``: the whole shard is on disk and synced (an ack means durable
    # only then); until then ``missing`` lists the parts the learner lacks.
    "explorer.shard_ack": {
        "seed": scalar("int"),
        "stored": scalar("bool"),
        "missing": scalar("list", max_len=4096),
        "samples": scalar("int"),  # of the stored shard (0 until stored)
        "duplicate": scalar("bool"),  # that flat's shard was in already; kept as it was
        "left": scalar("int"),  # shards still missing
    },
    # -- learner -> actors -------------------------------------------------------------
    "weights": {
        "version": scalar("int"),
        "updates": scalar("int"),
        "flat": array("f", None, cast="float32"),
        "spec": scalar("list", max_len=64),  # [[name, [shape...]], ...] in order
        "obs_spec": scalar("map", optional=True),  # the observation the network takes
    },
    # The asking actor's observation spec: a learner without one adopts it, a
    # learner with another refuses with a reply that says how they differ.
    "weights.query": {"obs_spec": scalar("map", optional=True)},
    # -- policy serving (request / reply) --------------------------------------------
    "act": {"observation": array("f", None, None, cast="float64", finite=False)},
    "act.reply": {
        "actions": array("f", None, 2, cast="float32"),
        "policy_version": scalar("int"),
    },
    # -- telemetry ---------------------------------------------------------------------
    "episode": {
        "actor": scalar("str"),
        "episode": scalar("int"),
        "completeness": scalar("float"),
        "actions": scalar("int"),
        "length_m": scalar("float"),
        "return": scalar("float"),
        "crashed": scalar("bool"),
        "policy_version": scalar("int"),
        "world": scalar("str"),
        "start": scalar("int"),
        "env_steps": scalar("int"),
        "guided_actions": scalar("int", optional=True),  # actions a training guide chose
    },
    "status": {"role": scalar("str"), "id": scalar("str"), "stats": scalar("map")},
    # An actor's robot now, for live views (every --state-every steps; may drop).
    "state": {
        "actor": scalar("str"),
        "actions": scalar("int"),  # of the current episode
        "episode": scalar("int"),
        "world": scalar("str"),
        "pose_estimate": array("f", 3, cast="float64"),
        "pose": array("f", 3, cast="float64"),  # the true pose
        "ranges": array("f", None, cast="float32"),
        "completeness": scalar("float"),
    },
    "ok": {"detail": scalar("str", optional=True)},
    "error": {"reason": scalar("str", max_len=2000)},
}


@dataclass
class Message:
    kind: str
    fields: dict[str, Any]

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.fields.get(key, default)


def _pack_value(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def encode(kind: str, **fields: Any) -> bytes:
    """Pack a message; the same checks as decode run first, so a bad message
    fails at its sender with the reason."""
    schema = SCHEMAS.get(kind)
    if schema is None:
        raise CodecError(f"unknown message kind '{kind}'")
    body = {k: _pack_value(v) for k, v in fields.items()}
    _validate(kind, schema, dict(body))
    packed = msgpack.packb({"v": SCHEMA_VERSION, "kind": kind, "body": body}, use_bin_type=True)
    if len(packed) > MAX_MESSAGE_BYTES:  # the receiver would refuse it
        raise CodecError(f"{kind}: {len(packed)} bytes exceed the {MAX_MESSAGE_BYTES} byte limit")
    return packed


def decode(payload: Any, expect: str | tuple[str, ...] | None = None) -> Message:
    """Unpack and validate; ``expect`` limits the accepted kinds."""
    raw = payload.to_bytes() if hasattr(payload, "to_bytes") else payload
    if not isinstance(raw, (bytes, bytearray, memoryview)):
        raise CodecError("payload must be bytes")
    if len(raw) > MAX_MESSAGE_BYTES:
        raise CodecError(f"message of {len(raw)} bytes exceeds the {MAX_MESSAGE_BYTES} byte limit")
    try:
        doc = msgpack.unpackb(bytes(raw), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise CodecError(f"not a msgpack message ({type(exc).__name__})") from exc
    if not isinstance(doc, dict) or set(doc) != {"v", "kind", "body"}:
        raise CodecError("not a curiosity-mapper message (want v, kind, body)")
    if doc["v"] != SCHEMA_VERSION:
        raise CodecError(
            f"schema version {doc['v']!r} is not supported (this side speaks {SCHEMA_VERSION})"
        )
    kind = doc["kind"]
    if not isinstance(kind, str) or kind not in SCHEMAS:
        raise CodecError(f"unknown message kind {kind!r}")
    if expect is not None:
        allowed = (expect,) if isinstance(expect, str) else expect
        if kind not in allowed:
            raise CodecError(f"expected {' or '.join(allowed)}, got '{kind}'")
    if not isinstance(doc["body"], dict):
        raise CodecError("message body must be a map")
    return Message(kind, _validate(kind, SCHEMAS[kind], doc["body"]))


def _validate(kind: str, schema: dict[str, Field], body: dict[str, Any]) -> dict[str, Any]:
    unknown = set(body) - set(schema)
    if unknown:
        raise CodecError(f"{kind}: unknown field(s) {sorted(map(str, unknown))}")
    out = {}
    for name, f in schema.items():
        if name not in body:
            if f.optional:
                continue
            raise CodecError(f"{kind}: missing field '{name}'")
        out[name] = f.check(name, body[name])
    return out


def error_payload(reason: str) -> bytes:
    return encode("error", reason=reason[:2000])


def check_fields(kind: str, body: dict[str, Any]) -> dict[str, Any]:
    """Validate a nested message body (e.g. an episode inside a batch)."""
    if not isinstance(body, dict):
        raise CodecError(f"{kind}: expected a map")
    return _validate(kind, SCHEMAS[kind], body)


def pack_weights(state: dict[str, np.ndarray]) -> tuple[np.ndarray, list]:
    """A state dict as one float32 vector plus [[name, shape], ...]."""
    spec = [[name, list(np.shape(v))] for name, v in state.items()]
    flat = np.concatenate([np.asarray(v, np.float32).ravel() for v in state.values()])
    return flat, spec


def unpack_weights(flat: np.ndarray, spec: list) -> dict[str, np.ndarray]:
    """Inverse of :func:`pack_weights`, checking that the sizes add up."""
    out, offset = {}, 0
    for item in spec:
        if (
            not isinstance(item, list)
            or len(item) != 2
            or not isinstance(item[0], str)
            or not isinstance(item[1], list)
        ):
            raise CodecError("weights spec entries must be [name, shape]")
        name, shape = item
        if not all(isinstance(s, int) and s >= 0 for s in shape):
            raise CodecError(f"weights spec: bad shape for {name}")
        n = math.prod(shape)
        if offset + n > flat.size:
            raise CodecError("weights spec describes more values than were sent")
        out[name] = flat[offset : offset + n].reshape(shape)
        offset += n
    if offset != flat.size:
        raise CodecError(f"weights: {flat.size - offset} values left over after the spec")
    return out
