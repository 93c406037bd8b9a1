"""Crowd files: a user's own starting crowds, run by ``sg-dqn-nav evaluate --crowd FILE``.

A crowd is what :meth:`crowd_sim_node.env.CrowdSim.reset_to` takes. JSON or YAML (by the file's suffix;
YAML is a superset of JSON, so ``.yaml``/``.yml`` files may hold either). Accepted layouts::

    humans: [[px, py, gx, gy], ...]      # one crowd, m, world frame
    robot_start: [0.0, -4.0]             # optional (default: the scenario's start)
    robot_goal: [0.0, 4.0]               # optional (default: the scenario's goal)
    seed: 0                              # optional: seeds the humans' later new goals (default: its index)

    crowds: [{humans: ..., ...}, ...]    # several crowds, each as above

    [[px, py, gx, gy], ...]              # a bare list of humans: one crowd

    episodes: [{init: {humans: ...}}, ...]   # shared/reference/ref_episodes/*.json (their starting crowds)
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class CrowdSpec:
    """One starting crowd: ``humans`` (N, 4) ``[px, py, gx, gy]`` in m; the rest optional."""

    humans: np.ndarray
    seed: int
    robot_start: tuple[float, float] | None = None
    robot_goal: tuple[float, float] | None = None


def _point(value: Any, where: str) -> tuple[float, float] | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64) if _is_numeric_list(value) else None
    if arr is None or arr.shape != (2,) or not np.isfinite(arr).all():
        raise ValueError(f"{where} must be two finite numbers [x, y] in m, got {value!r}")
    return float(arr[0]), float(arr[1])


def _is_numeric_list(value: Any) -> bool:
    def ok(v: Any) -> bool:
        if isinstance(v, (list, tuple)):
            return all(ok(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    return isinstance(value, (list, tuple)) and ok(value)


def _crowd(entry: Any, index: int, where: str) -> CrowdSpec:
    if isinstance(entry, list):
        entry = {"humans": entry}
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: a crowd must be a mapping with 'humans' or a list of [px, py, gx, gy], "
                         f"got {type(entry).__name__}")
    unknown = set(entry) - {"humans", "robot_start", "robot_goal", "seed", "name"}
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)} (expected humans, robot_start, robot_goal, seed)")
    humans = entry.get("humans")
    if humans is None:
        raise ValueError(f"{where}: missing 'humans' (a list of [px, py, gx, gy] in m)")
    if isinstance(humans, list) and not humans:
        arr = np.zeros((0, 4))
    elif not _is_numeric_list(humans):
        raise ValueError(f"{where}: 'humans' must be a list of [px, py, gx, gy] numbers in m")
    else:
        arr = np.asarray(humans, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{where}: 'humans' must be N rows of [px, py, gx, gy], got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{where}: 'humans' contains NaN or inf")
    seed = entry.get("seed", index)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"{where}: 'seed' must be a non-negative integer, got {seed!r}")
    return CrowdSpec(arr, seed, _point(entry.get("robot_start"), f"{where}: robot_start"),
                     _point(entry.get("robot_goal"), f"{where}: robot_goal"))


def parse_crowds(data: Any, source: str = "crowd file") -> list[CrowdSpec]:
    """The crowds of already-parsed JSON/YAML ``data`` (see the module docstring for the layouts)."""
    if isinstance(data, dict) and "crowds" in data:
        entries = data["crowds"]
    elif isinstance(data, dict) and "episodes" in data:
        # Reference-episode records: only their starting crowd is used (the rest is the recording).
        episodes = data["episodes"]
        if not isinstance(episodes, list) or not all(isinstance(e, dict) and isinstance(e.get("init"), dict)
                                                     for e in episodes):
            raise ValueError(f"{source}: 'episodes' must be reference-episode records with 'init': {{'humans': ...}}")
        entries = [{"humans": e["init"].get("humans")} for e in episodes]
    elif isinstance(data, dict) or (isinstance(data, list) and data and _is_numeric_list(data[0])
                                    and not any(isinstance(v, (list, tuple)) for v in data[0])):
        entries = [data]  # one crowd: a mapping, or a bare list of [px, py, gx, gy] rows
    else:
        entries = data
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{source}: no crowd found (expected 'humans', 'crowds' or 'episodes')")
    return [_crowd(e, i, f"{source}: crowd {i}") for i, e in enumerate(entries)]


def load_crowd_file(path: str | Path) -> list[CrowdSpec]:
    """Read a JSON or YAML crowd file; ValueError (naming the file) on anything malformed."""
    path = Path(path)
    text = path.read_text()  # FileNotFoundError names the path
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML: {exc}") from None
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc}); use .yaml/.yml for YAML") from None
    return parse_crowds(data, str(path))
