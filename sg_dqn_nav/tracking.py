"""People from detections: a multi-target tracker that turns frames of detected positions (no ids, no velocities;
``crowd_sim_node.detections``, a ``geometry_msgs/PoseArray`` on a robot) into the crowd a policy needs, (N, 5)
[px, py, vx, vy, radius] with an id per human.

Each track is a constant-velocity Kalman filter (state [px, py, vx, vy]; white-acceleration process noise);
detections are assigned to the predicted tracks nearest first within a gate; an unassigned detection starts a
tentative track, confirmed after ``confirm_hits`` hits; a track dies after ``max_misses`` frames in a row without a
detection (it coasts on its prediction until then). All positions in one world frame (the odometry's): bringing a
sensor's detections there is the caller's business.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrackerConfig:
    """The tracker's settings."""

    gate: float = 1.0
    """Largest distance between a track's predicted position and the detection it takes, m."""
    confirm_hits: int = 2
    """Detections before a track is reported (false positives rarely repeat)."""
    max_misses: int = 3
    """Frames in a row without a detection after which a track is dropped."""
    radius: float = 0.3
    """Radius given to every tracked human, m (a detector reports none)."""
    position_noise: float = 0.05
    """Measurement noise (std per axis), m."""
    acceleration_noise: float = 1.0
    """Process noise: white acceleration std, m/s^2 (people change course; lower smooths the velocity estimates:
    on two constant-velocity walkers with 0.05 m noise, 0.5 / 1.0 / 2.0 give 0.07 / 0.13 / 0.20 m/s velocity error)."""
    initial_speed_std: float = 1.0
    """Velocity uncertainty of a new track, m/s."""

    def __post_init__(self) -> None:
        if self.gate <= 0 or self.radius <= 0 or self.position_noise <= 0 or self.acceleration_noise < 0:
            raise ValueError("gate, radius and position_noise must be > 0 and acceleration_noise >= 0")
        if self.confirm_hits < 1 or self.max_misses < 0:
            raise ValueError("confirm_hits must be >= 1 and max_misses >= 0")


class PeopleTracker:
    """Tracks people across frames of detections; :meth:`update` once per frame."""

    def __init__(self, cfg: TrackerConfig | None = None) -> None:
        self.cfg = cfg or TrackerConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every track (a new episode, a new goal in another place)."""
        self.x = np.zeros((0, 4))
        self.P = np.zeros((0, 4, 4))
        self.ids = np.zeros(0, dtype=np.int64)
        self.hits = np.zeros(0, dtype=np.int64)
        self.misses = np.zeros(0, dtype=np.int64)
        self._next_id = 0

    def update(self, detections: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """One frame: predict every track ``dt`` s ahead, assign the detections (M, 2) m, start and drop tracks.

        :return: the confirmed tracks' humans (K, 5) [px, py, vx, vy, radius] and their ids (K,)."""
        z = np.asarray(detections, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(z).all():
            raise ValueError("detections contain NaN or inf")
        if dt < 0:
            raise ValueError(f"dt must be >= 0 s, got {dt}")
        self._predict(dt)
        taken = self._assign(z)
        unassigned = np.setdiff1d(np.arange(len(z)), taken[taken >= 0])
        self.misses = np.where(taken >= 0, 0, self.misses + 1)
        self.hits = self.hits + (taken >= 0)
        self._correct(taken, z)
        keep = self.misses <= self.cfg.max_misses
        self.x, self.P, self.ids, self.hits, self.misses = (a[keep] for a in (self.x, self.P, self.ids, self.hits,
                                                                               self.misses))
        self._start(z[unassigned])
        return self.humans()

    def humans(self) -> tuple[np.ndarray, np.ndarray]:
        """The confirmed tracks now: (K, 5) and their ids (K,)."""
        confirmed = self.hits >= self.cfg.confirm_hits
        humans = np.column_stack([self.x[confirmed], np.full(int(confirmed.sum()), self.cfg.radius)])
        return humans.reshape(-1, 5), self.ids[confirmed]

    # ------------------------------------------------------------------------------------------------- filter
    def _predict(self, dt: float) -> None:
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        q = self.cfg.acceleration_noise ** 2
        axis = q * np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = axis
        Q[np.ix_([1, 3], [1, 3])] = axis
        self.x = self.x @ F.T
        self.P = F @ self.P @ F.T + Q

    def _assign(self, z: np.ndarray) -> np.ndarray:
        """For each track the index of the detection it takes, or -1: nearest pairs first, within the gate."""
        taken = np.full(len(self.x), -1, dtype=np.int64)
        if len(self.x) == 0 or len(z) == 0:
            return taken
        dist = np.linalg.norm(self.x[:, None, 0:2] - z[None], axis=-1)
        used = np.zeros(len(z), dtype=bool)
        for flat in np.argsort(dist, axis=None):
            t, d = divmod(int(flat), len(z))
            if dist[t, d] > self.cfg.gate:
                break
            if taken[t] < 0 and not used[d]:
                taken[t], used[d] = d, True
        return taken

    def _correct(self, taken: np.ndarray, z: np.ndarray) -> None:
        rows = np.flatnonzero(taken >= 0)
        if len(rows) == 0:
            return
        H = np.zeros((2, 4))
        H[0, 0] = H[1, 1] = 1.0
        R = self.cfg.position_noise ** 2 * np.eye(2)
        P = self.P[rows]
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        innovation = z[taken[rows]] - self.x[rows, 0:2]
        self.x[rows] = self.x[rows] + (K @ innovation[..., None])[..., 0]
        self.P[rows] = (np.eye(4) - K @ H) @ P

    def _start(self, z: np.ndarray) -> None:
        n = len(z)
        if n == 0:
            return
        P = np.zeros((n, 4, 4))
        P[:, 0, 0] = P[:, 1, 1] = self.cfg.position_noise ** 2
        P[:, 2, 2] = P[:, 3, 3] = self.cfg.initial_speed_std ** 2
        self.x = np.vstack([self.x, np.column_stack([z, np.zeros((n, 2))])])
        self.P = np.concatenate([self.P, P])
        self.ids = np.concatenate([self.ids, self._next_id + np.arange(n)])
        self._next_id += n
        self.hits = np.concatenate([self.hits, np.ones(n, dtype=np.int64)])
        self.misses = np.concatenate([self.misses, np.zeros(n, dtype=np.int64)])


class TrackingStats:
    """How well the tracked crowd follows the true one: per state, each true human matched to the nearest reported
    track within ``match_radius`` m; the position error of the matches, the share of true humans matched, and the id
    switches (a true human matched to another track id than at its last match)."""

    def __init__(self, match_radius: float = 0.5) -> None:
        self.match_radius = match_radius
        self.errors: list[float] = []
        self.human_states = 0
        self.matched = 0
        self.id_switches = 0
        self._last_id: dict[int, int] = {}

    def new_episode(self) -> None:
        self._last_id = {}

    def add(self, true_humans: np.ndarray, tracked: np.ndarray, ids: np.ndarray) -> None:
        true_xy = np.asarray(true_humans, dtype=np.float64).reshape(-1, 5)[:, 0:2]
        self.human_states += len(true_xy)
        if len(tracked) == 0:
            return
        dist = np.linalg.norm(true_xy[:, None] - tracked[None, :, 0:2], axis=-1)
        for i, row in enumerate(dist):
            j = int(np.argmin(row))
            if row[j] > self.match_radius:
                continue
            self.matched += 1
            self.errors.append(float(row[j]))
            if i in self._last_id and self._last_id[i] != int(ids[j]):
                self.id_switches += 1
            self._last_id[i] = int(ids[j])

    def summary(self) -> dict[str, float]:
        return {"position_error_m": float(np.mean(self.errors)) if self.errors else float("nan"),
                "matched_share": self.matched / self.human_states if self.human_states else float("nan"),
                "id_switches": self.id_switches, "human_states": self.human_states}
