"""The shipped explorer with its chooser's settings changed (the follower's
lookahead, the inflation, the smallest frontier), its rule's (``threshold``,
``tour``, ``keep_m``, ``decay``), or another explorer file (``model``), and
info-gain with its own changed, paired against the shipped file per flat and
start.

Validation flats only, known poses (``--poses rbpf`` for the filter), a 0.95
goal; each setting a JSON object, ``planner`` naming a planner instead:

    python experiments/chooser_settings.py --first 100 --flats 100 --starts 2 --jobs 2 \\
        '{}' '{"lookahead": 0.5}' '{"threshold": 0.4}' '{"model": "runs/other/explorer.pt"}' \\
        '{"planner": "info-gain", "lookahead": 0.5}'
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import against_references, geomean_over, probe_arguments, probe_run, report  # noqa: E402

from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.explorer import ROBOT_FIELDS, load_explorer, make_chooser  # noqa: E402
from curiosity_mapper.actors.planners import make_planner  # noqa: E402
from curiosity_mapper.common.process import use_one_thread  # noqa: E402
from curiosity_mapper.wiring import make_env  # noqa: E402

MARK = 0.95
RULE_SETTINGS = ("decay", "threshold", "tour", "keep_m")  # RegionRule's, not the chooser's


def evaluate_one(job):
    flat, start, kind, setting, model, poses = job
    env = make_env(EnvConfig(world=f"flat:{flat}", pose_source=poses, completeness_goal=MARK))
    use_one_thread()  # torch's and numba's: an RBPF update would reset torch's
    key = json.dumps(setting, sort_keys=True)  # before the model and the rule's keys go
    if kind == "explorer":
        setting = dict(setting)
        rule, meta = load_explorer(setting.pop("model", model))  # explorer_policy's chooser
        for name in RULE_SETTINGS:  # the rule's own settings (threshold, tour, ...)
            if name in setting:
                setattr(rule, name, type(getattr(rule, name))(setting.pop(name)))
        chooser = {k: v for k, v in meta["chooser"].items() if k not in ROBOT_FIELDS}
        policy = make_chooser(env, rule, **{**chooser, **setting})
    else:
        policy = make_planner(kind.rstrip("*"), env, **setting)
    row = probe_run(env, policy, MARK, start=start, seed=1000 * start)
    return {
        "flat": f"{flat}#{start}",
        "kind": kind,
        "setting": key,
        **row,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("settings", nargs="+", help="JSON objects: chooser fields (planner: a planner)")
    probe_arguments(p, model="results/policies/explorer.pt")
    p.add_argument("--starts", type=int, default=1)
    p.add_argument("--poses", default="truth", help="truth or rbpf")
    args = p.parse_args()
    kinds = [("nearest", {}), ("info-gain", {})]
    for text in args.settings:
        setting = json.loads(text)
        # a planner with a setting gets its own kind ("info-gain*"), so that
        # the references against_references pairs with stay the frozen runs
        planner = setting.pop("planner", "")
        kinds.append((f"{planner}*" if planner else "explorer", setting))
    jobs = [
        (f, s, kind, setting, args.model, args.poses)
        for kind, setting in kinds
        for f in range(args.first, args.first + args.flats)
        for s in range(args.starts)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(evaluate_one, jobs, chunksize=4))
    shipped = {r["flat"]: r["m"] for r in rows if r["kind"] == "explorer" and r["setting"] == "{}"}
    out = []
    for kind, setting in kinds[1:]:
        key = json.dumps(setting, sort_keys=True)
        runs = [r for r in rows if (r["kind"], r["setting"]) == (kind, key)]
        line = {"kind": kind, "setting": setting, **against_references(runs, rows)}
        if shipped and (kind, key) != ("explorer", "{}"):
            line["vs_shipped"] = geomean_over(runs, shipped)
        out.append(line)
    report(out, rows, args.json)


if __name__ == "__main__":
    main()
