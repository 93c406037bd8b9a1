"""What a people detector would report of the simulated crowd: positions only (no ids, no velocities), with Gaussian
position noise, missed detections and occasional false positives (the shape of a laser leg detector's or DR-SPAAM's
output, a ``geometry_msgs/PoseArray``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DetectorConfig:
    """The simulated detector's error model."""

    noise_std: float = 0.05
    """Gaussian position noise per axis, m."""
    miss_rate: float = 0.1
    """Probability that a human is not detected in a frame."""
    false_positive_rate: float = 0.0
    """Expected false detections per frame (Poisson), uniform within ``false_positive_range`` m of the robot."""
    false_positive_range: float = 5.0
    """m."""

    def __post_init__(self) -> None:
        if self.noise_std < 0 or self.false_positive_rate < 0 or self.false_positive_range <= 0:
            raise ValueError("noise_std and false_positive_rate must be >= 0 and false_positive_range > 0")
        if not 0.0 <= self.miss_rate < 1.0:
            raise ValueError(f"miss_rate must be in [0, 1), got {self.miss_rate}")


def detect(humans: np.ndarray, robot_xy, cfg: DetectorConfig, rng: np.random.Generator) -> np.ndarray:
    """One frame of detections, (M, 2) world positions in m, in random order: each human kept with probability
    1 - miss_rate and moved by the noise, plus the false positives.

    :param humans: (N, 5) true states [px, py, vx, vy, radius]. :param robot_xy: (2,) the robot's position, m.
    """
    humans = np.asarray(humans, dtype=np.float64).reshape(-1, 5)
    kept = humans[rng.random(len(humans)) >= cfg.miss_rate, 0:2]
    found = kept + rng.normal(0.0, cfg.noise_std, kept.shape)
    n_false = rng.poisson(cfg.false_positive_rate)
    angle = rng.uniform(-np.pi, np.pi, n_false)
    dist = cfg.false_positive_range * np.sqrt(rng.random(n_false))
    false = np.asarray(robot_xy, dtype=np.float64) + np.column_stack([dist * np.cos(angle), dist * np.sin(angle)])
    out = np.vstack([found, false])
    return out[rng.permutation(len(out))]
