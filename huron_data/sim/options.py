"""The options of the two simulation stages, declared once (:mod:`huron_data.options`): ``simulate`` (the social
force dataset, :func:`huron_data.sim.simulate.run_simulate`) and ``synth`` (the synthetic HuRoN world,
:func:`huron_data.sim.synth.run_synth`).

This module imports numpy and nothing heavier, so the command line builds ``--help`` from it without loading the
renderer, Parquet or the bag writers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, NoReturn

import numpy as np

from huron_data.options import Choice, option, workers_field
from huron_data.processors.tags.families import TagFamilyError, family_name
from huron_data.sim.social_force import SocialForceParams
from huron_data.sim.world import DEFAULT_TAG_FAMILY
from huron_data.stage import StageOptions, how

MAX_STEPS = int(np.iinfo(np.int16).max)  # the table's step column is int16
MAX_SCENARIOS = int(np.iinfo(np.int32).max)  # and its scenario column int32


@dataclass(frozen=True)
class SimulateOptions(StageOptions):
    """Everything that determines a generated dataset (with the seed, it is reproducible).

    ``batch_size`` only says how many scenarios are simulated at once (one task each on the executor) and
    ``workers`` how many of those run at once: the output is the same for any value.
    """

    n_scenarios: int = option(10000, flag="--scenarios", minimum=1, maximum=MAX_SCENARIOS, help="Number of scenarios.")
    steps: int = option(80, minimum=1, maximum=MAX_STEPS, help="Time steps per scenario.")
    dt: float = option(
        1.0 / 3.0, minimum=0.0, min_open=True, default_help="0.3333", help="Step length in seconds (below 2 * tau)."
    )
    seed: int = option(0, help="Seed of the numpy Generator.")
    robot_speed: float = option(0.3, minimum=0.0, min_open=True, help="Robot nominal speed, m/s.")
    ped_speed: float = option(0.8, minimum=0.0, min_open=True, help="Pedestrian nominal speed, m/s.")
    robot_radius_circle: float = option(
        2.0, flag="--robot-radius", minimum=0.0, min_open=True, help="Radius of the robot's circle, m."
    )
    ped_radius_circle: float = option(
        5.3, flag="--ped-radius", minimum=0.0, min_open=True, help="Radius of the pedestrian's circle, m."
    )
    shorten_range: tuple[float, float] = option(
        (0.3, 1.0), help="Robot goal moved to start + f * (goal - start), f ~ U(LOW, HIGH)."
    )
    shorten_fraction: float = option(
        1.0, minimum=0.0, maximum=1.0, help="Share of scenarios whose robot goal is shortened."
    )
    force: SocialForceParams = field(default_factory=SocialForceParams)
    batch_size: int = how(2000, minimum=1, help="Scenarios simulated at once.")
    workers: int = workers_field()

    def validate(self) -> None:
        if isinstance(self.shorten_range, list):
            object.__setattr__(self, "shorten_range", tuple(self.shorten_range))
        for name in ("n_scenarios", "steps", "batch_size", "workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                self.fail(name, f"must be a positive integer, got {value!r}")
        if self.steps > MAX_STEPS:
            self.fail("steps", f"must be at most {MAX_STEPS} (stored as int16), got {self.steps}")
        if self.n_scenarios > MAX_SCENARIOS:
            self.fail("n_scenarios", f"must fit int32, got {self.n_scenarios}")
        for name in ("dt", "robot_speed", "ped_speed", "robot_radius_circle", "ped_radius_circle"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                self.fail(name, f"must be a positive number, got {value!r}")
        if len(self.shorten_range) != 2 or not (0.0 <= self.shorten_range[0] <= self.shorten_range[1] <= 1.0):
            self.fail("shorten_range", f"must satisfy 0 <= low <= high <= 1, got {self.shorten_range!r}")
        if not 0.0 <= self.shorten_fraction <= 1.0:
            self.fail("shorten_fraction", f"must lie in [0, 1], got {self.shorten_fraction!r}")
        if not isinstance(self.force, SocialForceParams):
            self.fail("force", f"must be a SocialForceParams, got {type(self.force).__name__}")
        self.force.check()
        if self.dt >= 2.0 * self.force.tau:
            self.fail(
                "dt", f"must be below 2 * tau = {2 * self.force.tau} s, or the relaxation term diverges; got {self.dt}"
            )

    def to_dict(self) -> dict[str, Any]:
        """The fields the sidecar records: every one but ``workers`` (``batch_size`` included)."""
        out = asdict(self)
        del out["workers"]
        out["shorten_range"] = list(self.shorten_range)
        return out


class BagFormat(Choice):
    """How ``synth`` writes a recording: a ROS 1 ``.bag``, or a rosbag2 directory with mcap storage."""

    ROS1 = "ros1"
    ROS2_MCAP = "ros2-mcap"


class SphericalModel(Choice):
    """What the synthetic spherical camera records: the RICOH THETA S raw dual-fisheye image, or a stitched
    equirectangular panorama."""

    DUAL_FISHEYE = "dual_fisheye"
    EQUIRECTANGULAR = "equirectangular"


@dataclass(frozen=True)
class SynthOptions(StageOptions):
    """What ``huron-data synth`` writes: ``episodes`` recordings of ``minutes`` each, bag format ``fmt``."""

    episodes: int = option(2, minimum=1, maximum=10_000, help="Number of episodes (days) over the same route.")
    minutes: float = option(1.0, minimum=0.05, maximum=600.0, help="Recorded minutes per episode.")
    seed: int = option(0, help="Seed; episode i uses SeedSequence([seed, i]).")
    fmt: BagFormat = option(
        BagFormat.ROS1,
        flag="--format",
        help="ros1: OUT/episode_XXX.bag; ros2-mcap: OUT/episode_XXX/ (rosbag2, mcap storage).",
    )
    spherical_model: SphericalModel = option(
        SphericalModel.DUAL_FISHEYE,
        help="What the spherical camera records: dual_fisheye = the RICOH THETA S raw image (1280x640, two lens "
        "circles, the robot's body in the back lens; the huron profile's model); equirectangular = a stitched "
        "960x480 panorama (convert it with --camera-model spherical=equirectangular).",
    )
    tag_family: str = option(
        DEFAULT_TAG_FAMILY,
        metavar="NAME",
        help="Family of the 12 fiducial tags on the walls (ids 0..11), as the cameras see them: e.g. "
        "apriltag_36h11, apriltag_25h9, aruco_4x4_50, aruco_5x5_1000, aruco_original (any cv2.aruco dictionary; "
        "see docs/SYNTH.md).",
    )
    workers: int = workers_field()

    def validate(self) -> None:
        object.__setattr__(self, "tag_family", canonical_tag_family(self.tag_family, self.fail))
        if not is_int(self.episodes) or self.episodes < 1:
            self.fail("episodes", f"must be a whole number of at least 1, got {self.episodes!r}")
        if isinstance(self.minutes, bool) or not isinstance(self.minutes, (int, float)) or not self.minutes > 0:
            self.fail("minutes", f"must be a positive number, got {self.minutes!r}")
        if not is_int(self.seed):
            self.fail("seed", f"must be a whole number, got {self.seed!r}")
        if not is_int(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, got {self.workers!r}")


def is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def canonical_tag_family(name: Any, fail: Callable[[str, str], NoReturn]) -> str:
    """The canonical name of tag family ``name`` (``tag36h11`` is ``apriltag_36h11``), else ``fail`` names it."""
    if not isinstance(name, str):
        fail("tag_family", f"must be a tag family name such as {DEFAULT_TAG_FAMILY}, got {name!r}")
    try:
        return family_name(name)
    except TagFamilyError as err:
        fail("tag_family", str(err))


__all__ = [
    "MAX_SCENARIOS",
    "MAX_STEPS",
    "BagFormat",
    "SimulateOptions",
    "SphericalModel",
    "SynthOptions",
    "canonical_tag_family",
    "is_int",
]
