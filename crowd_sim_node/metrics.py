"""The paper's metrics, defined as in the reference code's ``run_k_episodes`` (reference_code.md §7).

- success / collision / timeout: fraction of episodes.
- nav_time: mean end time of the successful episodes, s (the time limit when none succeeded).
- disc_rate: non-terminal steps with min separation < 0.2 m, over all steps; the step count is the
  success and collision end times plus the time limit for each timeout, divided by the time step.
- avg_return: per episode, the discounted return-to-go from every step (discount
  gamma^(dt * v_pref) per step, gamma = 0.9), averaged over the episode's steps, then over episodes.
- run_time_ms: mean wall time of one policy decision, ms (measured by the caller).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Iterable

import numpy as np

from .config import GAMMA
from .env import Outcome
from .social import COUNTED_KEYS, SOCIAL_KEYS, mean_social_metrics


@dataclass
class EpisodeRecord:
    """What one episode contributes to the metrics."""

    case_id: int
    outcome: str
    """'success', 'collision' or 'timeout'."""
    time: float
    """End time, s."""
    rewards: list[float]
    discomfort_steps: int
    """Non-terminal steps with min separation below the discomfort distance."""
    min_separations: list[float] = field(default_factory=list)
    decision_ms: list[float] = field(default_factory=list)
    social: dict | None = None
    """The episode's social-navigation metrics (``crowd_sim_node.social``), when its states were kept."""

    def to_dict(self) -> dict:
        return asdict(self)


def discounted_return_per_step(rewards: Iterable[float], step_discount: float) -> float:
    """Mean over t of sum_k step_discount^k r_{t+k} (the return-to-go from every step)."""
    r = np.asarray(list(rewards), dtype=np.float64)
    if r.size == 0:
        return 0.0
    to_go = np.empty_like(r)
    acc = 0.0
    for t in range(r.size - 1, -1, -1):
        acc = r[t] + step_discount * acc
        to_go[t] = acc
    return float(to_go.mean())


def outcome_name(code: int) -> str:
    return Outcome(int(code)).name.lower()


def compute_metrics(episodes: list[EpisodeRecord], time_limit: float, time_step: float,
                    gamma: float = GAMMA, v_pref: float = 1.0) -> dict:
    """The paper's row from a list of episodes (keys: success, collision, timeout, nav_time,
    disc_rate, avg_return, run_time_ms, cases; and ``social``, the episodes' mean social-navigation metrics, when
    every record has them)."""
    k = len(episodes)
    if k == 0:
        raise ValueError("no episodes to compute metrics from")
    outcomes = [e.outcome for e in episodes]
    for o in outcomes:
        if o not in ("success", "collision", "timeout"):
            raise ValueError(f"episode outcome must be success, collision or timeout, got {o!r}")
    success_times = [e.time for e in episodes if e.outcome == "success"]
    total_time = sum(time_limit if e.outcome == "timeout" else e.time for e in episodes)
    total_steps = total_time / time_step
    step_discount = gamma ** (time_step * v_pref)
    decision_ms = [ms for e in episodes for ms in e.decision_ms]
    return {
        "success": outcomes.count("success") / k,
        "collision": outcomes.count("collision") / k,
        "timeout": outcomes.count("timeout") / k,
        "nav_time": float(np.mean(success_times)) if success_times else float(time_limit),
        "disc_rate": sum(e.discomfort_steps for e in episodes) / total_steps,
        "avg_return": float(np.mean([discounted_return_per_step(e.rewards, step_discount) for e in episodes])),
        "run_time_ms": float(np.mean(decision_ms)) if decision_ms else float("nan"),
        "cases": k,
        **({"social": mean_social_metrics([e.social for e in episodes])}
           if all(e.social is not None for e in episodes) else {}),
    }


class MetricsAccumulator:
    """:func:`compute_metrics` over episodes added one at a time, in constant memory: running sums instead of the
    records (a simulator that runs for days keeps no per-episode list). The same numbers as ``compute_metrics``
    on the same records, up to float summation order."""

    def __init__(self, time_limit: float, time_step: float, gamma: float = GAMMA, v_pref: float = 1.0) -> None:
        self.time_limit, self.time_step = time_limit, time_step
        self._step_discount = gamma ** (time_step * v_pref)
        self.cases = 0
        self._outcomes = {"success": 0, "collision": 0, "timeout": 0}
        self._success_time = self._total_time = self._return = self._decision_ms = 0.0
        self._discomfort = self._decisions = 0
        self._social: dict[str, list[float]] | None = {}  # key -> [sum of finite values, their count]

    def add(self, e: EpisodeRecord) -> None:
        if e.outcome not in self._outcomes:
            raise ValueError(f"episode outcome must be success, collision or timeout, got {e.outcome!r}")
        self.cases += 1
        self._outcomes[e.outcome] += 1
        if e.outcome == "success":
            self._success_time += e.time
        self._total_time += self.time_limit if e.outcome == "timeout" else e.time
        self._discomfort += e.discomfort_steps
        self._return += discounted_return_per_step(e.rewards, self._step_discount)
        self._decision_ms += float(np.sum(e.decision_ms))
        self._decisions += len(e.decision_ms)
        if e.social is None:
            self._social = None  # as compute_metrics: social means only when every episode has them
        elif self._social is not None:
            for key, value in e.social.items():
                acc = self._social.setdefault(key, [0.0, 0])
                if math.isfinite(value):
                    acc[0] += value
                    acc[1] += 1

    def metrics(self) -> dict:
        """The dict :func:`compute_metrics` returns for the episodes added so far."""
        if self.cases == 0:
            raise ValueError("no episodes to compute metrics from")
        k, wins = self.cases, self._outcomes["success"]
        out = {
            "success": wins / k, "collision": self._outcomes["collision"] / k, "timeout": self._outcomes["timeout"] / k,
            "nav_time": self._success_time / wins if wins else float(self.time_limit),
            "disc_rate": self._discomfort / (self._total_time / self.time_step),
            "avg_return": self._return / k,
            "run_time_ms": self._decision_ms / self._decisions if self._decisions else float("nan"),
            "cases": k,
        }
        if self._social is not None:
            out["social"] = {}
            for key in SOCIAL_KEYS:
                total, n = self._social.get(key, (0.0, 0))
                out["social"][key] = total / n if n else math.nan
                if key in COUNTED_KEYS:
                    out["social"][f"{key}_episodes"] = n
        return out


TABLE_COLUMNS = [
    ("Success", "success", "{:.3f}"),
    ("Collision", "collision", "{:.3f}"),
    ("Timeout", "timeout", "{:.3f}"),
    ("Nav. Time(s)", "nav_time", "{:.2f}"),
    ("Disc. Rate", "disc_rate", "{:.3f}"),
    ("Avg. Return", "avg_return", "{:.3f}"),
    ("Run Time(ms)", "run_time_ms", "{:.2f}"),
]


def format_table(rows: list[tuple[str, dict]]) -> str:
    """The paper's Table I/II layout: one line per (method name, metrics)."""
    header = ["Method"] + [c[0] for c in TABLE_COLUMNS]
    body = [[name] + ["N/A" if m[key] != m[key] else fmt.format(m[key]) for _, key, fmt in TABLE_COLUMNS]
            for name, m in rows]  # NaN (not measured) prints as N/A
    widths = [max(len(r[i]) for r in [header] + body) for i in range(len(header))]
    sep = "+" + "+".join("-" * (w + 2) for w in widths) + "+"
    lines = [sep, "| " + " | ".join(h.ljust(w) for h, w in zip(header, widths)) + " |", sep]
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |" for r in body]
    lines.append(sep)
    return "\n".join(lines)
