"""An optional collision monitor between a policy and the robot.

As a navigation stack's collision monitor does, it looks at the latest scan
and the commanded velocity and slows the robot so that the motion it is about
to make stays clear of what the LiDAR sees. Here: the unicycle arc of one
control period is predicted for the commanded (v, w) and for smaller forward
speeds, and the fastest one whose sampled poses all keep ``keep`` metres
between the robot's centre and every scan point is sent. Without ``steer``
the turn rate is never changed: a disk can always turn in place. A robot
already closer than ``keep`` may still move where that brings it no closer.

With ``steer``, a command that no speed can keep clear on its own arc is
not simply stopped: the turn rates of :data:`STEER_RATES` are tried, nearest
the commanded one first, at the speeds above, and the first clear one is
sent; with none clear, the robot turns in place away from the nearest scan
point. A path follower whose path passes an obstacle closer than the margin
(a pose estimate a few centimetres off) then curves around it instead of
standing before it, turning back to the path it cannot take.

As a filter on a policy's actions (``evaluate --safety``) it is off in every
figure that measures what a policy learned, and its rows are labelled as
such. The learned explorer's path follower has it, steering, as its own part
(``actors/explorer``).
"""

from __future__ import annotations

import numpy as np

from curiosity_mapper.common.errors import ConfigError
from curiosity_mapper.common.robot import RobotConfig

SPEED_SCALES = (1.0, 0.75, 0.5, 0.25, 0.0)  # tried fastest first; 0 always passes
STEER_RATES = np.linspace(-1.0, 1.0, 9)  # raw turn commands tried when steering


class CollisionMonitor:
    """Caps the forward part of raw policy actions against the latest scan."""

    def __init__(
        self,
        offsets: np.ndarray,
        robot: RobotConfig,
        max_range: float,
        keep: float = 0.3,
        samples: int = 5,
        steer: bool = False,
    ) -> None:
        if not keep > 0 or samples < 1:
            raise ConfigError(
                f"collision monitor needs keep > 0 and samples >= 1, got {keep}, {samples}"
            )
        self.cos, self.sin = np.cos(offsets), np.sin(offsets)
        self.robot, self.max_range, self.keep = robot, max_range, keep
        self.times = robot.control_period * np.arange(1, samples + 1) / samples
        self.steer = steer
        self.interventions = 0

    def reset(self) -> None:
        self.interventions = 0

    def arc(self, v: float, w: float) -> np.ndarray:
        """(samples, 2) centre positions in the robot's frame along the arc."""
        t = self.times
        if abs(w) < 1e-9:
            return np.stack([v * t, np.zeros_like(t)], axis=1)
        return np.stack([v / w * np.sin(w * t), v / w * (1.0 - np.cos(w * t))], axis=1)

    def points(self, ranges: np.ndarray) -> np.ndarray:
        """(2, hits) scan points in the robot's frame (beams with a return)."""
        hit = ranges < self.max_range
        return np.stack([ranges[hit] * self.cos[hit], ranges[hit] * self.sin[hit]])

    @staticmethod
    def clearance(points: np.ndarray, centres: np.ndarray) -> float:
        """Smallest distance from any of ``centres`` to a scan point (inf: none)."""
        if points.shape[1] == 0:
            return float("inf")
        dx = points[0][None, :] - centres[:, 0:1]
        dy = points[1][None, :] - centres[:, 1:2]
        return float(np.sqrt(dx * dx + dy * dy).min())

    def __call__(self, ranges: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The raw action to send: ``action`` with its speed cut where needed."""
        action = np.asarray(action, dtype=np.float32).reshape(2)
        a0 = float(np.clip(action[0], 0.0, 1.0))
        points = self.points(ranges)  # once per action, for every candidate speed
        now = self.clearance(points, np.zeros((1, 2)))
        need = min(self.keep, now)  # already too close: just do not get closer
        fast = self._fastest(points, a0, float(action[1]), need)
        if fast is not None:
            if fast < a0:
                self.interventions += 1
            return np.array([fast, action[1]], dtype=np.float32)
        if self.steer and a0 > 0.0:
            for turn in sorted(STEER_RATES, key=lambda t: (abs(t - action[1]), t)):
                fast = self._fastest(points, a0, float(turn), need)
                if fast is not None and fast > 0.0:
                    self.interventions += 1
                    return np.array([fast, turn], dtype=np.float32)
            # boxed in on every arc: turn in place, away from the nearest point,
            # so that the next command finds a way out
            self.interventions += 1
            return np.array([0.0, -self._side_of_nearest(points)], dtype=np.float32)
        if a0 > 0.0:
            self.interventions += 1
        return np.array([0.0, action[1]], dtype=np.float32)

    @staticmethod
    def _side_of_nearest(points: np.ndarray) -> float:
        """+1 when the nearest scan point is on the left (y > 0), else -1."""
        k = int(np.argmin(np.hypot(points[0], points[1])))
        return 1.0 if points[1][k] > 0 else -1.0

    def _fastest(self, points, a0: float, turn: float, need: float) -> float | None:
        """The largest raw speed of ``a0 x SPEED_SCALES`` (above 0) whose arc
        with raw turn ``turn`` keeps ``need`` from every point; 0.0 when
        ``a0`` is 0, None when every speed above 0 is blocked."""
        if a0 == 0.0:
            return 0.0
        w = float(np.clip(turn, -1.0, 1.0)) * self.robot.w_max
        for scale in SPEED_SCALES[:-1]:
            v = a0 * scale * self.robot.v_max
            if self.clearance(points, self.arc(v, w)) >= need:
                return a0 * scale
        return None
