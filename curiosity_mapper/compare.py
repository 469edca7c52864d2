"""``curiosity-mapper compare``: several policies on the same worlds, starts
and stopping rule; paired figures with bootstrap intervals.

Every (policy, world, start, run) is one job: the episode of
:func:`curiosity_mapper.evaluate.run_episode` with its per-step trace, under
one rule for every policy (:data:`STOP_RULE`). Jobs run in a pool of spawned
processes (or in this process with one worker) and each result is cached as a
JSON file keyed by everything it depends on (:func:`job_key`), so a second
call computes only what is missing and a changed policy file is run again.
The figures are computed from the cached traces at report time
(:mod:`~curiosity_mapper.compare_metrics`); the files are written by
:mod:`~curiosity_mapper.compare_report`.

This module imports no simulator at the top: a spawned worker sets its thread
counts before numba or torch load.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import json
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from curiosity_mapper.common.errors import ConfigError, CuriosityMapperError
from curiosity_mapper.common.process import use_one_thread

STOP_RULE = (
    "a run ends at the first of: a crash; the SLAM map's goal completeness ({goal:g}); "
    "{stop} actions in a row with no reachable frontier by the env's detector; {budget} "
    "actions. A planner's own 'finished' does not end it (it stands still until the rule does)."
)
CACHE_VERSION = 1
TOUR_MODULES = (
    "curiosity_mapper.reference_tour",
    "curiosity_mapper.common.sight",
    "curiosity_mapper.common.planning",
    "curiosity_mapper.common.robot",
)


@dataclass(frozen=True)
class Protocol:
    """What every policy's runs share; all of it keys the cache."""

    poses: str = "rbpf"
    goal: float = 0.99  # curiosity_mapper.evaluate.EVAL_GOAL
    explored_stop: int = 30
    max_actions: int = 500
    seed: int = 0

    def check(self) -> None:
        if self.poses not in ("rbpf", "truth"):
            raise ConfigError(f"--poses must be rbpf or truth, got {self.poses!r}")
        if not 0 < self.goal <= 1 or self.max_actions < 1 or self.explored_stop < 1:
            raise ConfigError("need 0 < goal <= 1, --max-actions >= 1 and --explored-stop >= 1")

    def rule(self) -> str:
        return STOP_RULE.format(goal=self.goal, stop=self.explored_stop, budget=self.max_actions)


@dataclass(frozen=True)
class PolicyRef:
    """A policy as the command line named it, with what keys its results."""

    spec: str  # as given: a planner name, random, or a file path
    label: str  # its row: the name, or the file's stem
    kind: str  # planner | random | file (an Actor's) | explorer (a chooser's file)
    digest: str


# -- policies -------------------------------------------------------------------


def planner_names() -> list[str]:
    from curiosity_mapper.actors import planners

    return [*planners.planner_names(), *planners.ALIASES]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def resolve_policy(spec: str) -> PolicyRef:
    """A planner name, ``random`` or a policy file; anything else is refused
    with the names there are."""
    from curiosity_mapper.actors import planners

    names = planner_names()
    if spec in names:
        return PolicyRef(spec, spec, "planner", planners.planner_digest(spec))
    if spec == "random":
        from curiosity_mapper.actors import policies

        return PolicyRef(spec, spec, "random", _sha256(Path(inspect.getfile(policies))))
    path = Path(spec)
    if path.is_file():
        from curiosity_mapper.actors.explorer import explorer_digest, is_explorer_file

        if is_explorer_file(path):
            return PolicyRef(spec, path.stem, "explorer", explorer_digest(path))
        return PolicyRef(spec, path.stem, "file", _sha256(path))
    raise ConfigError(
        f"unknown policy '{spec}': use a planner ({', '.join(names)}), random, "
        "or a policy file (.pt) that exists"
    )


def resolve_policies(specs: list[str], reference: str | None) -> tuple[list[PolicyRef], PolicyRef]:
    """The policies in order and the reference (default: the first)."""
    if not specs:
        raise ConfigError("--policies needs at least one policy")
    refs = [resolve_policy(s) for s in specs]
    labels = [r.label for r in refs]
    if len(set(labels)) < len(labels):
        twice = sorted({x for x in labels if labels.count(x) > 1})
        raise ConfigError(f"two policies share the row name {', '.join(twice)}; rename a file")
    wanted = reference or specs[0]
    ref = next((r for r in refs if wanted in (r.spec, r.label)), None)
    if ref is None:
        raise ConfigError(f"--reference {wanted} is not one of --policies ({', '.join(labels)})")
    return refs, ref


# -- worlds ---------------------------------------------------------------------


@dataclass(frozen=True)
class WorldRef:
    spec: str  # a name resolve_world takes (flat:3, env2, a YAML path)
    name: str
    digest: str  # of the map and its starts


def world_digest(world) -> str:
    h = hashlib.sha256()
    h.update(repr((world.cells.shape, world.resolution, world.origin)).encode())
    h.update(world.cells.tobytes())
    h.update(world.starts.tobytes())
    return h.hexdigest()[:16]


def load_sets(worlds: str, starts: int) -> tuple[dict[str, list[WorldRef]], list[dict]]:
    """Each comma item of ``worlds`` is a set (``flat:test:50`` is one set of
    50 flats, ``env2+env3`` one set of both); a world that fails to load is a
    failure naming it and why, and the others go on."""
    from curiosity_mapper.common.catalog import expand_worlds, resolve_world

    sets, failures = {}, []
    for item in (w.strip() for w in worlds.split(",") if w.strip()):
        sets.setdefault(item, [])
        try:
            names = [name for part in item.split("+") for name in expand_worlds(part)]
        except CuriosityMapperError as exc:
            failures.append({"set": item, "world": item, "error": str(exc)})
            continue
        for spec in names:
            try:
                world = resolve_world(spec)
            except (CuriosityMapperError, OSError) as exc:
                failures.append({"set": item, "world": spec, "error": str(exc)})
                continue
            if starts > len(world.starts):
                failures.append(
                    {
                        "set": item,
                        "world": spec,
                        "error": f"{spec} has {len(world.starts)} starts, asked for {starts}",
                    }
                )
                continue
            sets[item].append(WorldRef(spec, world.name, world_digest(world)))
    if not sets:
        raise ConfigError("--worlds needs at least one world")
    return sets, failures


# -- jobs and their cache ---------------------------------------------------------


def run_job_spec(policy: PolicyRef, world: WorldRef, start: int, run: int, protocol) -> dict:
    """One episode's job: plain data (it crosses to a spawned process)."""
    return {
        "kind": "run",
        "policy": asdict(policy),
        "world": asdict(world),
        "start": start,
        "run": run,
        "protocol": asdict(protocol),
    }


def tour_job_spec(world: WorldRef, start: int) -> dict:
    # its own code and the modules of common/ it computes with
    modules = [importlib.import_module(m) for m in TOUR_MODULES]
    code = "".join(_sha256(Path(inspect.getfile(m))) for m in modules)
    return {"kind": "tour", "world": asdict(world), "start": start, "code": code}


def job_key(job: dict) -> str:
    """Everything a result depends on: the policy's digest (not its path), the
    world's name and map digest, the start, the run and the protocol."""
    ident = {k: v for k, v in job.items() if k != "policy"}
    if "policy" in job:
        ident["policy"] = {"kind": job["policy"]["kind"], "digest": job["policy"]["digest"]}
        if job["policy"]["kind"] == "planner":  # an alias shares its planner's results
            from curiosity_mapper.actors.planners import canonical_name

            ident["policy_name"] = canonical_name(job["policy"]["spec"])
        elif job["policy"]["kind"] == "random":
            ident["policy_name"] = "random"
    ident["world"] = {"name": job["world"]["name"], "digest": job["world"]["digest"]}
    ident["version"] = CACHE_VERSION
    blob = json.dumps(ident, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:24]


def read_cached(path: Path) -> dict | None:
    """A cached result, or None when there is none or it is torn."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def write_cached(path: Path, result: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(result))
    os.replace(tmp, path)


# -- one job -----------------------------------------------------------------------

_ENV: dict = {}  # this process's last env, reused while jobs stay on its world


def _env_for(job: dict):
    """The env for ``job``'s world and the policy's observation (one kept per
    process: jobs come in world order)."""
    from curiosity_mapper.actors.env import EnvConfig, config_for_spec
    from curiosity_mapper.common.spec import EnvironmentSpec
    from curiosity_mapper.wiring import make_env

    p, policy = job["protocol"], job["policy"]
    cfg = EnvConfig(
        world=job["world"]["spec"],
        pose_source=p["poses"],
        completeness_goal=p["goal"],
        explored_stop=p["explored_stop"],
        max_actions=p["max_actions"],
    )
    if policy["kind"] == "file":
        from curiosity_mapper.common.policy import load_policy

        cfg = config_for_spec(cfg, EnvironmentSpec.from_meta(load_policy(policy["spec"])[1]))
    if _ENV.get("cfg") != cfg:
        if "env" in _ENV:
            _ENV.pop("env").close()
        _ENV.update(env=make_env(cfg), cfg=cfg)
    return _ENV["env"]


def _policy_for(job: dict, env):
    """A fresh policy per episode: a random one's draws follow its own run."""
    from curiosity_mapper.evaluate import make_policy

    policy, p = job["policy"], job["protocol"]
    seed = p["seed"] + 1000 * job["start"] + job["run"]
    if policy["kind"] == "planner":
        from curiosity_mapper.actors.planners import make_planner

        return make_planner(policy["spec"], env)
    return make_policy(policy["spec"], env, seed)


def _reads_features(env) -> bool:
    """Whether a policy's observation has optional parts the env computes (their
    time is part of its decision; the stop detector's alone is not)."""
    cfg = env.cfg
    return bool(cfg.frontier_sectors or cfg.frontier_field or cfg.map_crop)


def run_episode_job(job: dict) -> dict:
    from curiosity_mapper.evaluate import run_episode

    if resolve_policy(job["policy"]["spec"]).digest != job["policy"]["digest"]:
        # its result would be cached under the digest of code or weights it did not run
        raise ConfigError(f"{job['policy']['spec']} changed during the comparison: run it again")
    env = _env_for(job)
    policy = _policy_for(job, env)
    trace: list = []
    seed = job["protocol"]["seed"] + 1000 * job["start"] + job["run"]
    episode = run_episode(env, policy, job["start"], seed, trace=trace, end_when_finished=False)
    features = episode["features_ms"] if job["policy"]["kind"] == "file" else 0.0
    if not _reads_features(env):
        features = 0.0
    episode["decision_total_ms"] = round(episode["decision_ms"] + features, 3)
    rows = [[round(d, 3), round(c, 5), a] for d, c, a in trace]
    return {"episode": episode, "trace": rows}


def run_tour_job(job: dict) -> dict:
    from curiosity_mapper import reference_tour
    from curiosity_mapper.common.catalog import resolve_world

    world = resolve_world(job["world"]["spec"])
    pose = world.starts[job["start"]]

    def scalars(d: dict) -> dict:
        return {k: v for k, v in d.items() if isinstance(v, (int, float, str, bool))}

    return {
        "oracle_tour": scalars(reference_tour.oracle_tour(world, pose)),
        "lower_bound": scalars(reference_tour.lower_bound(world, pose)),
    }


def run_job(job: dict) -> dict:
    """One job's result (an error as data: the other jobs go on)."""
    try:
        result = run_episode_job(job) if job["kind"] == "run" else run_tour_job(job)
    except Exception as exc:  # reported with its job; one bad run must not stop the rest
        return {"job": job, "error": f"{type(exc).__name__}: {exc}"}
    return {"job": job, **result}


def _worker_init() -> None:
    """One thread per worker: the pool already uses every core."""
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    if "numba" in sys.modules:
        # A spawned worker of the CLI has imported numba before this runs,
        # with the core count in its config and its thread pool's size. Read
        # the config again, or the first function compiled once the SLAM's
        # kernels have launched the pool (one the cache lacks) finds the
        # variable changed and refuses to run; and use one of the pool's
        # threads.
        sys.modules["numba"].config.reload_config()
    use_one_thread()


# -- the command ---------------------------------------------------------------------


def plan_jobs(policies, sets, starts, runs, protocol, tours: bool) -> list[dict]:
    """Every job, world by world (a worker keeps its env across a world's runs)."""
    jobs, seen = [], set()
    worlds = {w.spec: w for members in sets.values() for w in members}
    for world in worlds.values():
        for policy in policies:
            for k in range(starts):
                for r in range(runs):
                    jobs.append(run_job_spec(policy, world, k, r, protocol))
        if tours:
            jobs += [tour_job_spec(world, k) for k in range(starts)]
    out = []
    for job in jobs:
        key = job_key(job)
        if key not in seen:
            seen.add(key)
            out.append({**job, "key": key})
    return out


def tours_available() -> bool:
    return importlib.util.find_spec("curiosity_mapper.reference_tour") is not None


# The committed results' caches (a checkout's results/compare/*/cache): a job
# whose key is there (the same policy digest, world digest, start, run and
# protocol) is taken from there instead of run again.
SHIPPED_RESULTS = Path(__file__).resolve().parents[1] / "results" / "compare"


def shipped_caches(root: Path = SHIPPED_RESULTS) -> list[Path]:
    return sorted(p for p in root.glob("*/cache") if p.is_dir()) if root.is_dir() else []


def execute(
    jobs: list[dict], cache: Path, workers: int, log, shipped: list[Path] = ()
) -> tuple[dict, int]:
    """Results by job key: cached ones read (from ``cache``, else from a
    ``shipped`` cache, copied into ``cache``), the rest computed (in a spawned
    pool when ``workers`` > 1) and cached as they come; how many were computed."""
    results, todo, reused = {}, [], 0
    shipped = [d for d in shipped if d.resolve() != cache.resolve()]  # not the cache itself
    for job in jobs:
        name = f"{job['key']}.json"
        cached = read_cached(cache / name)
        if cached is None or "error" in cached:
            found = (read_cached(d / name) for d in shipped)
            cached = next((c for c in found if c is not None and "error" not in c), None)
            if cached is not None:
                write_cached(cache / name, cached)
                reused += 1
        if cached is not None and "error" not in cached:
            results[job["key"]] = cached
        else:
            todo.append(job)
    where = f" ({reused} from the committed results)" if reused else ""
    log(f"[compare] {len(jobs)} jobs: {len(results)} cached{where}, {len(todo)} to run")
    computed = _computed(todo, workers)
    for result in _progress(computed, len(todo)) if todo else computed:  # no empty bar
        key = result["job"]["key"]
        results[key] = result
        if "error" not in result:
            write_cached(cache / f"{key}.json", result)
    return results, len(todo)


def _computed(todo: list[dict], workers: int):
    if workers <= 1 or len(todo) <= 1:
        yield from map(run_job, todo)
        return
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(min(workers, len(todo)), initializer=_worker_init) as pool:
        yield from pool.imap_unordered(run_job, todo)


def _progress(results, total: int):
    """``results`` through a progress bar on standard error."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    columns = ("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn())
    with Progress(*columns, TimeRemainingColumn(), console=Console(stderr=True)) as bar:
        task = bar.add_task("compare", total=total)
        for result in results:
            bar.advance(task)
            yield result


def compare(
    policies: list[str],
    worlds: str,
    starts: int = 4,
    runs: int = 1,
    protocol: Protocol | None = None,
    workers: int | None = None,
    reference: str | None = None,
    out: Path = Path("runs/compare"),
    log=print,
    tours: bool = True,
    reuse_shipped: bool = True,
) -> dict:
    """Run what is missing, then report: the summary (the ``--json`` object,
    the files written under ``out`` included); ``failures`` lists the worlds
    that did not load and the runs that failed. ``tours``: also the oracle
    reference tour and the lower bound of every world and start.
    ``reuse_shipped``: take a job's result from the committed results when
    they hold its key (:func:`shipped_caches`)."""
    from curiosity_mapper.compare_report import build_report, summary, write_files

    protocol = protocol or Protocol()
    protocol.check()
    if starts < 1 or runs < 1 or (workers is not None and workers < 1):
        raise ConfigError("--starts, --runs and --workers must be >= 1")
    refs, ref = resolve_policies(policies, reference)
    sets, failures = load_sets(worlds, starts)
    sets = {name: members for name, members in sets.items() if members}
    if not sets:
        raise ConfigError("no world loaded: " + "; ".join(f["error"] for f in failures))
    if tours and not tours_available():
        log("[compare] curiosity_mapper.reference_tour is not installed: no tour columns")
        tours = False
    jobs = plan_jobs(refs, sets, starts, runs, protocol, tours)
    shipped = shipped_caches() if reuse_shipped else []
    results, computed = execute(jobs, out / "cache", workers or os.cpu_count() or 1, log, shipped)
    for job in jobs:
        result = results[job["key"]]
        if "error" in result:
            who = job["policy"]["label"] if job["kind"] == "run" else "reference tour"
            failures.append(
                {
                    "world": job["world"]["spec"],
                    "job": who,
                    "start": job["start"],
                    "error": result["error"],
                }
            )
    report = build_report(refs, ref, sets, jobs, results, protocol, starts, runs, failures)
    report["computed_jobs"] = computed
    files = write_files(report, out)
    return {**summary(report), "files": files}
