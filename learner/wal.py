"""The learner's write-ahead log: an accepted batch is on disk before its ack.

Each batch the ledger accepts (a new sequence number, not a resend) is
appended, as the encoded message the actor sent, to the current segment
``OUT/wal/wal_<n>.log``; the ingestion thread syncs the segment (fdatasync)
once per pass, before it answers the acks of that pass (group commit). A
checkpoint starts segment n + 1 and records n + 1 in itself: it covers every
segment below. ``--resume`` loads the checkpoint and replays the segments
from the one it names through the ledger, so the replay, the n-step windows
and the per-actor counts come back as they were at the moment of the kill.

A segment is an 8-byte magic, the segment number (u64), then records of
length (u32), CRC-32 of the payload (u32), payload. A record that does not
check out and reaches the end of the last segment is a write the kill cut
short (never synced, so never acknowledged): it is cut off with a warning.
Anything else that does not check out is an error naming the file.
"""

from __future__ import annotations

import logging
import os
import struct
import threading
import zlib
from collections.abc import Iterator
from pathlib import Path

from curiosity_mapper.common.errors import ConfigError

log = logging.getLogger("wal")
MAGIC = b"CMWAL1\n\0"
HEADER = struct.Struct("<8sQ")  # magic, segment number
RECORD = struct.Struct("<II")  # payload length, CRC-32 of the payload
MAX_RECORD = 64 << 20  # far above a 4,096-step batch: a larger length is damage
FOLDER = "wal"


def segment_path(folder: Path, number: int) -> Path:
    return Path(folder) / f"wal_{number:010d}.log"


def segments(folder: Path) -> list[tuple[int, Path]]:
    """(number, path) of the segments in ``folder``, oldest first."""
    found = []
    for path in Path(folder).glob("wal_*.log"):
        try:
            found.append((int(path.stem[4:]), path))
        except ValueError:
            continue
    return sorted(found)


def has_records(folder: Path) -> bool:
    """Whether any segment holds more than its header (a run is on record)."""
    return any(p.stat().st_size > HEADER.size for _, p in segments(folder))


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class WriteAheadLog:
    """The open segment: :meth:`append` under the caller's lock, :meth:`sync`
    before the acks go out, :meth:`rotate` at a checkpoint."""

    def __init__(self, folder: Path, segment: int) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._fd = -1
        self._dirty = False
        self.records = self.bytes = self.syncs = 0
        self._open(segment)

    def _open(self, segment: int) -> None:
        path = segment_path(self.folder, segment)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o644)
        os.write(fd, HEADER.pack(MAGIC, segment))
        os.fsync(fd)
        _fsync_dir(self.folder)  # the new name survives a power cut too
        self._fd, self.segment, self.path = fd, segment, path

    def append(self, payload: bytes) -> None:
        """Write one record (not yet synced: :meth:`sync` makes it durable)."""
        record = RECORD.pack(len(payload), zlib.crc32(payload)) + payload
        with self._lock:
            view = memoryview(record)
            while view:  # a regular file takes it whole; a short write is only retried
                view = view[os.write(self._fd, view) :]
            self._dirty = True
            self.records += 1
            self.bytes += len(record)

    def sync(self) -> None:
        """Every record appended so far on disk (a no-op when there is none)."""
        with self._lock:
            if self._dirty:
                os.fdatasync(self._fd)
                self._dirty = False
                self.syncs += 1

    def rotate(self) -> int:
        """Close this segment (synced) and start the next; its number."""
        with self._lock:
            if self._dirty:
                os.fdatasync(self._fd)
                self._dirty = False
            os.close(self._fd)
            self._open(self.segment + 1)
            return self.segment

    def drop_before(self, segment: int) -> int:
        """Delete the segments below ``segment`` (checkpoints cover them)."""
        dropped = 0
        for number, path in segments(self.folder):
            if number < segment:
                path.unlink(missing_ok=True)
                dropped += 1
        return dropped

    def close(self) -> None:
        with self._lock:
            if self._fd >= 0:
                if self._dirty:
                    os.fdatasync(self._fd)
                os.close(self._fd)
                self._fd = -1


def read_segment(path: Path, number: int, last: bool) -> tuple[list[bytes], int | None]:
    """The payloads of one segment, and the offset to cut it at when its
    final record is torn (``last`` only; None: intact)."""
    data = Path(path).read_bytes()
    if len(data) < HEADER.size:
        if last:
            return [], 0  # killed while it was being created: nothing in it was acked
        raise ConfigError(f"{path}: write-ahead log segment shorter than its header")
    magic, stored = HEADER.unpack_from(data)
    if magic != MAGIC or stored != number:
        raise ConfigError(
            f"{path}: not write-ahead log segment {number} (magic {magic!r}, number {stored})"
        )
    out, at = [], HEADER.size
    while at < len(data):
        problem, end = _record_problem(data, at)
        if problem:
            if last and end >= len(data):
                return out, at
            raise ConfigError(
                f"{path}: record {len(out)} at byte {at} is damaged ({problem}) and records "
                "follow it: the log cannot be trusted; refusing to resume on less than "
                "the learner acknowledged"
            )
        out.append(data[at + RECORD.size : end])
        at = end
    return out, None


def _record_problem(data: bytes, at: int) -> tuple[str, int]:
    """('', end) for an intact record at ``at``, else (what is wrong, where it ends)."""
    if len(data) - at < RECORD.size:
        return "a header cut short", len(data)
    length, crc = RECORD.unpack_from(data, at)
    end = at + RECORD.size + length
    if length > MAX_RECORD:
        return f"length {length}", len(data)
    if end > len(data):
        return "a payload cut short", end
    if zlib.crc32(data[at + RECORD.size : end]) != crc:
        return "checksum mismatch", end
    return "", end


def _truncate(path: Path, size: int) -> None:
    fd = os.open(path, os.O_WRONLY)
    try:
        os.ftruncate(fd, size)
        os.fsync(fd)
    finally:
        os.close(fd)


def recover(folder: Path, first: int) -> tuple[Iterator[tuple[Path, bytes]], dict]:
    """(file, payload) of each record of segments ``first`` on, oldest first, and what was found
    (``segments``, ``records``, ``torn``: the file whose torn tail was cut off).
    A missing segment in the run is an error naming it; a torn tail of the
    newest segment is truncated (synced) so that later appends follow intact
    records."""
    folder = Path(folder)
    found = [(n, p) for n, p in segments(folder) if n >= first]
    info = {"segments": len(found), "records": 0, "torn": "", "next_segment": first}
    if not found:
        return iter(()), info
    numbers = [n for n, _ in found]
    if numbers[0] != first or numbers != list(range(first, first + len(numbers))):
        missing = sorted(set(range(first, numbers[-1] + 1)) - set(numbers))
        raise ConfigError(
            f"{segment_path(folder, missing[0])}: write-ahead log segment missing (the "
            f"checkpoint covers the log up to segment {first}, found {numbers}): "
            "what it held was acknowledged and cannot be restored"
        )
    payloads: list[bytes] = []
    for i, (number, path) in enumerate(found):
        last = i == len(found) - 1
        records, cut = read_segment(path, number, last)
        payloads.extend((path, r) for r in records)
        if cut is not None:
            log.warning(
                "%s: the last record was cut short by the kill (never synced, so never "
                "acknowledged): %d bytes dropped",
                path,
                path.stat().st_size - cut,
            )
            info["torn"] = str(path)
            if cut == 0:  # not even its header was written: the number is free again
                path.unlink()
                numbers.pop()
            else:
                _truncate(path, cut)
    info["records"] = len(payloads)
    info["next_segment"] = numbers[-1] + 1 if numbers else first
    return iter(payloads), info
