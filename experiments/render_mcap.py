"""Render one frame of a recorded episode (an MCAP file of actors/recording.py)
as a PNG, reading it with the mcap library: the picture Foxglove's 3D panel
would show at that time (map, true path, scan, particles, novelty).

    python experiments/render_mcap.py runs/evaluate/rec/frontier_env2_0001.mcap docs/recording.png
"""

from __future__ import annotations

import json
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mcap.decoder import DecoderFactory as McapDecoderFactory  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402


class JsonDecoder(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return (lambda data: json.loads(data)) if message_encoding == "json" else None


def _yaw(q) -> float:
    return 2 * math.atan2(q.z, q.w)


def render(path: str, out: str, at: float | None = None) -> None:
    latest, path_xy = {}, []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonDecoder()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            if at is not None and message.log_time > at * 1e9:
                break
            latest[channel.topic] = decoded
            if channel.topic == "/ground_truth":
                path_xy.append((decoded.pose.position.x, decoded.pose.position.y))
    grid = latest["/map"]
    w = grid.column_count
    cells = np.frombuffer(grid.data, dtype=np.int8).reshape(-1, w).astype(float)
    shown = np.where(cells < 0, 0.5, 1.0 - cells / 100.0)
    ox, oy, res = grid.pose.position.x, grid.pose.position.y, grid.cell_size.x
    fig, ax = plt.subplots(figsize=(7, 7))
    extent = (ox, ox + w * res, oy, oy + cells.shape[0] * res)
    ax.imshow(shown, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent)
    xy = np.array(path_xy)
    ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1.5, label="/ground_truth path")
    mo, ob = latest["/tf"].transforms
    th0 = _yaw(mo.rotation)
    bx = mo.translation.x + math.cos(th0) * ob.translation.x - math.sin(th0) * ob.translation.y
    by = mo.translation.y + math.sin(th0) * ob.translation.x + math.cos(th0) * ob.translation.y
    bth = th0 + _yaw(ob.rotation)
    scan = latest["/scan"]
    n = len(scan.ranges)
    angles = bth + np.linspace(scan.start_angle, scan.end_angle, n)
    r = np.asarray(scan.ranges)
    ax.scatter(bx + r * np.cos(angles), by + r * np.sin(angles), s=6, c="tab:red", label="/scan")
    if "/particles" in latest:
        p = np.array([(q.position.x, q.position.y) for q in latest["/particles"].poses])
        ax.scatter(p[:, 0], p[:, 1], s=4, c="tab:green", label="/particles")
    if "/novelty" in latest:
        s = latest["/novelty"].entities[0].spheres
        ax.scatter([q.pose.position.x for q in s], [q.pose.position.y for q in s], marker="o",
                   s=40, facecolors="none", edgecolors="orange", label="/novelty")  # fmt: skip
    step = latest.get("/step", {})
    t = latest["/scan"].timestamp.ToNanoseconds() / 1e9
    ax.set_title(
        f"{path.rsplit('/', 1)[-1]} at t = {t:.1f} s (simulated): "
        f"completeness {100 * step.get('completeness', 0):.1f} %"
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("x, m (frame map)")
    ax.set_ylabel("y, m")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    render(sys.argv[1], sys.argv[2], float(sys.argv[3]) if len(sys.argv) > 3 else None)
