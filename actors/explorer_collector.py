"""An explorer collector: the actor of the learned explorer's training.

It asks the explorer learner (``learner/explorer_shards.py``) over Zenoh for
a training flat, drives one episode on it (known poses, or the RBPF's map
and pose where the job says so) and sends every
replan's candidates (their crops, features and the true unseen floor behind
each, :class:`~curiosity_mapper.actors.explorer.region.RecordingRule`) back,
until the learner says every flat is in. ``curiosity-mapper explorer-actor``
runs it on its own (on another machine: ``--connect`` the endpoint
``train-explorer --listen`` opened); ``train-explorer`` starts its local ones
itself.

A shard goes in parts of :data:`PART_SAMPLES` samples, each sent again until
it is answered; the collector keeps the shard until an ack says it is stored
(the learner says so only once it has synced it to disk, and acks a second
copy as a stored duplicate), so a learner restarted mid-collection on the
same endpoint loses nothing a collector still holds. A collector that cannot
connect, or gets no answer, for ``patience`` seconds gives up with an error.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time

import zenoh

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig
from curiosity_mapper.common import keys
from curiosity_mapper.common.codec import CodecError, decode, encode
from curiosity_mapper.common.errors import CuriosityMapperError

log = logging.getLogger("explorer-actor")
PATIENCE_S = 120.0  # no answer from the learner this long: give up
SHARD_TIMEOUT_S = 60.0  # one part's query (megabytes, then the learner's fsync)
PART_SAMPLES = 1500  # samples per part: about 13 MB, a fifth of a message's limit


class LearnerGone(CuriosityMapperError):
    """The explorer learner did not answer for the collector's patience."""


def run_episode(env, policy) -> dict:
    """One run from start 0 until the env or the policy ends it; the last
    info. Closes ``env``."""
    obs, info = env.reset(seed=0, options={"start": 0})
    policy.reset()
    done = False
    while not done and not policy.finished:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    env.close()
    return info


def collect_episode(
    seed: int,
    driver: str,
    tiny: float,
    decay: float,
    goal: float,
    merge: int = 1,
    poses: str = "truth",
    pose_source=None,
) -> dict:
    """The samples of one episode on ``flat:SEED`` (start 0), planned on the
    SLAM grid merged ``merge`` x ``merge``.

    ``driver`` picks who drives: ``oracle``, the explorer's rule told the
    truth, or ``open``, the rule judging every frontier open (info-gain's
    choice), so that the data holds the states of both. ``poses`` names the
    map the episode is driven and cut on: ``truth``, known poses, or another
    pose source (``rbpf``), whose factory ``pose_source`` is (the application
    wires it: ``curiosity_mapper.wiring.in_process_pose_source``). The labels
    come from the true world either way."""
    from curiosity_mapper.actors.explorer import make_chooser
    from curiosity_mapper.actors.explorer.planning import MERGES
    from curiosity_mapper.actors.explorer.region import CROPS, RecordingRule, TrueOpen

    if driver not in ("oracle", "open"):
        raise ValueError(f"unknown driver {driver!r} (oracle or open)")
    if merge not in MERGES:
        raise ValueError(f"merge must be one of {MERGES}, got {merge}")
    if poses != "truth" and pose_source is None:
        raise ValueError(f"poses {poses!r}: this collector was given no such pose source")
    env = ApartmentExploreEnv(
        EnvConfig(world=f"flat:{seed}", pose_source=poses, completeness_goal=goal),
        pose_source=pose_source,
    )
    truth = TrueOpen(env, tiny, merge)
    rule = RecordingRule(truth if driver == "oracle" else None, decay, 0.5, truth, CROPS[merge])
    run_episode(env, make_chooser(env, rule, merge=merge))
    return rule.samples()


class Collector:
    """One collector process's loop over an open Zenoh session."""

    def __init__(
        self,
        session,
        ns: str,
        actor_id: str,
        incarnation: str,
        patience: float,
        pose_sources=None,
    ) -> None:
        self.session, self.ns = session, ns
        self.actor_id, self.incarnation, self.patience = actor_id, incarnation, patience
        # a job's ``poses`` name -> the env's pose-source factory (None: known poses only)
        self.pose_sources = pose_sources
        self.episodes = self.samples = self.resends = 0

    def _ask(self, key: str, payload: bytes, timeout: float, stop: threading.Event, expect):
        """The learner's reply to one query, asked again until it comes;
        raises LearnerGone after ``patience`` seconds without one."""
        deadline, wait = time.monotonic() + self.patience, 0.2
        while not stop.is_set():
            for reply in self.session.get(key, payload=payload, timeout=timeout):
                if reply.ok is not None:
                    try:
                        return decode(reply.ok.payload, expect=expect)
                    except CodecError as exc:
                        log.error("%s: bad reply on %s (%s); again", self.actor_id, key, exc)
                else:
                    try:
                        reason = decode(reply.err.payload, expect="error")["reason"]
                    except CodecError:
                        continue  # the network's refusal (no route yet), not the learner's
                    raise CuriosityMapperError(f"the explorer learner refused: {reason}")
            if time.monotonic() > deadline:
                raise LearnerGone(
                    f"no explorer learner answered on {key} for {self.patience:.0f} s"
                )
            self.resends += 1
            stop.wait(wait)
            wait = min(2 * wait, 2.0)
        return None

    def _deliver(self, job, samples: dict, stop: threading.Event):
        """Send ``samples`` in parts until an ack says the shard is stored
        (the parts the learner lacks, again); that ack, or None on ``stop``."""
        n = len(samples["area"])
        parts = max(1, -(-n // PART_SAMPLES))
        todo = list(range(parts))
        for _round in range(3):
            ack = None
            for part in todo:
                cut = slice(part * PART_SAMPLES, (part + 1) * PART_SAMPLES)
                shard = encode(
                    "explorer.shard",
                    actor=self.actor_id,
                    incarnation=self.incarnation,
                    seed=job["seed"],
                    driver=job["driver"],
                    tiny=job["tiny"],
                    decay=job["decay"],
                    goal=job["goal"],
                    merge=job["merge"],
                    poses=job["poses"],
                    part=part,
                    parts=parts,
                    **{k: v[cut] for k, v in samples.items()},
                )
                ack = self._ask(
                    keys.explorer_shards(self.ns),
                    shard,
                    SHARD_TIMEOUT_S,
                    stop,
                    "explorer.shard_ack",
                )
                if ack is None or ack["stored"]:
                    return ack
            todo = [int(i) for i in ack["missing"]]  # a learner restarted between parts
        raise CuriosityMapperError(f"flat {job['seed']}: the learner never stored the shard")

    def run(self, stop: threading.Event) -> dict:
        ask = encode("explorer.job_query", actor=self.actor_id, incarnation=self.incarnation)
        while not stop.is_set():
            job = self._ask(
                keys.explorer_jobs(self.ns), ask, 10.0, stop, ("explorer.job", "explorer.no_job")
            )
            if job is None:
                break
            if job.kind == "explorer.no_job":
                if job["finished"]:
                    log.info("%s: every flat is in; %d episodes here", self.actor_id, self.episodes)
                    break
                stop.wait(1.0)  # the rest are leased to others: one may die
                continue
            t0 = time.time()
            poses = job["poses"]
            if poses != "truth" and self.pose_sources is None:
                raise CuriosityMapperError(
                    f"flat {job['seed']} is to be mapped with '{poses}' poses; this collector "
                    "has known poses only"
                )
            samples = collect_episode(
                job["seed"], job["driver"], job["tiny"], job["decay"], job["goal"], job["merge"],
                poses, None if poses == "truth" else self.pose_sources(poses),
            )  # fmt: skip
            ack = self._deliver(job, samples, stop)
            if ack is None:
                break
            self.episodes += 1
            self.samples += len(samples["area"])
            log.info(
                "%s: flat %d (%s, %s poses) in %.1f s, %d samples%s; %d flats left",
                self.actor_id,
                job["seed"],
                job["driver"],
                poses,
                time.time() - t0,
                ack["samples"],
                " (a duplicate)" if ack["duplicate"] else "",
                ack["left"],
            )
        return {"episodes": self.episodes, "samples": self.samples, "resends": self.resends}


def run_collector(
    zopts, actor_id: str, stop: threading.Event, patience: float = PATIENCE_S, pose_sources=None
):
    """The ``explorer-actor`` process: join the network, claim ``actor_id``,
    collect until every flat is in or ``stop``; ``pose_sources`` as
    :class:`Collector`'s."""
    from curiosity_mapper.common import presence
    from curiosity_mapper.common.transport import open_session, zenoh_reason

    try:
        session = open_session(zopts, connect_timeout=patience)
    except zenoh.ZError as exc:
        raise LearnerGone(
            f"could not reach {', '.join(zopts.connect) or 'a learner'} in {patience:.0f} s: "
            f"{zenoh_reason(exc)}"
        ) from None
    try:
        token, incarnation = presence.claim(session, zopts.namespace, "actor", actor_id)
        try:
            collector = Collector(
                session, zopts.namespace, actor_id, incarnation, patience, pose_sources
            )
            return collector.run(stop)
        finally:
            token.undeclare()
    finally:
        with contextlib.suppress(zenoh.ZError):
            session.close()
