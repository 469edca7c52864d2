"""The observation and action spec, defined once (as Acme's ``EnvironmentSpec``).

The env builds it from its config, the actors send it with their weights
query and every transition batch, the learner adopts or checks it, and policy
files and the serving endpoint carry it: a policy can never be fed an
observation laid out differently from the one it was trained on without a
message that says how the two differ.

Observation (the paper's Eq. 8, plus the optional frontier sectors, frontier
field and map crop): ``ranges[beams], pose_estimate[3], previous_action[2],
remaining_map_fraction[1], actions_left_fraction[1], frontier_sectors[F],
frontier_field[G], map_crop[K x K]``
(the crop row by row: rows along the heading, back to front). The spec also
names how the field and the crop are computed where that can differ between
two policies of one layout (``map_crop_cell``, the crop's square in metres;
``frontier_clearance``, how far from walls a block the sectors and the field
search must keep, metres, 0 for none).

Two fields stay in the spec, and in the files it is written to, at their one
value: ``novelty_sectors`` 0 and ``frontier_field_margin`` 1 (the blocks
touching a wall cost more). The options behind them were removed
(``docs/log/removed-options.md``); a file trained with either is refused
with that reason.
Action: two raw outputs, a sigmoid (fraction of v_max) and a tanh (fraction
of w_max).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from curiosity_mapper.common.errors import SpecMismatch

RANGE_SCALE = 3.0  # metres: LiDAR readings enter the networks as r / 3
POSE_SCALE = 10.0  # metres: the pose estimate enters as x / 10, y / 10, theta / pi
ACTION_LOW = (0.0, -1.0)
ACTION_HIGH = (1.0, 1.0)
ACTION_MEANING = ("sigmoid: fraction of v_max", "tanh: fraction of w_max")
_FIXED = (
    ("pose_estimate", 3),
    ("previous_action", 2),
    ("remaining_map_fraction", 1),
    ("actions_left_fraction", 1),
)


@dataclass(frozen=True)
class EnvironmentSpec:
    """What an observation holds and what an action means."""

    beams: int
    novelty_sectors: int = 0  # fixed (module docstring)
    max_range: float = 10.0
    frontier_sectors: int = 0
    frontier_field: int = 0
    frontier_field_margin: int = 1  # fixed (module docstring)
    map_crop: int = 0
    map_crop_cell: float = 0.1
    frontier_clearance: float = 0.0

    def __post_init__(self) -> None:
        if self.novelty_sectors != 0:
            raise SpecMismatch(
                f"this observation has {self.novelty_sectors} novelty sectors, an option this "
                "version no longer has (docs/log/removed-options.md): use a version that had "
                "--novelty-sectors"
            )
        if self.frontier_field_margin != 1:
            raise SpecMismatch(
                f"this observation's frontier field has a {self.frontier_field_margin}-block "
                "wall margin, an option this version no longer has (only 1; "
                "docs/log/removed-options.md): use a version that had --frontier-field-margin"
            )
        if (
            self.beams < 1
            or self.frontier_sectors < 0
            or self.frontier_field < 0
            or self.map_crop < 0
            or not self.map_crop_cell > 0
            or not self.max_range > 0
            or not self.frontier_clearance >= 0
        ):
            raise SpecMismatch(f"not a valid observation spec: {self.to_dict()}")

    @property
    def obs_dim(self) -> int:
        return (
            self.beams
            + sum(size for _, size in _FIXED)
            + self.frontier_sectors
            + self.frontier_field
            + self.map_crop**2
        )

    def layout(self) -> list[dict]:
        """Names of the observation's slices (for people and for serving)."""
        out, start = [{"name": "ranges", "start": 0, "size": self.beams}], self.beams
        optional = (
            ("frontier_sectors", self.frontier_sectors),
            ("frontier_field", self.frontier_field),
            ("map_crop", self.map_crop**2),
        )
        for name, size in (*_FIXED, *optional):
            if size:
                out.append({"name": name, "start": start, "size": size})
            start += size
        return out

    def slices(self) -> dict[str, slice]:
        """Where each named part of the observation lies (the env fills it by these)."""
        return {s["name"]: slice(s["start"], s["start"] + s["size"]) for s in self.layout()}

    def scale(self) -> np.ndarray:
        """Per-entry divisor the networks apply to a raw observation.

        Ranges are divided by 3 m, not by the 10 m maximum: the difference
        that decides a crash (0.2 m vs 0.5 m to a wall) is then 0.1 of input,
        not 0.03. The frontier sectors are already in [0, 1], the frontier
        field and the crop in [-1, 1]."""
        return np.concatenate(
            [
                np.full(self.beams, RANGE_SCALE),
                [POSE_SCALE, POSE_SCALE, np.pi],
                np.ones(4),
                np.ones(self.frontier_sectors + self.frontier_field + self.map_crop**2),
            ]
        ).astype(np.float32)

    def action(self) -> dict:
        return {"low": list(ACTION_LOW), "high": list(ACTION_HIGH), "meaning": list(ACTION_MEANING)}

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> EnvironmentSpec:
        """A spec from a message or a file; a clear error for anything else."""
        try:
            return cls(
                int(data["beams"]),
                int(data.get("novelty_sectors", 0)),
                float(data.get("max_range", 10.0)),
                int(data.get("frontier_sectors", 0)),
                int(data.get("frontier_field", 0)),
                int(data.get("frontier_field_margin", 1)),
                int(data.get("map_crop", 0)),
                float(data.get("map_crop_cell", 0.1)),
                float(data.get("frontier_clearance", 0.0)),
            )
        except SpecMismatch:  # a spec, of an option since removed: that error says so
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise SpecMismatch(f"not an observation spec: {data!r} ({exc})") from exc

    @classmethod
    def from_meta(cls, meta: dict) -> EnvironmentSpec:
        """The spec a policy file or checkpoint was trained with (files written
        before the spec existed name only beams and sectors)."""
        if "spec" in meta:
            return cls.from_dict(meta["spec"])
        sectors = int(meta.get("novelty_sectors", 0))
        beams = int(meta.get("beams", int(meta["obs_dim"]) - 7 - sectors))
        return cls(beams, sectors)

    def describe(self) -> str:
        k = self.map_crop
        crop = f", a {k} x {k} map crop of {self.map_crop_cell:g} m squares" if k else ""
        c = self.frontier_clearance
        clear = f", frontier searches {c:g} m off walls" if c else ""
        return (
            f"{self.obs_dim} values ({self.beams} beams, {self.frontier_sectors} frontier "
            f"sectors, {self.frontier_field} field directions{crop}{clear}, "
            f"range {self.max_range:g} m)"
        )

    def check(self, other: EnvironmentSpec, mine: str, theirs: str) -> None:
        """Raise :class:`SpecMismatch` naming both sides unless ``other`` equals this."""
        if other != self:
            raise SpecMismatch(
                f"{mine} takes observations of {self.describe()}, {theirs} gives "
                f"{other.describe()}: start both with the same --sim.lidar.beams, "
                "--frontier-sectors, --frontier-field, --frontier-clearance, --map-crop, "
                "--map-crop-cell and --sim.lidar.max-range"
            )
