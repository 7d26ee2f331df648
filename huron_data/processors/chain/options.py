"""Options of the chaining (anchors, matches, pairs); recorded in the manifest under ``derived.chains``."""

from __future__ import annotations

from dataclasses import dataclass

from huron_data.processors.tags.table import check_source
from huron_data.stage import StageOptions, how

PAIR_FIELDS = ("materialize", "seed")
"""Options that only change ``chain_pairs``: anchors and matches stored with other values are still valid."""


@dataclass(frozen=True)
class ChainOptions(StageOptions):
    """Every tunable of ``huron-data chain``; two runs with equal options give equal tables."""

    nm: int = 18  # N_m: largest offset n_cr, n_gr in frames at ``rate``
    rate: float = 3.0  # frames per second at which offsets are counted
    camera: str = "spherical"  # camera whose frame indices the anchors and pairs refer to
    # which tag detections: "recorded" (the ar_detections topic), "image" (found by `huron-data tags`), "both",
    # or "auto" (the image-found ones of the episodes the tags stage processed, the recorded ones elsewhere)
    detections: str = "auto"
    laps: bool = False  # also match passes of one tag within one episode (laps)
    pass_gap_s: float = 3.0  # detections of one tag further apart than this start a new pass
    min_range_m: float = 0.3  # detections closer than this (camera to tag) are not used
    max_range_m: float = 6.0  # ... nor farther than this
    max_view_angle_deg: float = 70.0  # angle between the tag normal and the direction to the camera
    min_detections: int = 3  # usable detections a pass needs to give an anchor
    # a detection whose implied tag position (odom frame) is farther from the pass median is an outlier
    outlier_position_m: float = 0.30
    outlier_angle_deg: float = 15.0  # ... or whose tag orientation differs more from the pass medoid
    average: bool = True  # anchor on the score-weighted mean of the inliers (odom frame) rather than the best one
    max_tilt_deg: float = 8.0  # matches whose relative pose tilts more are dropped
    max_dz_m: float = 0.20  # ... or whose relative pose has a larger z offset
    frame_tolerance_s: float = 0.0  # nearest frame must lie this close to the wanted time; 0 means 0.5 / rate
    pose_tolerance_s: float = 0.5  # no odometry interpolation across gaps longer than this
    min_ahead_m: float = 0.0  # a pair is kept when the subgoal's x in the current frame exceeds this
    materialize: int = 1  # pairs written per match to derived/chain_pairs.parquet
    seed: int = 0  # seed of the materialized pairs
    workers: int = how(1)  # processes computing the per-episode anchors

    def validate(self) -> None:
        if self.nm < 0:
            self.fail("nm", f"must be >= 0, got {self.nm}")
        if not self.rate > 0:
            self.fail("rate", f"must be > 0 frames/s, got {self.rate}")
        if not self.camera:
            self.fail("camera", "must name a camera (e.g. spherical)")
        check_source(self.detections, self)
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
