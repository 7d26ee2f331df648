"""Options of the chaining (anchors, matches, pairs); recorded in the manifest under ``derived.chains``."""

from __future__ import annotations

from dataclasses import dataclass

from huron_data.options import option, workers_field
from huron_data.processors.tags.table import Detections, detections_field
from huron_data.stage import StageOptions

PAIR_FIELDS = ("materialize", "seed")
"""Options that only change ``chain_pairs``: anchors and matches stored with other values are still valid."""


@dataclass(frozen=True)
class ChainOptions(StageOptions):
    """Every tunable of ``huron-data chain``; two runs with equal options give equal tables."""

    nm: int = option(18, minimum=0, maximum=1000, help="N_m: largest offset n_cr, n_gr in frames.")  # at ``rate``
    rate: float = option(
        3.0,
        minimum=0.0,
        min_open=True,
        help="Frames per second at which offsets are counted (frames are picked by time).",
    )
    camera: str = option("spherical", help="Camera whose frame indices anchors and pairs refer to.")
    detections: Detections = detections_field()
    laps: bool = option(False, help="Also match passes of one tag within one episode (laps).")
    pass_gap_s: float = 3.0  # detections of one tag further apart than this start a new pass
    min_range_m: float = 0.3  # detections closer than this (camera to tag) are not used
    max_range_m: float = option(
        6.0,
        flag="--max-range",
        minimum=0.0,
        min_open=True,
        help="Ignore detections farther than this from the camera, m.",
    )
    max_view_angle_deg: float = 70.0  # angle between the tag normal and the direction to the camera
    min_detections: int = 3  # usable detections a pass needs to give an anchor
    # a detection whose implied tag position (odom frame) is farther from the pass median is an outlier
    outlier_position_m: float = 0.30
    outlier_angle_deg: float = 15.0  # ... or whose tag orientation differs more from the pass medoid
    # anchor on the score-weighted mean of the inliers (odom frame) rather than the best one
    average: bool = option(
        True,
        flag="--no-average",
        help="Anchor on the best detection instead of the mean of the consistent ones.",
    )
    max_tilt_deg: float = option(
        8.0, flag="--max-tilt", minimum=0.0, help="Drop matches whose relative pose tilts more than this, degrees."
    )
    max_dz_m: float = 0.20  # ... or whose relative pose has a larger z offset
    frame_tolerance_s: float = 0.0  # nearest frame must lie this close to the wanted time; 0 means 0.5 / rate
    pose_tolerance_s: float = 0.5  # no odometry interpolation across gaps longer than this
    min_ahead_m: float = 0.0  # a pair is kept when the subgoal's x in the current frame exceeds this
    materialize: int = option(1, minimum=0, help="Pairs written per match to derived/chain_pairs.parquet.")
    seed: int = option(0, help="Seed of the materialized pairs.")
    workers: int = workers_field()  # processes computing the per-episode anchors

    def validate(self) -> None:
        if self.nm < 0:
            self.fail("nm", f"must be >= 0, got {self.nm}")
        if not self.rate > 0:
            self.fail("rate", f"must be > 0 frames/s, got {self.rate}")
        if not self.camera:
            self.fail("camera", "must name a camera (e.g. spherical)")
        if not self.min_range_m >= 0:
            self.fail("min_range_m", f"must be >= 0 m, got {self.min_range_m}")
        if not self.max_range_m > self.min_range_m:
            self.fail("max_range_m", f"must be greater than min_range_m ({self.min_range_m} m), got {self.max_range_m}")
        if self.min_detections < 1:
            self.fail("min_detections", f"must be >= 1, got {self.min_detections}")
        if not self.pass_gap_s > 0:
            self.fail("pass_gap_s", f"must be > 0 s, got {self.pass_gap_s}")
        if self.materialize < 0:
            self.fail("materialize", f"must be >= 0 pairs per match, got {self.materialize}")
        if self.workers < 1:
            self.fail("workers", f"must be >= 1, got {self.workers}")

    @property
    def frame_tolerance_ns(self) -> int:
        tol = self.frame_tolerance_s if self.frame_tolerance_s > 0 else 0.5 / self.rate
        return int(round(tol * 1e9))

    @property
    def pose_tolerance_ns(self) -> int:
        return int(round(self.pose_tolerance_s * 1e9))
