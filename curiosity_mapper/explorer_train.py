"""``train-explorer``: the learned explorer's training, from a named configuration.

The explorer (:mod:`curiosity_mapper.actors.explorer`) learns one thing: which
frontiers open onto unseen floor (:class:`~curiosity_mapper.actors.explorer.
region.RegionNet`). Training is supervised, in three steps, each resumable:

1. **collect**: ``data.flats`` training flats (seeds from ``data.first_seed``
   + 100,000 x ``run.seed``), one episode each, mapped with known poses or
   with the RBPF (``data.poses``), over this project's actor-learner system
   on Zenoh: this process serves the flats and takes the samples in
   (``learner/explorer_shards.py``), ``run.actors`` ``explorer-actor``
   processes drive (``actors/explorer_collector.py``), and more can join
   from other machines (``run.listen``). Every replan's
   candidates, their crops, features and label (the true unseen floor
   behind each, :func:`~curiosity_mapper.actors.explorer.region.unseen_area`),
   land in ``OUT/data/flat_SEED.npz``, acked once synced. The
   episodes alternate between two drivers, so that the data holds the states
   of both the rule the model serves and of info-gain: the rule told the
   truth (``oracle``) and the rule judging every frontier open;
2. **fit**: binary cross-entropy of P(area > ``data.tiny``) over every
   ``model.every``-th replan, random rotations and flips of the crops, one
   flat in ten held out; ``OUT/fit.json`` has the losses per epoch;
3. **validate**: the explorer against nearest and info-gain on
   ``validation.flats`` flats of ``flat:validation`` (known poses, start 0,
   the 95 % goal), paired, into ``OUT/validation.json``.

``OUT/explorer.pt`` is the explorer file: the model, the rule, the chooser's
settings and, in its meta, the resolved configuration, the data, the fit and
the validation. ``--resume`` keeps the shards and the fit already in
``OUT`` and does what is left.
"""

from __future__ import annotations

import json
import multiprocessing
import re
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from curiosity_mapper.common.config import (
    apply_sets,
    from_dict,
    param,
    read_toml,
    to_dict,
    to_toml,
)
from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.runs import code_version

MARK = 0.95  # the completeness the paths are measured to
SEED_STRIDE = 100_000  # run.seed k draws training flats from first_seed + k x this


@dataclass
class DataConfig:
    flats: int = param(300, "training flats, one episode each")
    first_seed: int = param(1000, "the first training flat's seed (flat:train starts at 1000)")
    tiny: float = param(1.0, "m2 of unseen floor under which a frontier leads nowhere")
    collect_decay: float = param(0.2, "the drivers' decay (info-gain's rule)")
    merge: int = param(
        1, "SLAM cells merged into one planning cell, each side (1: 5 cm, 2: 10 cm): data and file"
    )
    poses: str = param("truth", "the map the episodes are driven and cut on: truth or rbpf")


@dataclass
class ModelConfig:
    hidden: int = param(32, "the head's hidden units")
    epochs: int = param(6, "passes over the data")
    every: int = param(2, "fit on every n-th replan of an episode (they overlap)")
    batch: int = param(256, "samples per step")
    lr: float = param(1e-3, "Adam's learning rate")
    threads: int = param(2, "torch threads while fitting")


@dataclass
class RuleConfig:
    decay: float = param(0.2, "information gain per metre's lambda among the open candidates")
    threshold: float = param(0.5, "P(open) from which a candidate counts as open")
    tour: int = param(
        0, "0: information gain per metre among the open; n: an open tour over the n nearest"
    )
    keep_m: float = param(
        0.0, "the tour keeps its current goal while a tour from it is at most this longer, m"
    )


@dataclass
class ChooserSection:
    # the saved file's ChooserConfig fields (checked by it); the collection
    # drives info-gain's rule and never reads them
    sweep: float = param(0.0, "the endgame over the gaps between beams, m2 (ChooserConfig.sweep)")


@dataclass
class ValidationConfig:
    flats: int = param(50, "flat:validation flats the trained explorer is measured on (0: none)")


@dataclass
class ExplorerRunConfig:
    out: Path = param(Path("runs/explorer"), "run folder: data, fit, validation, explorer.pt")
    workers: int = param(2, "validating processes")
    actors: int = param(2, "local explorer-actor processes collecting (0: remote ones only)")
    listen: list[str] = param(
        [], "endpoints the collection listens on (default: a free loopback port)", metavar="EP"
    )
    connect: list[str] = param(
        [], "a router the collection joins instead (collectors reach it there)", metavar="EP"
    )
    zenoh_config: str = param("", "the learner session's zenoh json5 file (a router's login)")
    actor_zenoh_config: str = param("", "the local collectors' zenoh json5 file (their login)")
    namespace: str = param("cm", "the collection's key prefix")
    seed: int = param(0, "the run's seed: its training flats, the fit's initial weights and order")
    resume: bool = param(False, "keep what OUT holds (shards, the fit) and do what is left")

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.workers < 1 or self.actors < 0:
            raise ConfigError("run.workers must be >= 1 and run.actors >= 0")
        if self.listen and self.connect:
            raise ConfigError(
                "run.listen and run.connect together: a router's client cannot be reached "
                "by other clients; collectors --connect the router instead"
            )
        if self.actors == 0 and not (self.listen or self.connect):
            raise ConfigError(
                "run.actors=0 needs run.listen or run.connect: remote collectors must reach it"
            )
        from curiosity_mapper.common.keys import check_namespace

        check_namespace(self.namespace)
        for what, endpoints in (("listen", self.listen), ("connect", self.connect)):
            for endpoint in endpoints:
                m = re.fullmatch(r"(tcp|tls)/(\S+):(\d+)", endpoint)
                if m is None or not 1 <= int(m.group(3)) <= 65535:
                    raise ConfigError(
                        f"run.{what}: {endpoint!r} is not tcp/HOST:PORT (or tls/) "
                        "with a port in 1..65535"
                    )
        for what in ("zenoh_config", "actor_zenoh_config"):
            path = getattr(self, what)
            if path and not Path(path).is_file():
                raise ConfigError(f"run.{what}: no such file {path!r}")


@dataclass
class ExplorerTrainConfig:
    """One explorer training run."""

    description: str = param("", "what the configuration is for")
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    rule: RuleConfig = field(default_factory=RuleConfig)
    chooser: ChooserSection = field(default_factory=ChooserSection)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    run: ExplorerRunConfig = field(default_factory=ExplorerRunConfig)

    def __post_init__(self) -> None:
        if self.data.flats < 1 or self.model.epochs < 1 or self.model.every < 1:
            raise ConfigError("data.flats, model.epochs and model.every must be >= 1")
        if self.rule.tour < 0 or self.rule.keep_m < 0:
            raise ConfigError(
                f"rule.tour and rule.keep_m must be >= 0, got {self.rule.tour}, {self.rule.keep_m}"
            )
        if not 0.0 < self.rule.threshold < 1.0:
            raise ConfigError(f"rule.threshold must be in (0, 1), got {self.rule.threshold}")
        from curiosity_mapper.actors.explorer.chooser import ChooserConfig

        try:
            ChooserConfig(sweep=self.chooser.sweep)
        except ConfigError as exc:
            raise ConfigError(f"chooser.{exc}") from exc
        from curiosity_mapper.actors.explorer.planning import MERGES
        from curiosity_mapper.wiring import IN_PROCESS  # what the collectors can build

        if self.data.merge not in MERGES:
            raise ConfigError(f"data.merge must be one of {MERGES}, got {self.data.merge}")
        if self.data.poses not in IN_PROCESS:
            raise ConfigError(
                f"data.poses must be {' or '.join(IN_PROCESS)}, got {self.data.poses!r}"
            )
        if self.validation.flats < 0 or self.validation.flats > 100:
            raise ConfigError("validation.flats must be 0..100 (flat:validation has 100)")


def config_dir() -> Path:
    return Path(__file__).resolve().parent.parent / "configs" / "explorer"


def available() -> list[str]:
    """The named explorer configurations (``configs/explorer/*.toml``)."""
    return sorted(p.stem for p in config_dir().glob("*.toml"))


def resolve(name_or_path: str, sets: list[str] = ()) -> tuple[ExplorerTrainConfig, str]:
    """The configuration (a name from :func:`available` or a file), then ``sets``,
    and the name it goes by."""
    path = Path(name_or_path)
    if not path.suffix:
        path = config_dir() / f"{name_or_path}.toml"
    if not path.is_file():
        raise ConfigError(
            f"no explorer configuration {name_or_path!r} (there are: {', '.join(available())})"
        )
    data = apply_sets(ExplorerTrainConfig, read_toml(path), list(sets))
    return from_dict(ExplorerTrainConfig, data, path=""), path.stem


def as_toml(cfg: ExplorerTrainConfig, name: str) -> str:
    """The resolved configuration as a TOML file that :func:`resolve` reads back."""
    header = (
        f"{name}: resolved by curiosity-mapper {code_version()}.\n"
        "Every field is written; `curiosity-mapper train-explorer --config THIS_FILE` reruns it."
    )
    return to_toml(to_dict(cfg), header)


# -- collect ---------------------------------------------------------------------


def training_seeds(cfg: ExplorerTrainConfig) -> list[int]:
    first = cfg.data.first_seed + SEED_STRIDE * cfg.run.seed
    return list(range(first, first + cfg.data.flats))


def collect(cfg: ExplorerTrainConfig, log) -> dict:
    """Every training flat's shard in ``OUT/data``, collected over Zenoh.

    This process is the explorer learner (:mod:`~curiosity_mapper.learner.
    explorer_shards`): it listens on ``run.listen`` (default: a free loopback
    port), hands out the flats whose shards are missing and acks each shard
    once it is synced to disk. ``run.actors`` local ``explorer-actor``
    processes collect; more may join from other machines with ``--connect``
    to a listened endpoint. Returns when every shard is in."""
    from curiosity_mapper.learner.explorer_shards import Job, ShardStore

    folder = cfg.run.out / "data"
    jobs = [
        Job(seed, "oracle" if i % 2 == 0 else "open") for i, seed in enumerate(training_seeds(cfg))
    ]
    d = cfg.data
    store = ShardStore(folder, jobs, d.tiny, d.collect_decay, MARK, d.merge, d.poses)
    out = {"flats": cfg.data.flats, "shards": str(folder)}
    if store.finished():
        return out
    out["collection"] = _collect_over_zenoh(cfg, store, log)
    return out


LINGER_S = 3.0  # serving 'finished' this long after the last shard, for remote collectors
CONNECT_TIMEOUT_S = 120.0  # the learner's wait for the router it --connects


def local_endpoint(listen: str) -> str:
    """Where this machine's collectors reach a listened ``PROTO/HOST:PORT``:
    the endpoint itself, or loopback for a wildcard host."""
    proto, rest = listen.split("/", 1)
    host, port = rest.rsplit(":", 1)
    if host in ("0.0.0.0", "[::]", "::"):
        host = "127.0.0.1" if host == "0.0.0.0" else "[::1]"
    return f"{proto}/{host}:{port}"


def _collect_over_zenoh(cfg: ExplorerTrainConfig, store, log) -> dict:
    import threading

    import zenoh

    from curiosity_mapper.cli.base import cli_argv
    from curiosity_mapper.common.errors import RunFailed
    from curiosity_mapper.common.process import stop_processes
    from curiosity_mapper.common.transport import (
        ZenohOptions,
        free_tcp_port,
        login_name,
        open_session,
        zenoh_reason,
    )
    from curiosity_mapper.learner.explorer_shards import serve_shards

    r = cfg.run
    listen = list(r.listen) or ([] if r.connect else [f"tcp/127.0.0.1:{free_tcp_port()}"])
    zopts = ZenohOptions(
        mode="client" if r.connect else "peer",
        listen=listen,
        connect=list(r.connect),
        namespace=r.namespace,
        config_file=r.zenoh_config,
    )
    try:
        session = open_session(zopts, connect_timeout=CONNECT_TIMEOUT_S)
    except zenoh.ZError as exc:  # a router that is not up, or that refused the login
        user = login_name(zopts)
        hint = f" (or it refused the login '{user}' of {r.zenoh_config})" if user else ""
        raise RunFailed(
            f"the explorer learner could not join {', '.join(r.connect)} in "
            f"{CONNECT_TIMEOUT_S:.0f} s: {zenoh_reason(exc)}{hint}"
        ) from None
    stop = threading.Event()
    server = threading.Thread(
        target=serve_shards, args=(session, r.namespace, store, stop), daemon=True
    )
    server.start()
    logs = r.out / "logs"
    logs.mkdir(exist_ok=True)
    todo, t0 = store.left, time.time()
    log(
        f"[train-explorer] collecting {todo} episodes ({store.stats()['done']} already there) "
        f"with {r.actors} local explorer-actor(s); the learner "
        + (f"joined {', '.join(r.connect)}" if r.connect else f"listens on {', '.join(listen)}")
        + f" (namespace {r.namespace})"
    )
    reach = local_endpoint(listen[0]) if listen else r.connect[0]
    login = ["--zenoh-config", r.actor_zenoh_config] if r.actor_zenoh_config else []
    procs: list[subprocess.Popen] = []
    try:
        for i in range(r.actors):
            argv = cli_argv(
                "explorer-actor", "--connect", reach, "--namespace", r.namespace,
                "--id", f"collector{i}", *login,
            )  # fmt: skip
            with open(logs / f"collector{i}.log", "ab") as f:
                procs.append(subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT))
        shown, waiting = 0, list(procs)
        while not store.finished():
            with store.changed:
                store.changed.wait(1.0)
            if not server.is_alive():
                raise RunFailed(f"the explorer learner stopped serving: {store.failure!r}")
            k = todo - store.left
            if k >= shown + 25 or (k == todo and k > shown):
                shown = k
                rate = k / (time.time() - t0)
                log(f"[train-explorer] collected {k}/{todo} ({rate:.2f} episodes/s)")
            if waiting and all(p.poll() is not None for p in waiting) and not store.finished():
                failed = any(p.returncode != 0 for p in waiting)
                if failed or not (r.listen or r.connect):  # or nobody else can join
                    tail = (logs / "collector0.log").read_text(errors="replace")[-1500:]
                    raise RunFailed(
                        f"every local explorer-actor exited with {store.left} flats to go; "
                        f"collector0's log ends:\n{tail}"
                    )
                waiting = []
                log("[train-explorer] the local collectors are gone; waiting for remote ones")
        done_at = time.time()
        for p in procs:  # told 'finished' at their next ask; one still driving a flat
            try:  # that another finished is stopped below
                p.wait(timeout=max(done_at + 60 - time.time(), 0.1))
            except subprocess.TimeoutExpired:
                break
        time.sleep(max(LINGER_S - (time.time() - done_at), 0.0))
    finally:
        stop_processes(procs, timeout=10.0)
        stop.set()
        server.join(timeout=5)
        session.close()
    stats = store.stats()
    stats["seconds"] = round(time.time() - t0, 1)
    log(
        f"[train-explorer] collection: {stats['received']} shards, {stats['samples']} samples in "
        f"{stats['seconds']} s; {stats['duplicates']} duplicates, {stats['refused']} refused, "
        f"{stats['released']} leases of collectors gone, {stats['reissued']} run out"
    )
    return stats


def load_shards(cfg: ExplorerTrainConfig) -> dict[str, np.ndarray]:
    """Every ``model.every``-th replan of each shard, with the shard's index."""
    parts = []
    for i, seed in enumerate(training_seeds(cfg)):
        with np.load(cfg.run.out / "data" / f"flat_{seed}.npz") as f:
            keep = f["replan"] % cfg.model.every == 0
            part = {k: f[k][keep] for k in ("fine", "coarse", "phi", "area")}
        part["flat"] = np.full(int(keep.sum()), i)
        parts.append(part)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


# -- fit -------------------------------------------------------------------------


def fit(cfg: ExplorerTrainConfig, log):
    """The model fitted to the shards, and its history."""
    import torch

    from curiosity_mapper.actors.explorer.region import CROPS, RegionNet

    torch.manual_seed(cfg.run.seed)
    torch.set_num_threads(cfg.model.threads)
    data = load_shards(cfg)
    y = (data["area"] > cfg.data.tiny).astype(np.float32)
    held = data["flat"] % 10 == 0
    fine, coarse, phi, yt = (
        torch.as_tensor(a) for a in (data["fine"], data["coarse"], data["phi"], y)
    )
    net = RegionNet(cfg.model.hidden, CROPS[cfg.data.merge])
    opt = torch.optim.Adam(net.parameters(), lr=cfg.model.lr)
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    train_idx, held_idx = np.nonzero(~held)[0], torch.as_tensor(np.nonzero(held)[0])
    rng = np.random.default_rng(cfg.run.seed)
    history = []
    log(
        f"[train-explorer] fitting on {len(train_idx)} samples ({y.mean():.1%} open), "
        f"{len(held_idx)} held out"
    )
    for epoch in range(cfg.model.epochs):
        t0 = time.time()
        net.train()
        rng.shuffle(train_idx)
        total = 0.0
        for s in range(0, len(train_idx), cfg.model.batch):
            b = torch.as_tensor(train_idx[s : s + cfg.model.batch])
            f, c = fine[b], coarse[b]
            k = int(rng.integers(4))  # the same rotation and flip of both crops
            f, c = torch.rot90(f, k, (1, 2)), torch.rot90(c, k, (2, 3))
            if rng.random() < 0.5:
                f, c = torch.flip(f, (2,)), torch.flip(c, (3,))
            loss = bce(net(f, c, phi[b]), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        net.eval()
        with torch.no_grad():
            logits = torch.cat(
                [net(fine[i], coarse[i], phi[i]) for i in torch.split(held_idx, 4096)]
            )
            held_loss = float(bce(logits, yt[held_idx]))
            acc = float(((logits > 0).float() == yt[held_idx]).float().mean())
        row = {
            "epoch": epoch,
            "train_loss": round(total / len(train_idx), 4),
            "held_loss": round(held_loss, 4),
            "held_accuracy": round(acc, 4),
            "seconds": round(time.time() - t0, 1),
        }
        history.append(row)
        log(
            f"[train-explorer] epoch {epoch + 1}/{cfg.model.epochs}: train loss "
            f"{row['train_loss']}, held-out loss {row['held_loss']}, accuracy {acc:.3f}"
        )
    return net, {
        "samples": int(len(train_idx)),
        "held_out": int(len(held_idx)),
        "open_share": round(float(y.mean()), 4),
        "epochs": history,
    }


# -- validate --------------------------------------------------------------------


def _validate_one(job: tuple) -> dict:
    who, world, path = job
    from curiosity_mapper.actors.env import EnvConfig
    from curiosity_mapper.actors.explorer_collector import run_episode
    from curiosity_mapper.evaluate import make_policy
    from curiosity_mapper.wiring import make_env

    env = make_env(EnvConfig(world=world, pose_source="truth", completeness_goal=MARK))
    # evaluate's policies: an explorer file's torch on one thread (two workers of
    # two threads each ran 5 x slower)
    info = run_episode(env, make_policy(path if who == "explorer" else who, env, 0))
    return {
        "policy": who,
        "world": world,
        "path_m": round(float(info["trajectory_length"]), 3),
        "actions": int(info["actions"]),
        "reached_95": bool(info["completeness"] >= MARK),
        "crashed": bool(info["crashed"]),
    }


def paired(values, reference) -> dict:
    """The geometric mean of ``values / reference`` with a 95 % percentile
    bootstrap of the mean log ratio (2,000 resamples, seed 0)."""
    logs = np.log(np.asarray(values, np.float64) / np.asarray(reference, np.float64))
    boot = np.random.default_rng(0).choice(logs, (2000, len(logs))).mean(1)
    low, high = np.percentile(boot, [2.5, 97.5])
    return {
        "ratio": round(float(np.exp(logs.mean())), 4),
        "ci95": [round(float(np.exp(low)), 4), round(float(np.exp(high)), 4)],
    }


def validate(cfg: ExplorerTrainConfig, path: Path, log) -> dict:
    from curiosity_mapper.common.catalog import expand_worlds

    worlds = expand_worlds(f"flat:validation:{cfg.validation.flats}")
    jobs = [(who, w, str(path)) for who in ("explorer", "nearest", "info-gain") for w in worlds]
    log(f"[train-explorer] validating on {len(worlds)} flat:validation flats ({len(jobs)} runs)")
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(cfg.run.workers) as pool:
        rows = pool.map(_validate_one, jobs)
    names = ("explorer", "nearest", "info-gain")
    by = {who: {r["world"]: r for r in rows if r["policy"] == who} for who in names}
    mine = [by["explorer"][w]["path_m"] for w in worlds]
    out = {
        "worlds": f"flat:validation:{cfg.validation.flats}",
        "poses": "truth",
        "goal": MARK,
        "policies": {
            who: {
                "path_to_95_m": round(sum(r["path_m"] for r in runs.values()), 1),
                "actions": sum(r["actions"] for r in runs.values()),
                "reached_95": sum(r["reached_95"] for r in runs.values()),
                "crashes": sum(r["crashed"] for r in runs.values()),
            }
            for who, runs in by.items()
        },
        "vs_nearest": paired(mine, [by["nearest"][w]["path_m"] for w in worlds]),
        "vs_info_gain": paired(mine, [by["info-gain"][w]["path_m"] for w in worlds]),
        "runs": rows,
    }
    near, ig = out["vs_nearest"], out["vs_info_gain"]
    log(
        f"[train-explorer] path to 95 % / nearest {near['ratio']} {near['ci95']}, "
        f"/ info-gain {ig['ratio']} {ig['ci95']}"
    )
    return out


# -- the run ---------------------------------------------------------------------


def train_explorer(cfg: ExplorerTrainConfig, name: str, log) -> dict[str, Any]:
    """Collect, fit, save, validate; what it made goes into ``run.out``."""
    import torch

    from curiosity_mapper.actors.explorer import save_explorer
    from curiosity_mapper.actors.explorer.chooser import ChooserConfig
    from curiosity_mapper.actors.explorer.region import CROPS, RegionNet
    from curiosity_mapper.actors.planners import planner_config

    out = cfg.run.out
    if out.exists() and any(out.iterdir()) and not cfg.run.resume:
        raise ConfigError(f"{out} is not empty: give --resume to continue it, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    resolved = to_dict(cfg)
    (out / "config.toml").write_text(to_toml(resolved, header=f"train-explorer --config {name}"))
    t0 = time.time()
    data = collect(cfg, log)
    fit_file = out / "fit.pt"
    if fit_file.is_file():
        blob = torch.load(fit_file, weights_only=False)
        net = RegionNet(cfg.model.hidden, CROPS[cfg.data.merge])
        net.load_state_dict(blob["state"])
        fitted = blob["fit"]
        log(f"[train-explorer] the fit in {fit_file} kept")
    else:
        net, fitted = fit(cfg, log)
        torch.save({"state": net.state_dict(), "fit": fitted}, fit_file)
        (out / "fit.json").write_text(json.dumps(fitted, indent=1))
    ig = planner_config("info-gain")
    chooser = ChooserConfig(
        min_frontier_size=ig.min_frontier_size,
        replan_every=ig.replan_every,
        merge=cfg.data.merge,
        sweep=cfg.chooser.sweep,
    )
    rule = {**asdict(cfg.rule), "tiny": cfg.data.tiny}
    meta = {
        "config": name,
        "train_config": resolved,
        "code_version": code_version(),
        "data": data,
        "fit": {k: v for k, v in fitted.items() if k != "epochs"} | {"last": fitted["epochs"][-1]},
    }
    path = out / "explorer.pt"
    save_explorer(path, net.eval(), rule, chooser, meta)
    result: dict[str, Any] = {"out": str(out), "explorer": str(path), "config": name}
    if "collection" in data:
        result["collection"] = data["collection"]
    if cfg.validation.flats > 0:
        checked = validate(cfg, path, log)
        (out / "validation.json").write_text(json.dumps(checked, indent=1))
        meta["validation"] = {k: v for k, v in checked.items() if k != "runs"}
        save_explorer(path, net.eval(), rule, chooser, meta)
        result.update(vs_nearest=checked["vs_nearest"], vs_info_gain=checked["vs_info_gain"])
    result["seconds"] = round(time.time() - t0, 1)
    return result
