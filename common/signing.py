"""Weights signed by the learner, checked by actors and ``serve``.

The router's access control (common/acl.py) keeps other logins from putting
weights; a signature keeps even a compromised router (or anyone who can
write to the links) from handing out weights of its own. The learner signs
every weights message with an Ed25519 key (``learner --sign-key``); actors and
``serve --follow`` given the public key (``--verify-key``) load only weights
whose signature checks, and count and log the others. The signature travels
as the message's Zenoh attachment, so the payload's format does not change.

What is signed: the BLAKE2b-256 digest of a fixed context string, the run's namespace
and the payload (which holds the version). A signed message of one run is refused by another
run's actors, and an old one replayed is older than what the actor has
(receivers load only newer versions).

``curiosity-mapper signing-key --out DIR`` writes a key pair.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from curiosity_mapper.common.errors import ConfigError

CONTEXT = b"curiosity-mapper weights v1\x00"
PRIVATE_NAME, PUBLIC_NAME = "weights-signing.pem", "weights-verify.pem"


class BadSignature(ValueError):
    """A weights message without a valid signature of the run's learner."""


def _message(ns: str, payload: bytes) -> bytes:
    """BLAKE2b-256 of context, namespace and payload: Ed25519 then signs 32 bytes
    instead of hashing megabytes of weights twice (its signing does)."""
    digest = hashlib.blake2b(CONTEXT, digest_size=32)  # no SHA extensions here: 1.6x faster
    digest.update(ns.encode() + b"\x00")
    digest.update(payload)
    return digest.digest()


class WeightsSigner:
    def __init__(self, path: str | Path) -> None:
        key = _load(path, serialization.load_pem_private_key, password=None)
        if not isinstance(key, Ed25519PrivateKey):
            raise ConfigError(f"{path}: not an Ed25519 private key")
        self._key = key

    def sign(self, ns: str, payload: bytes) -> bytes:
        return self._key.sign(_message(ns, payload))


class WeightsVerifier:
    def __init__(self, path: str | Path) -> None:
        key = _load(path, serialization.load_pem_public_key)
        if not isinstance(key, Ed25519PublicKey):
            raise ConfigError(f"{path}: not an Ed25519 public key")
        self._key = key

    def verify(self, ns: str, payload: bytes, signature: bytes | None) -> None:
        """Return if ``signature`` is the learner's over ``payload``; else raise."""
        if not signature:
            raise BadSignature("unsigned weights (this actor checks the learner's signature)")
        try:
            self._key.verify(bytes(signature), _message(ns, payload))
        except InvalidSignature as exc:
            raise BadSignature("weights whose signature is not the learner's") from exc


def _load(path, loader, **kwargs):
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read key {path}: {exc.strerror}") from exc
    try:
        return loader(data, **kwargs)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{path}: not a PEM key ({exc})") from exc


def generate(folder: str | Path) -> tuple[Path, Path]:
    """A new key pair in ``folder``: (private key, readable by its owner only;
    public key). An existing private key is never overwritten."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    private, public = folder / PRIVATE_NAME, folder / PUBLIC_NAME
    if private.exists():
        raise ConfigError(f"{private} exists: remove it first to make a new pair")
    key = Ed25519PrivateKey.generate()
    pem = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    fd = os.open(private, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(pem)
    public.write_bytes(
        key.public_key().public_bytes(
            serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
        )
    )
    return private, public
