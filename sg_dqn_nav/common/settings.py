"""The methods' torch-free settings: the rollout planner's (:class:`PlannerConfig`), the Q networks' form switches,
the input-frame check and the renamed-settings table that every saved config is read through.

Torch-free on purpose: the command line builds its flags from these classes (:func:`sg_dqn_nav.schema.add_flags`)
without importing torch. Training's hyperparameters are ``sg_dqn_nav.training.config.TrainConfig``.
"""
from __future__ import annotations

from dataclasses import dataclass

from crowd_sim_node.config import GAMMA, TIME_STEP
from crowd_sim_node.frames import INPUT_FRAMES

from .registry import method

#: The Q networks' form switches (``sg_dqn_nav.methods.sg_dqn.networks.ModelConfig``; the 'Q' methods), each with its
#: choices, the first the default: the paper's form, then the reference code's (issue 38, step 3).
Q_NETWORK_FORMS = {
    "activation": ("relu", "reference_leaky"),
    "attention_form": ("paper", "reference"),
    "dueling_mean": ("sample", "batch"),
    "env_model_output": ("residual", "absolute"),
}
@dataclass(frozen=True)
class PlannerConfig:
    depth: int = 1
    """Planning depth d (paper: 1); 0 = greedy Q (dueling DQN)."""
    width: int = 10
    """Planning width k (paper: 10)."""
    discount: float = GAMMA ** TIME_STEP
    """Per-step discount gamma^(dt * v_pref) = 0.9^0.25 ~ 0.974."""
    time_step: float = TIME_STEP
    """s."""
    terminal_mask: bool = True
    """Do not bootstrap past a predicted collision or arrival (consistent with training on terminal transitions;
    the reference code's planner has no such mask: ``--planning-terminal-mask false`` evaluates without it)."""

    def __post_init__(self) -> None:
        if self.depth < 0 or self.width < 1:
            raise ValueError(f"planning depth must be >= 0 and width >= 1, got d={self.depth}, k={self.width}")


def check_choices(cfg, table: dict[str, tuple[str, ...]]) -> None:
    """Raise ValueError naming the first field of ``cfg`` whose value is not among its choices in ``table``."""
    for name, choices in table.items():
        if getattr(cfg, name) not in choices:
            raise ValueError(f"{name} must be one of {choices}, got {getattr(cfg, name)!r}")


def check_input_frame(policy: str, frame: str) -> None:
    """Raise ValueError unless ``frame`` is one of INPUT_FRAMES and among ``policy``'s registry row's input frames
    ('translated' is an MP-RGL diagnostic); TrainConfig and the networks' configs check alike."""
    if frame not in INPUT_FRAMES:
        raise ValueError(f"input_frame must be one of {INPUT_FRAMES}, got {frame!r}")
    if frame not in method(policy).input_frames:
        raise ValueError(f"input_frame={frame!r} is not available to {policy} (its frames: "
                         f"{method(policy).input_frames}; input_frame='reference' gives every method the reference "
                         "code's input)")


#: Settings renamed since runs saved their configs: old name -> new name (the value is kept).
RENAMED_SETTINGS = {"value_input_frame": "input_frame"}


def upgrade_settings(saved: dict) -> dict:
    """A saved TrainConfig or network-config dict (or ``--set`` overrides) with renamed keys under their new names."""
    return {RENAMED_SETTINGS.get(k, k): v for k, v in saved.items()}


