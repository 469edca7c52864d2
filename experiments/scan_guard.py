"""Would a follower that heeds the scan remove the planners' crashes under
the RBPF, and at what path?

The planners (and the learned chooser on top of them) follow paths planned
on the SLAM map; a pose estimate a few centimetres off puts the robot's
true disc against a wall, and the crash rule (a reading <= 0.2 m) ends the
run: nearest crashed in 8 and info-gain in 13 of 200 test-flat runs. The
guard: when a beam within ``--cone`` degrees of straight ahead reads less
than ``--margin`` metres, the forward speed is 0 (turning in place is safe
for a disc). Validation flats only, RBPF poses, the comparison's 0.99 goal:

    python experiments/scan_guard.py --flats 16 --starts 2 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from episodes import run_row, summary  # noqa: E402

# noqa: E402
from curiosity_mapper.actors.env import EnvConfig  # noqa: E402
from curiosity_mapper.actors.planners import make_planner  # noqa: E402
from curiosity_mapper.common.raycast import beam_offsets  # noqa: E402
from curiosity_mapper.wiring import make_env

MARK = 0.95


class Guarded:
    """``policy`` with no forward motion while the scan ahead is closer than ``margin``."""

    def __init__(self, policy, beams: int, margin: float, cone_deg: float) -> None:
        self.policy, self.beams, self.margin = policy, beams, margin
        offsets = np.angle(np.exp(1j * beam_offsets(beams)))  # -pi..pi, 0 = ahead
        self.ahead = np.abs(offsets) <= np.radians(cone_deg)
        self.stops = 0

    @property
    def finished(self) -> bool:
        return self.policy.finished

    def reset(self) -> None:
        self.policy.reset()
        self.stops = 0

    def __call__(self, obs):
        action = np.array(self.policy(obs), dtype=np.float32)
        if action[0] > 0 and float(obs[: self.beams][self.ahead].min()) < self.margin:
            action[0] = 0.0
            self.stops += 1
        return action


def run(job) -> dict:
    name, world, start, guard, margin, cone = job
    env = make_env(EnvConfig(world=world, pose_source="rbpf", completeness_goal=0.99))
    policy = make_planner(name, env)
    if guard:
        policy = Guarded(policy, env.cfg.sim.lidar.beams, margin, cone)
    return {
        "planner": name,
        "guard": guard,
        "world": world,
        **run_row(env, policy, start, MARK),
        "stops": getattr(policy, "stops", 0),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--planner", default="info-gain")
    p.add_argument("--flats", type=int, default=16)
    p.add_argument("--starts", type=int, default=2)
    p.add_argument("--margin", type=float, default=0.3, help="m, from the robot's centre")
    p.add_argument("--cone", type=float, default=60.0, help="degrees each side of ahead")
    p.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    worlds = [f"flat:{100 + i}" for i in range(args.flats)]
    jobs = [
        (args.planner, w, k, g, args.margin, args.cone)
        for g in (False, True)
        for w in worlds
        for k in range(args.starts)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run, jobs))
    out = {"planner": args.planner, "margin": args.margin, "cone": args.cone}
    for g in (False, True):
        mine = [r for r in rows if r["guard"] == g]
        out["guarded" if g else "plain"] = summary(mine)
        print(("guarded" if g else "plain"), out["guarded" if g else "plain"], file=sys.stderr)
    print(json.dumps({**out, "runs": rows}))


if __name__ == "__main__":
    main()
