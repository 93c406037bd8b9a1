"""Replay of an RVO2 reference case (``shared/reference/orca_cases/*.json``) through our crowd model."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .config import OrcaConfig
from .orca import CentralizedOrca


def load_case(path: str | Path) -> dict:
    """Read and check an ``orca-case/1`` file; raises ValueError with the reason when it is not one."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read ORCA case {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not an orca-case/1 file: the top level is a JSON {type(data).__name__}, "
                         f"not an object")
    if data.get("format") != "orca-case/1" or not isinstance(data.get("scenario"), dict):
        raise ValueError(f"{path} is not an orca-case/1 file (format={data.get('format')!r})")
    _check_scenario(data["scenario"], str(path))
    if "steps" in data and (not isinstance(data["steps"], int) or isinstance(data["steps"], bool) or data["steps"] < 0):
        raise ValueError(f"{path}: 'steps' must be a non-negative integer, got {data['steps']!r}")
    return data


_PARAMS = ("time_step", "neighbor_dist", "max_neighbors", "time_horizon", "time_horizon_obst", "radius_padding",
           "sim_default_max_speed", "pref_unit_threshold")
_AGENT_VECTORS = ("position", "velocity", "goal")


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)


def _check_scenario(scenario: dict, where: str) -> None:
    """The parts :func:`replay_case` reads, with their types; ValueError naming the first wrong one."""
    params = scenario.get("params")
    if not isinstance(params, dict):
        raise ValueError(f"{where}: scenario.params must be an object with {', '.join(_PARAMS)}")
    missing = [k for k in _PARAMS if not _number(params.get(k))]
    if missing:
        raise ValueError(f"{where}: scenario.params needs finite numbers for {missing}")
    if not params["time_step"] > 0:
        raise ValueError(f"{where}: scenario.params.time_step must be > 0 s, got {params['time_step']}")
    agents = scenario.get("agents")
    if not isinstance(agents, list) or not agents:
        raise ValueError(f"{where}: scenario.agents must be a non-empty list of agents")
    for i, agent in enumerate(agents):
        if not isinstance(agent, dict):
            raise ValueError(f"{where}: scenario.agents[{i}] must be an object")
        for key in _AGENT_VECTORS:
            v = agent.get(key)
            if not (isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v)):
                raise ValueError(f"{where}: scenario.agents[{i}].{key} must be [x, y] (finite numbers), got {v!r}")
        if not (_number(agent.get("radius")) and agent["radius"] > 0):
            raise ValueError(f"{where}: scenario.agents[{i}].radius must be a positive number (m), "
                             f"got {agent.get('radius')!r}")


def replay_case(case: dict, steps: int | None = None) -> dict:
    """Run the case's agents for ``steps`` steps (default: the file's) with re-goaling off.

    :return: {"positions": [[[x, y], ...] for k = 0..steps], "velocities": [...]} where
        velocities[k+1] is the velocity chosen at step k and positions[k+1] = positions[k] + velocities[k+1]*dt.
    """
    params = case["scenario"]["params"]
    agents = case["scenario"]["agents"]
    steps = int(case.get("steps", 40) if steps is None else steps)
    if steps < 0:
        raise ValueError("steps must be >= 0")
    if params.get("safety_space", 0.0) != 0.0:
        raise ValueError("only safety_space 0 (pedestrian crowds) is supported by the crowd model")
    cfg = OrcaConfig(neighbor_dist=params["neighbor_dist"], max_neighbors=int(params["max_neighbors"]),
                     time_horizon=params["time_horizon"], time_horizon_obst=params["time_horizon_obst"],
                     radius_padding=params["radius_padding"], max_speed=params["sim_default_max_speed"],
                     pref_unit_threshold=params["pref_unit_threshold"])
    dt = float(params["time_step"])
    pos = np.array([a["position"] for a in agents], float).reshape(-1, 2)
    vel = np.array([a["velocity"] for a in agents], float).reshape(-1, 2)
    goal = np.array([a["goal"] for a in agents], float).reshape(-1, 2)
    radius = np.array([a["radius"] for a in agents], float)
    model = CentralizedOrca(cfg, dt)
    positions, velocities = [pos.tolist()], [vel.tolist()]
    for _ in range(steps):
        vel = model.step(pos, vel, goal, radius)
        pos = pos + vel * dt
        positions.append(pos.tolist())
        velocities.append(vel.tolist())
    return {"positions": positions, "velocities": velocities}
