"""What a stalled run has left to reach: a policy drives a validation flat as
``experiments/path_budget.py`` traces it (known poses, evaluate's rules, start 0),
and its map at the end is drawn with the frontier blocks the env's field
reads (0.2 m blocks, the observation's and the stop's), the frontier cells
of the explorer's groups (0.05 m cells, 0.5 m and longer; green where its
planner reaches them, red where it does not) and the robot's route.

    python experiments/left_picture.py results/policies/curiosity_general.pt \
        flat:111 results/general/run19/left_flat111.png
"""

from __future__ import annotations

import sys
from dataclasses import replace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from curiosity_mapper.actors.env import ApartmentExploreEnv  # noqa: E402
from curiosity_mapper.actors.frontier import explorer_for, frontier_cells, label_frontiers  # noqa: E402
from curiosity_mapper.actors.map_sectors import BLOCK, FREE_THRESHOLD, block_masks  # noqa: E402
from curiosity_mapper.evaluate import eval_config_for, make_policy  # noqa: E402

policy_file, world, out = sys.argv[1:4]
cfg, _ = eval_config_for(policy_file)
env = ApartmentExploreEnv(replace(cfg, pose_source="truth", explored_stop=10**9), world=world)
policy = make_policy(policy_file, env, 0)
obs, info = env.reset(seed=0, options={"start": 0})
policy.reset()
done = False
while not done:
    obs, _, term, trunc, info = env.step(policy(obs))
    done = term or trunc
grid, pose = env.pose_source.map(), env.sim.pose
explorer = explorer_for(env)
reachable, _ = explorer.frontiers(grid, pose)
known = grid.visits > 0
occ = np.where(known, grid.hits / np.maximum(grid.visits, 1), 0.0)
free = known & (occ <= explorer.cfg.free_threshold)
labels, count = label_frontiers(frontier_cells(free, known))
res = grid.resolution
ox, oy = grid.origin
goals = {f.centroid for f in reachable}
fig, ax = plt.subplots(figsize=(7, 7.6), dpi=100)
picture = np.where(known & (occ > FREE_THRESHOLD), 0.0, np.where(known, 1.0, 0.6))
h, w = picture.shape
ax.imshow(
    picture,
    cmap="gray",
    origin="lower",
    vmin=0,
    vmax=1,
    extent=(ox, ox + w * res, oy, oy + h * res),
)
_, blocks, _ = block_masks(env.frontiers.grid)  # the field reads its own map
by, bx = np.nonzero(blocks)
ax.plot(
    ox + (bx + 0.5) * res * BLOCK,
    oy + (by + 0.5) * res * BLOCK,
    "s",
    ms=5,
    mfc="none",
    color="tab:orange",
    label="field's frontier blocks",
)
for k in range(count):
    ys, xs = np.nonzero(labels == k)
    if len(ys) * res < explorer.cfg.min_frontier_size:
        continue
    centroid = (ox + (xs.mean() + 0.5) * res, oy + (ys.mean() + 0.5) * res)
    ok = any(np.hypot(centroid[0] - g[0], centroid[1] - g[1]) < 1e-6 for g in goals)
    ax.plot(
        ox + (xs + 0.5) * res,
        oy + (ys + 0.5) * res,
        ".",
        ms=2,
        color="tab:green" if ok else "tab:red",
    )
ax.plot([], [], ".", color="tab:green", label="explorer: frontier it reaches")
ax.plot([], [], ".", color="tab:red", label="explorer: frontier it cannot reach")
traj = np.array(env.trajectory)
ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:blue", lw=0.8, alpha=0.7, label="route")
ax.plot(*pose[:2], "o", color="tab:blue")
ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=2, fontsize=8)
field = "a frontier" if np.isfinite(env.frontiers.cost) else "none"
ax.set_title(
    f"{world}: {env.actions} actions, {100 * env.map_completeness():.1f} %; "
    f"field reaches {field}, explorer {len(reachable)}",
    fontsize=10,
)
fig.tight_layout()
fig.savefig(out)
print(
    f"{out}: {env.actions} actions, completeness {env.map_completeness():.3f}, "
    f"field cost {env.frontiers.cost:.2f} m, explorer reaches {len(reachable)} of its groups"
)
