"""Weights signed by the learner (common/signing.py): what a receiver with the
learner's public key loads, and what it refuses, over real Zenoh sessions."""

import os
import stat
import time

import numpy as np
import pytest
import zenoh

from curiosity_mapper.actors.weights import WeightReceiver
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import encode, pack_weights
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.policy import Actor, LocalPolicy
from curiosity_mapper.common.signing import (
    BadSignature,
    WeightsSigner,
    WeightsVerifier,
    generate,
)
from curiosity_mapper.common.spec import EnvironmentSpec
from curiosity_mapper.common.transport import ZenohOptions, free_tcp_port, open_session


@pytest.fixture
def pair(tmp_path):
    private, public = generate(tmp_path / "keys")
    return WeightsSigner(private), WeightsVerifier(public), tmp_path / "keys"


def test_a_signature_holds_for_its_payload_and_namespace_only(pair):
    signer, verifier, _ = pair
    payload = os.urandom(10_000)
    signature = signer.sign("lab1", payload)
    verifier.verify("lab1", payload, signature)
    with pytest.raises(BadSignature, match="not the learner's"):
        verifier.verify("lab2", payload, signature)  # another run's weights
    with pytest.raises(BadSignature, match="not the learner's"):
        verifier.verify("lab1", payload[:-1] + bytes([payload[-1] ^ 1]), signature)
    with pytest.raises(BadSignature, match="unsigned"):
        verifier.verify("lab1", payload, None)
    other_signer, _, _ = _other_pair(pair[2].parent)
    with pytest.raises(BadSignature):
        verifier.verify("lab1", payload, other_signer.sign("lab1", payload))


def _other_pair(folder):
    private, public = generate(folder / "other")
    return WeightsSigner(private), WeightsVerifier(public), folder / "other"


def test_keys_are_made_once_and_bad_key_files_are_refused(pair, tmp_path):
    _, _, folder = pair
    private = folder / "weights-signing.pem"
    assert stat.S_IMODE(private.stat().st_mode) == 0o600
    with pytest.raises(ConfigError, match="exists"):
        generate(folder)  # never overwrites the learner's key
    with pytest.raises(ConfigError, match="cannot read key"):
        WeightsVerifier(tmp_path / "missing.pem")
    (tmp_path / "junk.pem").write_text("not a key")
    with pytest.raises(ConfigError, match="not a PEM key"):
        WeightsSigner(tmp_path / "junk.pem")
    with pytest.raises(ConfigError, match="public key"):
        WeightsVerifier(private)  # the private key where the public one belongs


@pytest.mark.integration
def test_a_receiver_with_the_key_loads_only_the_learners_weights(pair):
    signer, verifier, folder = pair
    forger, _, _ = _other_pair(folder.parent)
    port = free_tcp_port()
    endpoint, ns = f"tcp/127.0.0.1:{port}", f"sig{port}"
    actor = Actor(87, 16, 3, EnvironmentSpec(80).scale())
    flat, spec = pack_weights({k: v.numpy() for k, v in actor.state_dict().items()})

    def weights(version):
        return encode("weights", version=version, updates=version, flat=flat, spec=spec)

    with (
        open_session(ZenohOptions(listen=[endpoint], namespace=ns)) as a,
        open_session(ZenohOptions(connect=[endpoint], namespace=ns)) as b,
    ):
        pub = a.declare_publisher(keys.learner_weights(ns), reliability=zenoh.Reliability.RELIABLE)
        receiver = WeightReceiver(b, ns, verifier=verifier)
        time.sleep(0.5)
        policy = LocalPolicy()
        for version, attachment in (
            (1, signer.sign(ns, weights(1))),  # the learner's
            (2, None),  # unsigned
            (3, forger.sign(ns, weights(3))),  # signed with another key
            (4, signer.sign(ns, weights(3))),  # the learner's signature over other bytes
            (5, signer.sign("elsewhere", weights(5))),  # the learner's, for another run
        ):
            pub.put(weights(version), attachment=attachment)
            time.sleep(0.3)  # one at a time: the receiver keeps only the newest
            receiver.poll(policy)
        assert policy.version == 1 and receiver.rejected == 4
        out = policy(np.zeros(87, np.float32))
        assert out.shape == (2,)
        receiver.close()
