"""What the map crop shows the network: a frontier explorer drives a validation
flat, and at the first moment it passes within 0.45 m of a wall after 30
actions, the env's map (with the crop's square drawn on it) is put beside the
crop itself (rows along the heading, drawn heading up).

    python experiments/crop_picture.py flat:150 results/general/run17/crop_flat150.png
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from curiosity_mapper.actors.env import ApartmentExploreEnv, EnvConfig  # noqa: E402
from curiosity_mapper.actors.frontier import explorer_for  # noqa: E402
from curiosity_mapper.actors.map_sectors import FREE_THRESHOLD  # noqa: E402

K, CELL = 15, 0.1
world, out = sys.argv[1], sys.argv[2]
env = ApartmentExploreEnv(EnvConfig(world=world, map_crop=K, map_crop_cell=CELL))
obs, _ = env.reset(seed=0)
explorer = explorer_for(env)
for step in range(400):
    obs, _, term, trunc, _ = env.step(explorer(obs))
    if (step >= 30 and env.sim.ranges.min() < 0.45) or term or trunc:
        break
crop = obs[env.environment_spec.slices()["map_crop"]].reshape(K, K)
grid, pose = env.frontiers.grid, env._estimate.pose
known = grid.visits > 0
occupied = known & (grid.hits > FREE_THRESHOLD * grid.visits)  # the crop's own rule
picture = np.where(occupied, 0.0, np.where(known, 1.0, 0.6))
fig, (left, right) = plt.subplots(1, 2, figsize=(10, 5), dpi=100)
h, w = picture.shape
ox, oy = grid.origin
res = grid.resolution
left.imshow(
    picture,
    cmap="gray",
    origin="lower",
    vmin=0,
    vmax=1,
    extent=(ox, ox + w * res, oy, oy + h * res),
)
traj = np.array(env.trajectory)
left.plot(traj[:, 0], traj[:, 1], "-", color="tab:blue", lw=1)
half = K * CELL / 2
corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half], [-half, -half]])
c, s = np.cos(pose[2]), np.sin(pose[2])
square = np.c_[
    pose[0] + c * corners[:, 0] - s * corners[:, 1], pose[1] + s * corners[:, 0] + c * corners[:, 1]
]
left.plot(square[:, 0], square[:, 1], "-", color="tab:red", lw=1.5)
left.arrow(pose[0], pose[1], 0.4 * c, 0.4 * s, width=0.03, color="tab:red")
left.set_xlim(pose[0] - 2.5, pose[0] + 2.5)
left.set_ylim(pose[1] - 2.5, pose[1] + 2.5)
left.set_title(f"{world}: the env's map after {env.actions} actions (crop in red)")
# Row i runs along the heading (back to front), column j to the left (right to
# left): drawn with the heading up and the left on the left.
right.imshow(
    crop[:, ::-1], cmap="gray_r", origin="lower", vmin=-1, vmax=1, extent=(half, -half, -half, half)
)
right.plot([0], [0], "o", color="tab:red")
right.arrow(0, 0, 0, 0.3, width=0.02, color="tab:red")
right.set_xlim(half, -half)
right.set_title(
    f"the crop: {K} x {K} squares of {CELL:g} m, heading up\nblack wall, white free, grey unknown"
)
right.set_xlabel("metres to the left")
right.set_ylabel("metres ahead")
fig.tight_layout()
fig.savefig(out)
print(f"{out}: nearest reading {env.sim.ranges.min():.2f} m after {env.actions} actions")
