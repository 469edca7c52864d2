import contextlib

import msgpack
import numpy as np
import pytest

from curiosity_mapper.common.codec import (
    MAX_MESSAGE_BYTES,
    SCHEMA_VERSION,
    CodecError,
    decode,
    encode,
)


def update(**over):
    fields = dict(session="a", seq=1, odometry=np.zeros(3), ranges=np.ones(80, np.float32))
    fields.update(over)
    return fields


def raw(doc):
    return msgpack.packb(doc, use_bin_type=True)


def arr(a):
    a = np.asarray(a)
    return {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}


def test_round_trip_keeps_values_and_casts_arrays():
    msg = decode(encode("slam.update", **update()))
    assert msg.kind == "slam.update" and msg["session"] == "a" and msg["seq"] == 1
    assert msg["ranges"].dtype == np.float64 and msg["ranges"].shape == (80,)
    assert msg["ranges"].flags.writeable


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"\xc1\xff\x00garbage", "not a msgpack message"),
        (raw([1, 2, 3]), "not a curiosity-mapper message"),
        (raw({"v": 99, "kind": "slam.update", "body": {}}), "schema version 99"),
        (raw({"v": SCHEMA_VERSION, "kind": "nope", "body": {}}), "unknown message kind"),
        (raw({"v": SCHEMA_VERSION, "kind": "slam.update", "body": []}), "body must be a map"),
        (raw({"v": SCHEMA_VERSION, "kind": "slam.close", "body": {}}), "missing field 'session'"),
        (
            raw({"v": SCHEMA_VERSION, "kind": "slam.close", "body": {"session": "a", "x": 1}}),
            "unknown field",
        ),
        (
            raw({"v": SCHEMA_VERSION, "kind": "slam.close", "body": {"session": 5}}),
            "must be a string",
        ),
    ],
)
def test_rejections_say_why(payload, reason):
    with pytest.raises(CodecError, match=reason):
        decode(payload)


def body_with(**over):
    fields = {k: (arr(v) if isinstance(v, np.ndarray) else v) for k, v in update().items()}
    fields.update(over)
    return raw({"v": SCHEMA_VERSION, "kind": "slam.update", "body": fields})


@pytest.mark.parametrize(
    "over, reason",
    [
        ({"odometry": arr(np.zeros(4))}, "shape"),
        ({"odometry": arr(np.array([0, np.nan, 0]))}, "NaN"),
        ({"odometry": arr(np.array([0, np.inf, 0]))}, "NaN or infinity"),
        ({"odometry": arr(np.zeros(3, np.int32))}, "not allowed"),
        ({"odometry": {"dtype": "<f8", "shape": [3], "data": b"123"}}, "bytes for shape"),
        ({"odometry": {"dtype": "|O", "shape": [3], "data": b""}}, "not allowed"),
        ({"odometry": {"dtype": "zz", "shape": [3], "data": b""}}, "unknown dtype"),
        ({"odometry": [0.0, 0.0, 0.0]}, "must be an array"),
        ({"seq": 1.5}, "must be an integer"),
        ({"seq": True}, "must be an integer"),
        ({"session": "x" * 300}, "longer than"),
    ],
)
def test_array_and_field_rejections(over, reason):
    with pytest.raises(CodecError, match=reason):
        decode(body_with(**over))


def test_encode_checks_too():
    with pytest.raises(CodecError, match="NaN"):
        encode("slam.update", **update(odometry=np.array([0.0, np.nan, 0.0])))
    with pytest.raises(CodecError, match="unknown message kind"):
        encode("nope")


def test_expected_kind_and_size_limit():
    with pytest.raises(CodecError, match="expected slam.open"):
        decode(encode("slam.update", **update()), expect="slam.open")
    with pytest.raises(CodecError, match="exceeds"):
        decode(b"\x00" * (MAX_MESSAGE_BYTES + 1))


def test_random_bytes_never_crash():
    rng = np.random.default_rng(0)
    good = encode("slam.update", **update())
    for _ in range(2000):
        blob = bytearray(good)
        for _ in range(int(rng.integers(1, 6))):
            blob[int(rng.integers(len(blob)))] = int(rng.integers(256))
        with contextlib.suppress(CodecError):  # anything else would fail the test
            decode(bytes(blob))
    for _ in range(500):
        with pytest.raises(CodecError):
            decode(rng.bytes(int(rng.integers(0, 64))) + b"\xc1")
