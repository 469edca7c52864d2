"""The paper's four reward functions (Eq. 9-13), one small class each.

All share the terminal cases: a bonus when the map is complete (zeta >= C) and
a penalty on a crash (a LiDAR reading <= z_min); they differ in the shaping
term paid otherwise. The paper gives no bonus/penalty values; ours are in
:class:`RewardConfig`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from curiosity_mapper.common.config import param
from curiosity_mapper.common.errors import ConfigError


@dataclass
class RewardConfig:
    """Reward values (the paper leaves them open)."""

    completed_bonus: float = param(50.0, "r_map_completed, paid when completeness >= goal")
    crash_penalty: float = param(-10.0, "r_crashed, paid when a reading <= the crash distance")
    alpha: float = param(1.0, "curiosity scale: reward per metre of mean distance to the buffer")
    novelty_k: float = param(1.8, "a position is novel at >= k metres from every buffered one")
    novelty_capacity: int = param(50, "novelty buffer size M; when full a random entry is dropped")
    wall_clearance: float = param(0.5, "no novel positions with a LiDAR reading below this, m")
    gain_scale: float = param(100.0, "oracle: reward per unit of completeness gain (100 = per %)")
    info_scale: float = param(100.0, "infogain: reward per unit of entropy drop / footprint bits")


@dataclass
class RewardContext:
    """What a reward may look at after a step (SLAM view only, no ground truth)."""

    pose: np.ndarray  # estimated (x, y, theta)
    ranges: np.ndarray  # this step's scan
    completeness: float
    previous_completeness: float
    entropy: float
    previous_entropy: float
    map_cells: int  # footprint cells the map should reach (normalises entropy)
    completed: bool
    crashed: bool

    @property
    def completeness_gain(self) -> float:
        """zeta_t - zeta_{t-1}: what the oracle reward pays for."""
        return self.completeness - self.previous_completeness


class NoveltyBuffer:
    """A bounded set of novel positions (Eq. 10): novel = >= k from all kept ones."""

    def __init__(self, capacity: int, k: float, rng: np.random.Generator) -> None:
        if capacity < 1 or k <= 0:
            raise ConfigError(f"novelty buffer needs capacity >= 1 and k > 0, got {capacity}, {k}")
        self.capacity, self.k, self.rng = capacity, k, rng
        self._points = np.zeros((capacity, 2))
        self.size = 0

    @property
    def points(self) -> np.ndarray:
        return self._points[: self.size]

    def clear(self, rng: np.random.Generator | None = None) -> None:
        self.size = 0
        if rng is not None:
            self.rng = rng

    def distances(self, xy: np.ndarray) -> np.ndarray:
        return np.hypot(*(self.points - np.asarray(xy)[:2]).T)

    def mean_distance(self, xy: np.ndarray) -> float:
        return float(self.distances(xy).mean()) if self.size else 0.0

    def is_novel(self, xy: np.ndarray) -> bool:
        return self.size == 0 or float(self.distances(xy).min()) >= self.k

    def accepts(self, xy: np.ndarray, min_range: float, clearance: float) -> bool:
        """Eq. 10's rule: ``xy`` is novel and no reading is closer than
        ``clearance`` (positions near walls are never novel)."""
        return min_range >= clearance and self.is_novel(xy)

    def add(self, xy: np.ndarray) -> None:
        """Insert; when full, a uniformly random old entry makes room."""
        slot = self.size if self.size < self.capacity else int(self.rng.integers(self.capacity))
        self._points[slot] = np.asarray(xy)[:2]
        self.size = min(self.size + 1, self.capacity)


class Reward(abc.ABC):
    """R(s_t): terminal bonus/penalty, else a reward-specific shaping term."""

    name = "base"

    def __init__(self, cfg: RewardConfig) -> None:
        self.cfg = cfg

    def reset(self, ctx: RewardContext, rng: np.random.Generator) -> None:
        """A new episode begins at ``ctx``."""

    def __call__(self, ctx: RewardContext) -> float:
        if ctx.completed:
            return self.cfg.completed_bonus
        if ctx.crashed:
            return self.cfg.crash_penalty
        return self.shaping(ctx)

    @abc.abstractmethod
    def shaping(self, ctx: RewardContext) -> float:
        """The non-terminal term."""


class SparseReward(Reward):
    """Eq. 11: nothing between the terminal cases."""

    name = "sparse"

    def shaping(self, ctx: RewardContext) -> float:
        return 0.0


class OracleReward(Reward):
    """Eq. 12: completeness gain zeta_t - zeta_{t-1}."""

    name = "oracle"

    def shaping(self, ctx: RewardContext) -> float:
        return self.cfg.gain_scale * ctx.completeness_gain


class InfoGainReward(Reward):
    """Eq. 13 as information gain: the drop of map entropy, per footprint bit.

    The paper prints H_t - H_{t-1}; mapping lowers entropy, so that sign would
    punish mapping. We pay the reduction H_{t-1} - H_t, which is what its name
    and its results describe.
    """

    name = "infogain"

    def shaping(self, ctx: RewardContext) -> float:
        gain = (ctx.previous_entropy - ctx.entropy) / max(ctx.map_cells, 1)
        return self.cfg.info_scale * gain


class CuriosityReward(Reward):
    """Eq. 9-10: alpha/M * sum of distances to the novelty buffer, paid when the
    (estimated) position is novel: >= k from every kept position and not close
    to a wall (every reading >= wall_clearance, so only the robot's own sensing
    decides). A novel position then joins the buffer; elsewhere the term is 0.

    Paying it at novel positions only is the paper's text ("anything that is
    easily reachable by the agent becomes quickly uninteresting since no
    further reward can be obtained from it, whilst reaching positions further
    away from the known positions, i.e. at least distant k, is encouraged").
    Paid at every step, Eq. 10 is largest far from where the robot has been and
    stays so while it stands still: our first env1 runs learned exactly that,
    drive 4.5 m into the kitchen corner and circle there for 480 actions.
    The buffer is episodic: it starts with the start position.

    The paper gives no number for "close to the walls". At 0.5 m only 15-21 %
    of env1's 1.1 m wide hallway, bathroom and WC can ever be novel; our run 5
    tried 0.35 m (40-50 %): the greedy route did not change and the agent
    crashed into door jambs twice as often, so the default stays 0.5 m.
    """

    name = "curiosity"

    def __init__(self, cfg: RewardConfig) -> None:
        super().__init__(cfg)
        self.buffer = NoveltyBuffer(cfg.novelty_capacity, cfg.novelty_k, np.random.default_rng(0))

    def reset(self, ctx: RewardContext, rng: np.random.Generator) -> None:
        self.buffer.clear(rng)
        self.buffer.add(ctx.pose)

    def shaping(self, ctx: RewardContext) -> float:
        if not self.buffer.accepts(ctx.pose, float(np.min(ctx.ranges)), self.cfg.wall_clearance):
            return 0.0
        reward = self.cfg.alpha * self.buffer.mean_distance(ctx.pose)  # before it joins
        self.buffer.add(ctx.pose)
        return reward


REWARDS: dict[str, type[Reward]] = {
    cls.name: cls for cls in (CuriosityReward, SparseReward, OracleReward, InfoGainReward)
}


def make_reward(name: str, cfg: RewardConfig | None = None) -> Reward:
    if name not in REWARDS:
        raise ConfigError(f"unknown reward '{name}' (choose from {', '.join(REWARDS)})")
    return REWARDS[name](cfg or RewardConfig())
