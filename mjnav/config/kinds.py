"""The component kinds: one registry that the configuration's choices, `mjnav.build` and the
command line's help all come from.

A kind is a `StrEnum` member, so it compares equal to its string (``PlantKind.MUJOCO ==
"mujoco"``) and a configuration keeps plain strings. Adding a plant, planner, tracker or
sensing source is a member here, a line of help, and its constructor in `mjnav.build`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class PlantKind(StrEnum):
    KINEMATIC = "kinematic"
    MUJOCO = "mujoco"
    SERIAL = "serial"


class PlannerKind(StrEnum):
    ASTAR = "astar"
    RFNN = "rfnn"
    OPTI = "opti"


class TrackerKind(StrEnum):
    PID = "pid"
    NMPC = "nmpc"


class SensingKind(StrEnum):
    TRUTH = "truth"
    LIDAR = "lidar"


class DisturbanceModel(StrEnum):
    NONE = "none"
    D1 = "d1"
    D2 = "d2"
    CUSTOM = "custom"


@dataclass(frozen=True)
class Part:
    """One swappable part of the navigator: its configuration key, kinds and their help."""

    name: str  # "plant"; also the command line's flag (--plant)
    key: str  # "plant.kind"
    kinds: type[StrEnum]
    help: dict[str, str]  # one line per kind

    @property
    def choices(self) -> tuple[str, ...]:
        return tuple(str(k) for k in self.kinds)

    def describe(self) -> str:
        """``a | b | c`` with what each is: the command line's help."""
        return "; ".join(f"{k}: {self.help[k]}" for k in self.choices)


PARTS: dict[str, Part] = {
    p.name: p
    for p in (
        Part(
            "plant",
            "plant.kind",
            PlantKind,
            {
                PlantKind.KINEMATIC: "the kinematic unicycle of eq. 52",
                PlantKind.MUJOCO: "the MuJoCo vehicle with wheel dynamics",
                PlantKind.SERIAL: "the vehicle over a 50 Hz serial link (--port; without it "
                "an emulator on a pty)",
            },
        ),
        Part(
            "planner",
            "planner.kind",
            PlannerKind,
            {
                PlannerKind.ASTAR: "grid A* (the paper's baseline)",
                PlannerKind.RFNN: "the paper's RFNN over a moving horizon",
                PlannerKind.OPTI: "one nonlinear program over the whole path",
            },
        ),
        Part(
            "tracker",
            "tracker.kind",
            TrackerKind,
            {
                TrackerKind.PID: "PID (the paper's baseline)",
                TrackerKind.NMPC: "tube NMPC with iterative learning (the paper's)",
            },
        ),
        Part(
            "sensing",
            "sensing.kind",
            SensingKind,
            {
                SensingKind.TRUTH: "the world as it is",
                SensingKind.LIDAR: "LIDAR + particle filter (MuJoCo or serial plant)",
            },
        ),
        Part(
            "disturbance",
            "disturbance.model",
            DisturbanceModel,
            {
                DisturbanceModel.NONE: "none",
                DisturbanceModel.D1: "mean 0, variance 0.03",
                DisturbanceModel.D2: "mean 0.1, variance 0.03",
                DisturbanceModel.CUSTOM: "[disturbance] mean and variance",
            },
        ),
    )
}


def choices(part: str) -> tuple[str, ...]:
    """The allowed values of a part's kind, in the registry's order."""
    return PARTS[part].choices
