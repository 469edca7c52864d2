"""A preallocated replay buffer and a samples-per-insert rate limiter.

The buffer is a ring of numpy arrays allocated once (no per-transition
objects, no growth): memory is capacity x (2 obs + action + reward + flag +
discount). The discount column is the factor on the bootstrapped value: gamma
for a one-step transition, gamma^k for a k-step one (learner/nstep.py). It is
safe to insert from the ingestion thread while the update loop samples.

Given a folder, the columns are memory-mapped ``.npy`` files there (sparse
until written). Each checkpoint flushes them and stores :meth:`state` (the
write cursor, the counts, the sampling RNG); a resumed learner reopens the
files and restores that state, so it goes on with the transitions it had at
the checkpoint; the write-ahead log (learner/wal.py) brings back what was
acknowledged after it. The ``origin`` column says which actor step each row
is (learner/ingest.py numbers them).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import torch

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.learner.ddpg import Batch

COLUMNS = ("obs", "next_obs", "action", "reward", "terminated", "discount")


class ReplayBuffer:
    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        seed: int = 0,
        gamma: float = 0.99,
        folder: Path | None = None,
        reopen: bool = False,
    ) -> None:
        self.capacity, self.obs_dim, self.gamma = capacity, obs_dim, gamma
        self.folder = Path(folder) if folder is not None else None
        shapes = {
            "obs": (capacity, obs_dim),
            "next_obs": (capacity, obs_dim),
            "action": (capacity, 2),
        }
        for name in COLUMNS:
            shape = shapes.get(name, (capacity,))
            setattr(self, name, self._column(name, shape, reopen))
        # Which actor step each row came from (learner/ingest.py numbers them;
        # -1: unknown): a kill test checks the replay by it, nothing samples it.
        self.origin = self._column("origin", (capacity,), reopen, np.int64)
        self.size = 0
        self.inserted = 0  # ever
        self._next = 0
        self._lock = threading.Lock()
        self.rng = np.random.default_rng(seed)

    def _column(self, name: str, shape: tuple, reopen: bool, dtype=np.float32) -> np.ndarray:
        if self.folder is None:
            return np.empty(shape, dtype=dtype)
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{name}.npy"
        if reopen and path.is_file():
            column = np.load(path, mmap_mode="r+")
            if column.shape != shape or column.dtype != dtype:
                raise ConfigError(
                    f"{path}: a replay column of shape {column.shape}, this learner's is "
                    f"{shape} (another capacity or observation spec)"
                )
            return column
        return np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)

    @property
    def persistent(self) -> bool:
        return self.folder is not None

    def flush(self) -> None:
        """Write the mapped columns' dirty pages to their files (msync)."""
        if self.folder is not None:
            for name in (*COLUMNS, "origin"):
                getattr(self, name).flush()

    def state(self) -> dict:
        """The cursor, counts and sampling RNG: with the files, the whole buffer."""
        with self._lock:
            return {
                "capacity": self.capacity,
                "obs_dim": self.obs_dim,
                "size": self.size,
                "inserted": self.inserted,
                "next": self._next,
                "rng": self.rng.bit_generator.state,
            }

    def restore(self, state: dict) -> None:
        if (state["capacity"], state["obs_dim"]) != (self.capacity, self.obs_dim):
            raise ConfigError(
                f"the checkpoint's replay holds {state['capacity']} x {state['obs_dim']}, "
                f"this learner's {self.capacity} x {self.obs_dim}"
            )
        with self._lock:
            self.size, self.inserted, self._next = state["size"], state["inserted"], state["next"]
            self.rng.bit_generator.state = state["rng"]

    @property
    def nbytes(self) -> int:
        return sum(
            a.nbytes
            for a in (
                self.obs,
                self.next_obs,
                self.action,
                self.reward,
                self.terminated,
                self.discount,
                self.origin,
            )
        )

    def add_batch(
        self, obs, action, reward, next_obs, terminated, discount=None, origin=None
    ) -> None:
        """Insert n transitions; ``discount`` defaults to gamma (one-step),
        ``origin`` to -1 (unknown)."""
        n = len(reward)
        with self._lock:
            idx = (self._next + np.arange(n)) % self.capacity
            self.obs[idx] = obs
            self.action[idx] = action
            self.reward[idx] = reward
            self.next_obs[idx] = next_obs
            self.terminated[idx] = terminated
            self.discount[idx] = self.gamma if discount is None else discount
            self.origin[idx] = -1 if origin is None else origin
            self._next = (self._next + n) % self.capacity
            self.size = min(self.size + n, self.capacity)
            self.inserted += n

    def sample(self, batch_size: int, device: torch.device | str = "cpu") -> Batch:
        with self._lock:
            idx = self.rng.integers(0, self.size, batch_size)
            parts = (
                self.obs[idx],
                self.action[idx],
                self.reward[idx],
                self.next_obs[idx],
                self.terminated[idx],
                self.discount[idx],
            )
        return Batch(*(torch.from_numpy(p).to(device) for p in parts))


class RateLimiter:
    """Keeps sampled transitions near ``spi`` x inserted ones.

    Both sides are held inside a band, as in Acme/Reverb: the learner waits
    when it ran ``tolerance`` samples ahead; the actors' acks are held back
    when they ran ``max_lead`` transitions ahead (their bounded send queues
    then slow the env loops). Every wait is a short timed slice that returns
    control to its caller, and each side only waits for the other side's
    progress, which never waits for it in turn: the learner idles when its
    actors leave, ingestion goes on when the learner stops; no deadlock.
    """

    def __init__(
        self, samples_per_insert: float, min_size: int, tolerance: float, max_lead: int = 0
    ) -> None:
        self.spi, self.min_size, self.tolerance = samples_per_insert, min_size, tolerance
        self.max_lead = max_lead
        self.samples = 0
        self.waited_s = 0.0
        self.insert_waited_s = 0.0

    def can_sample(self, inserted: int, batch: int) -> bool:
        if inserted < self.min_size:
            return False
        if self.spi <= 0:
            return True
        allowed = self.spi * (inserted - self.min_size) + self.tolerance
        return self.samples + batch <= allowed

    def wait(self, inserted_fn, batch: int, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds for permission; True when granted."""
        deadline = time.monotonic() + timeout
        while not self.can_sample(inserted_fn(), batch):
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.002)
            self.waited_s += 0.002
        return True

    def sampled(self, batch: int) -> None:
        self.samples += batch

    def insert_allowed(self, inserted: int) -> bool:
        """False while the inserted transitions lead the learner's samples by
        more than ``max_lead`` transitions' worth."""
        if self.spi <= 0 or self.max_lead <= 0 or inserted < self.min_size:
            return True
        lead = (inserted - self.min_size) - self.samples / self.spi
        return lead <= self.max_lead

    def wait_insert(self, inserted_fn, timeout: float, stop) -> bool:
        """Hold an insert up to ``timeout`` s (or until ``stop``); True if allowed."""
        deadline = time.monotonic() + timeout
        t0 = time.monotonic()
        while not self.insert_allowed(inserted_fn()):
            if time.monotonic() >= deadline or stop.is_set():
                self.insert_waited_s += time.monotonic() - t0
                return False
            time.sleep(0.005)
        self.insert_waited_s += time.monotonic() - t0
        return True
