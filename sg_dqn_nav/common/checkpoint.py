"""The checkpoint format every learned method writes and reads: one self-describing torch file (format, code
version, frame, action space, the simulator it was trained in, the network config, weights and training metrics).
A method adds its own weight entries; :func:`read_checkpoint` makes the checks every checkpoint must pass."""
from __future__ import annotations

import subprocess
from pathlib import Path

import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.frames import N_ACTIONS, N_HEADINGS, N_SPEEDS

from .. import __version__
from .settings import upgrade_settings

CHECKPOINT_FORMAT = "sg_dqn_nav/checkpoint-1"
FRAME = "goal_aligned"
"""The checkpoint header's ``frame`` of a goal-frame model (every checkpoint before input frames existed)."""
#: The header's ``frame`` per input frame (``TrainConfig.input_frame``): how the states and actions are laid out.
CHECKPOINT_FRAMES = {"goal": FRAME, "translated": FRAME, "reference": "episode"}
MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
"""The shipped models, ``sg_dqn_nav/models/<policy>_<scenario>.pt``."""


def action_space_spec(sim_config: SimConfig, input_frame: str = "goal") -> dict:
    """The action table's description in a checkpoint; its ``frame`` says what the headings are relative to (the
    goal direction, the episode frame's axes, or a unicycle robot's heading)."""
    spec = {"n_actions": N_ACTIONS, "n_headings": N_HEADINGS, "n_speeds": N_SPEEDS, "v_pref": sim_config.robot_v_pref,
            "speeds": "linear", "order": "index = heading * 5 + speed + 1, 0 = stop",
            "frame": CHECKPOINT_FRAMES[input_frame]}
    if sim_config.robot_kinematics == "unicycle":  # (holonomic checkpoints predate the key and need none)
        spec.update(frame="heading", kinematics="unicycle", rotation_constraint=sim_config.rotation_constraint)
    return spec


def code_version() -> str:
    """Package version plus the git commit when run from a checkout."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{__version__}+{sha}" if sha else __version__


def shipped_model(scenario: str, policy: str = "sg_dqn", kinematics: str = "holonomic") -> Path:
    """Path of the trained model of ``policy`` that ships with the package for ``scenario`` and the robot's
    ``kinematics``: ``<policy>_<scenario>.pt`` (holonomic) or ``<policy>_<scenario>_unicycle.pt``."""
    suffix = "" if kinematics == "holonomic" else f"_{kinematics}"
    path = MODELS_DIR / f"{policy}_{scenario}{suffix}.pt"
    if not path.exists():
        how = "" if kinematics == "holonomic" else f" --set robot_kinematics={kinematics}"
        raise FileNotFoundError(f"no shipped {policy} model for scenario {scenario!r} ({kinematics} robot) at {path}; "
                                f"train one with `sg-dqn-nav train --policy {policy} --scenario {scenario}{how}` and "
                                "pass --model")
    return path


def checkpoint_header(sim_config: SimConfig, input_frame: str = "goal") -> dict:
    """What every checkpoint of a learned policy starts with: format, code version, frame, action space
    and the simulator it was trained in (SG-DQN's and the value baselines' alike)."""
    return {
        "format": CHECKPOINT_FORMAT,
        "code_version": code_version(),
        "frame": CHECKPOINT_FRAMES[input_frame],
        "action_space": action_space_spec(sim_config, input_frame),
        "sim_config": sim_config.to_dict(),
    }


def _same_robot(a: SimConfig, b: SimConfig) -> bool:
    """The same kinematics (for a unicycle, the same rotation constraint to 1e-3 rad: '0.785' is pi/4)."""
    if a.robot_kinematics != b.robot_kinematics:
        return False
    return a.robot_kinematics != "unicycle" or abs(a.rotation_constraint - b.rotation_constraint) < 1e-3


def robot_of(sim_config: SimConfig) -> str:
    """A robot's kinematics in words: 'holonomic', or 'unicycle (turns up to 0.785 rad a step)'."""
    if sim_config.robot_kinematics == "unicycle":
        return f"unicycle (turns up to {sim_config.rotation_constraint:.4f} rad a step)"
    return sim_config.robot_kinematics


def write_checkpoint(path: str | Path, payload: dict) -> Path:
    """``payload`` (a :func:`checkpoint_header` plus the method's entries) saved to ``path`` atomically: an
    interrupted save never leaves a half-written checkpoint."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def weights(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """A module's state dict, detached copies (what a checkpoint stores)."""
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def read_checkpoint(path: str | Path, expect_scenario: str | None = None,
                    expect_robot: SimConfig | None = None) -> tuple[dict, SimConfig]:
    """The raw content of a learned policy's checkpoint and its simulator config, after the checks every
    checkpoint must pass (readable, our format, our frame and action space, the expected scenario, and the robot
    kinematics of ``expect_robot``, the simulator or node that would run it); a ValueError says which failed."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many types for a corrupt file
        raise ValueError(f"{path} is not a readable torch checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        fmt = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{path} is not an sg_dqn_nav checkpoint (format {fmt!r}, expected {CHECKPOINT_FORMAT!r})")
    input_frame = upgrade_settings(data.get("model_config") or {}).get("input_frame", "goal")
    if input_frame not in CHECKPOINT_FRAMES or data.get("frame") != CHECKPOINT_FRAMES[input_frame]:
        raise ValueError(f"{path} was trained in frame {data.get('frame')!r} with input frame {input_frame!r}; this "
                         f"code reads the frames {CHECKPOINT_FRAMES}")
    sim_cfg = SimConfig.from_dict(data["sim_config"])
    want = action_space_spec(sim_cfg, input_frame)
    if data.get("action_space") != want:
        raise ValueError(f"{path} has action space {data.get('action_space')}, expected {want}")
    if expect_robot is not None and not _same_robot(sim_cfg, expect_robot):
        raise ValueError(f"{path} was trained for a {robot_of(sim_cfg)} robot, not this {robot_of(expect_robot)} one "
                         f"(set robot_kinematics / rotation_constraint to the model's)")
    if expect_scenario is not None and sim_cfg.scenario != expect_scenario:
        raise ValueError(f"{path} was trained on the {sim_cfg.scenario!r} scenario, not {expect_scenario!r} "
                         f"(pass the matching --model or --scenario)")
    return data, sim_cfg


def checkpoint_policy(data: dict) -> str:
    """The policy a checkpoint's content was trained as: its ``policy`` entry (value baselines), else
    ``train_info.policy`` ('sg_dqn' for SG-DQN checkpoints older than that field)."""
    return data.get("policy") or (data.get("train_info") or {}).get("policy", "sg_dqn")


def saved_train_config(path: str | Path) -> dict | None:
    """The TrainConfig dict a learned policy's checkpoint (already checked by :func:`read_checkpoint`) was trained
    with, as saved (``train_info.train_config``); None for a checkpoint that did not save one."""
    return train_config_of(torch.load(Path(path), map_location="cpu", weights_only=False))


def train_config_of(data: dict) -> dict | None:
    """:func:`saved_train_config` of a checkpoint's content already loaded (:func:`read_checkpoint`'s dict)."""
    config = (data.get("train_info") or {}).get("train_config") if isinstance(data, dict) else None
    return config if isinstance(config, dict) else None
