"""What the planner experiments share: the episode loop (reset, act until
the env ends the run, note the path at which completeness first reached a
mark), a run's row, a summary of rows and a paired path ratio."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np


def drive(
    env,
    policy,
    start: int = 0,
    seed: int = 0,
    mark: float = 0.95,
    until_finished=True,
    each_step=None,
):
    """One run of ``policy`` on ``env`` from ``start``: the last info and the
    true path (m) when completeness first reached ``mark`` (None: never).
    ``until_finished``: a policy's own ``finished`` also ends the run (else it
    stands still until the env's stopping rule does). ``each_step(env)`` is
    called after the reset and after every action."""
    obs, info = env.reset(seed=seed, options={"start": start})
    policy.reset()
    if each_step is not None:
        each_step(env)
    done, to_mark = False, None
    while not done:
        action = policy(obs)
        if until_finished and policy.finished:
            break
        obs, _, terminated, truncated, info = env.step(action)
        if each_step is not None:
            each_step(env)
        done = terminated or truncated
        if to_mark is None and info["completeness"] >= mark:
            to_mark = float(info["trajectory_length"])
    return info, to_mark


def run_row(env, policy, start: int, mark: float = 0.95) -> dict:
    """One run from ``start`` (seed ``1000 x start``) to the env's own end, as
    a row: crashed, final completeness, path to ``mark`` (the whole path when
    it was never reached), whether it was, and the actions. Closes ``env``."""
    info, to_mark = drive(env, policy, start, 1000 * start, mark, until_finished=False)
    env.close()
    length = float(info["trajectory_length"])
    return {
        "start": start,
        "crashed": bool(info["crashed"]),
        "completeness": round(float(env.map_completeness()), 4),
        "to_95_m": round(to_mark if to_mark is not None else length, 3),
        "reached_95": to_mark is not None,
        "actions": int(info["actions"]),
    }


def summary(rows: list[dict]) -> dict:
    """Runs, crashes, runs reaching the mark, mean completeness, total path to it."""
    return {
        "runs": len(rows),
        "crashes": sum(r["crashed"] for r in rows),
        "reached_95": sum(r["reached_95"] for r in rows),
        "completeness_mean": round(float(np.mean([r["completeness"] for r in rows])), 4),
        "to_95_total_m": round(sum(r["to_95_m"] for r in rows), 1),
    }


def paired_geomean(values, reference) -> dict:
    """The geometric mean of ``values / reference`` (paired) with a 95 %
    percentile bootstrap of the mean log ratio (2,000 resamples, seed 0):
    the product's :func:`~curiosity_mapper.explorer_train.paired`, under the
    keys these scripts have always printed."""
    from curiosity_mapper.explorer_train import paired

    out = paired(values, reference)
    return {"ratio_geomean": out["ratio"], "ci95": out["ci95"]}


def against_references(runs: list[dict], rows: list[dict]) -> dict:
    """One setting's ``runs`` (``flat``, ``m``, ``actions``, ``reached``,
    ``crashed``, ``s``) paired by flat against the ``nearest`` and
    ``info-gain`` runs among ``rows``, with their totals: what
    ``region_predictor.py`` and ``open_tour.py`` print per setting."""
    ref = {
        kind: {r["flat"]: r["m"] for r in rows if r["kind"] == kind}
        for kind in ("nearest", "info-gain")
    }
    mine = [r["m"] for r in runs]
    return {
        "vs_nearest": paired_geomean(mine, [ref["nearest"][r["flat"]] for r in runs]),
        "vs_info_gain": paired_geomean(mine, [ref["info-gain"][r["flat"]] for r in runs]),
        "total_m": round(sum(mine), 1),
        "actions": sum(r["actions"] for r in runs),
        "reached": sum(r["reached"] for r in runs),
        "crashes": sum(r["crashed"] for r in runs),
        "mean_s": round(float(np.mean([r["s"] for r in runs])), 2),
    }


def probe_row(info: dict, seconds: float, mark: float = 0.95) -> dict:
    """A probe's row of one run that the ``mark`` goal ended (the fields
    :func:`against_references` reads): its path (m), actions, whether it
    reached the mark, whether it crashed, and its seconds."""
    return {
        "m": round(float(info["trajectory_length"]), 3),
        "actions": int(info["actions"]),
        "reached": bool(info["completeness"] >= mark),
        "crashed": bool(info["crashed"]),
        "s": round(seconds, 2),
    }


def geomean_over(runs: list[dict], reference: dict) -> float:
    """The geometric mean of each run's path over ``reference``'s on its
    flat (``{flat: m}``): a setting against the shipped one."""
    return round(float(np.exp(np.mean(np.log([r["m"] / reference[r["flat"]] for r in runs])))), 4)


def probe_run(env, policy, mark: float = 0.95, **drive_args) -> dict:
    """One probe run: ``policy`` driven on ``env`` until the ``mark`` goal
    ends it (:func:`drive`, ``drive_args`` such as ``start`` and ``seed``),
    ``env`` closed, its :func:`probe_row`."""
    t0 = time.time()
    info, _ = drive(env, policy, mark=mark, **drive_args)
    env.close()
    return probe_row(info, time.time() - t0, mark)


def report(lines: list[dict], rows: list[dict], json_path: str = "") -> None:
    """Print each setting's line; with ``json_path``, write the lines and the
    runs there (``{"summary": ..., "runs": ...}``)."""
    for line in lines:
        print(json.dumps(line), flush=True)
    if json_path:
        Path(json_path).write_text(json.dumps({"summary": lines, "runs": rows}, indent=1))


def probe_arguments(
    parser, first: int = 100, flats: int = 100, jobs: int = 1, model: str | None = None
) -> None:
    """The flags every validation probe takes: its flats (``--first``,
    ``--flats``), its processes (``--jobs``), where the runs go (``--json``)
    and, with ``model`` given, the explorer file it drives (its default)."""
    parser.add_argument("--first", type=int, default=first, help="the first validation seed")
    parser.add_argument("--flats", type=int, default=flats)
    if model is not None:
        parser.add_argument("--model", default=model, help="an explorer file")
    parser.add_argument("--jobs", type=int, default=jobs)
    parser.add_argument("--json", default="", help="also write the runs here")
