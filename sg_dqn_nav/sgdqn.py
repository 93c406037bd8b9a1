"""SG-DQN checkpoints and the policy object used by ``evaluate``, training and the ROS planner."""
from __future__ import annotations

import subprocess
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.frames import (N_ACTIONS, N_HEADINGS, N_SPEEDS, action_table, planning_frame_to_world,
                                   to_planning_frame)

from . import __version__
from .model import DuelingQNetwork, EnvironmentModel, ModelConfig
from .planner import PlannerConfig, RolloutPlanner, planner_terminal_mask
from .policy import EpisodeFrameTracker, validate_state
from .settings import upgrade_settings

CHECKPOINT_FORMAT = "sg_dqn_nav/checkpoint-1"
FRAME = "goal_aligned"
"""The checkpoint header's ``frame`` of a goal-frame model (every checkpoint before input frames existed)."""
#: The header's ``frame`` per input frame (``TrainConfig.input_frame``): how the states and actions are laid out.
CHECKPOINT_FRAMES = {"goal": FRAME, "translated": FRAME, "reference": "episode"}
MODELS_DIR = Path(__file__).resolve().parent / "models"


def action_space_spec(v_pref: float, input_frame: str = "goal") -> dict:
    """The action table's description in a checkpoint; its ``frame`` says what the headings are relative to (the
    goal direction, or the episode frame's axes)."""
    return {"n_actions": N_ACTIONS, "n_headings": N_HEADINGS, "n_speeds": N_SPEEDS, "v_pref": v_pref,
            "speeds": "linear", "order": "index = heading * 5 + speed + 1, 0 = stop",
            "frame": CHECKPOINT_FRAMES[input_frame]}


def code_version() -> str:
    """Package version plus the git commit when run from a checkout."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{__version__}+{sha}" if sha else __version__


def shipped_model(scenario: str, policy: str = "sg_dqn") -> Path:
    """Path of the trained model of ``policy`` that ships with the package for ``scenario``."""
    path = MODELS_DIR / f"{policy}_{scenario}.pt"
    if not path.exists():
        raise FileNotFoundError(f"no shipped {policy} model for scenario {scenario!r} at {path}; train one with "
                                f"`sg-dqn-nav train --policy {policy} --scenario {scenario}` and pass --model")
    return path


@dataclass
class Checkpoint:
    q_net: DuelingQNetwork
    env_model: EnvironmentModel
    sim_config: SimConfig
    model_config: ModelConfig
    meta: dict


def checkpoint_header(sim_config: SimConfig, input_frame: str = "goal") -> dict:
    """What every checkpoint of a learned policy starts with: format, code version, frame, action space
    and the simulator it was trained in (SG-DQN's and the value baselines' alike)."""
    return {
        "format": CHECKPOINT_FORMAT,
        "code_version": code_version(),
        "frame": CHECKPOINT_FRAMES[input_frame],
        "action_space": action_space_spec(sim_config.robot_v_pref, input_frame),
        "sim_config": sim_config.to_dict(),
    }


def save_checkpoint(path: str | Path, q_net: DuelingQNetwork, env_model: EnvironmentModel,
                    sim_config: SimConfig, train_info: dict | None = None, **extra: Any) -> Path:
    """One self-describing file: weights, full config (scenario, frame, action space, reward, network
    sizes), code version and training metrics. ``extra`` entries (e.g. optimizer states) are stored too."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        **checkpoint_header(sim_config, q_net.cfg.input_frame),
        "model_config": q_net.cfg.to_dict(),
        "q_net": {k: v.detach().clone() for k, v in q_net.state_dict().items()},
        "env_model": {k: v.detach().clone() for k, v in env_model.state_dict().items()},
        "train_info": train_info or {},
        **extra,
    }
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)  # atomic: an interrupted save never leaves a half-written checkpoint
    return path


def read_checkpoint(path: str | Path, expect_scenario: str | None = None) -> tuple[dict, SimConfig]:
    """The raw content of a learned policy's checkpoint and its simulator config, after the checks every
    checkpoint must pass (readable, our format, our frame and action space, the expected scenario); a
    ValueError says which failed."""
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
    want = action_space_spec(sim_cfg.robot_v_pref, input_frame)
    if data.get("action_space") != want:
        raise ValueError(f"{path} has action space {data.get('action_space')}, expected {want}")
    if expect_scenario is not None and sim_cfg.scenario != expect_scenario:
        raise ValueError(f"{path} was trained on the {sim_cfg.scenario!r} scenario, not {expect_scenario!r} "
                         f"(pass the matching --model or --scenario)")
    return data, sim_cfg


def checkpoint_policy(data: dict) -> str:
    """The policy a checkpoint's content was trained as: its ``policy`` entry (value baselines), else
    ``train_info.policy`` ('sg_dqn' for SG-DQN checkpoints older than that field)."""
    return data.get("policy") or (data.get("train_info") or {}).get("policy", "sg_dqn")


def load_checkpoint(path: str | Path, expect_scenario: str | None = None) -> Checkpoint:
    """Load an SG-DQN / dueling-DQN checkpoint, refusing one that does not fit with a ValueError that says why."""
    data, sim_cfg = read_checkpoint(path, expect_scenario)
    policy = checkpoint_policy(data)
    if policy not in ("sg_dqn", "dueling_dqn"):
        raise ValueError(f"{path} was trained as {policy!r} (a value network, no Q network): use --policy {policy}")
    model_cfg = ModelConfig(**data["model_config"])
    q_net, env_model = DuelingQNetwork(model_cfg), EnvironmentModel(model_cfg)
    try:
        q_net.load_state_dict(data["q_net"])
        env_model.load_state_dict(data["env_model"])
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not fit the network sizes {model_cfg}: {exc}") from exc
    q_net.eval()
    env_model.eval()
    meta = {k: v for k, v in data.items() if k not in ("q_net", "env_model")}
    return Checkpoint(q_net, env_model, sim_cfg, model_cfg, meta)


def trained_policy(checkpoint: Checkpoint) -> str:
    """The policy a checkpoint was trained as ('sg_dqn' for checkpoints older than the field)."""
    meta = getattr(checkpoint, "meta", None) or {}
    return checkpoint_policy(meta)


class _WorldFramePlan(torch.nn.Module):
    """World-frame state (1, 9), (1, N, 5) and mask (1, N) -> chosen action index (1,): the goal-frame
    transform and the whole planner as one module, so that one TorchScript trace of it runs a decision in
    a single call."""

    def __init__(self, planner: RolloutPlanner) -> None:
        super().__init__()
        self.q_net, self.env_model = planner.q_net, planner.env_model  # registered: parameters, not constants
        self.planner = planner

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        rg, hg = to_planning_frame(robot, humans, self.planner.input_frame)
        return self.planner.plan(rg, hg, mask)


#: Crowd sizes with a prebuilt decision trace; a crowd of N humans runs in the smallest bucket >= N, padded
#: with masked humans (the simulator's 5 and 10 run unpadded). Larger crowds run eagerly.
DECISION_BUCKETS = (5, 10, 20, 50)


class _TracedBuckets:
    """TorchScript traces of the world-frame decision for a few crowd sizes ("buckets").

    A decision on one state is a few hundred small operators whose Python dispatch dominates; a trace runs
    them without it (d = 1: about 35 % faster than tracing the two networks alone). A trace fixes the
    shapes, so a crowd of N humans is padded to the bucket size with humans masked out of every attention,
    reward and prediction: padding changes nothing (masked scores are exactly zero after the softmax), and
    the few traces can all be built before the first state (:meth:`warm_up`, what the planner node does), so
    no crowd size pays a build (~1 s) when it first appears."""

    def __init__(self, module: torch.nn.Module, buckets: tuple[int, ...] = DECISION_BUCKETS) -> None:
        self.module, self.buckets = module, tuple(sorted(buckets))
        self._traces: dict[int, torch.jit.ScriptModule] = {}

    def bucket(self, n: int) -> int | None:
        return next((b for b in self.buckets if b >= n), None)

    #: TorchScript's profiling executor optimises a trace during its first calls (tens of ms each).
    PROFILING_RUNS = 3

    def _trace(self, size: int) -> torch.jit.ScriptModule:
        fn = self._traces.get(size)
        if fn is None:
            robot = torch.zeros(1, 9)
            robot[0, 4], robot[0, 6], robot[0, 7] = 0.3, 4.0, 1.0
            humans = torch.zeros(1, size, 5)
            humans[..., 4] = 0.3
            # One padded slot, so that the trace records the general (masked) attention path.
            mask = torch.ones(1, size, dtype=torch.bool)
            mask[0, -1] = False
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the tracer warns about the shape-fixed branches, by design
                fn = torch.jit.trace(self.module, (robot, humans, mask), check_trace=False)
                for _ in range(self.PROFILING_RUNS):
                    fn(robot, humans, mask)
            self._traces[size] = fn
        return fn

    def warm_up(self, max_humans: int = DECISION_BUCKETS[-1]) -> list[int]:
        """Build the traces for every crowd size up to ``max_humans``; returns the bucket sizes built."""
        sizes = [b for b in self.buckets if b <= (self.bucket(max_humans) or self.buckets[-1])]
        with torch.no_grad():
            for size in sizes:
                self._trace(size)
        return sizes

    @property
    def built(self) -> tuple[int, ...]:
        return tuple(sorted(self._traces))

    @torch.no_grad()
    def __call__(self, robot: torch.Tensor, humans: torch.Tensor) -> torch.Tensor:
        n = humans.shape[1]
        size = self.bucket(n)
        if size is None:  # beyond the largest bucket: the eager module, unpadded
            return self.module(robot, humans, torch.ones(1, n, dtype=torch.bool))
        mask = torch.zeros(1, size, dtype=torch.bool)
        mask[0, :n] = True
        if n < size:
            padded = torch.zeros(1, size, 5, dtype=humans.dtype)
            padded[..., 4] = 0.3
            padded[:, :n] = humans
            humans = padded
        return self._trace(size)(robot, humans, mask)


class TracedDecisionPolicy:
    """What every learned policy's ``predict`` shares: validate the world-frame state, run the traced decision
    of its crowd-size bucket (``self._plan_world``, a :class:`_TracedBuckets`), and turn the chosen action of
    the float32 planning-frame table into a world-frame velocity. Subclasses set ``_plan_world``,
    ``planning_actions``, ``_actions_float64``, ``input_frame`` and ``name``."""

    _plan_world: _TracedBuckets
    input_frame: str = "goal"
    last_action: int | None = None
    _episode: EpisodeFrameTracker | None = None

    @property
    def episode_frame(self) -> EpisodeFrameTracker:
        """The episode frame every decision is made in (``sg_dqn_nav.policy.EpisodeFrameTracker``); a model that does
        not read the heading gets its training's constant heading there."""
        if self._episode is None:
            ck = self.checkpoint
            model_cfg = getattr(ck, "model_config", None) or ck.q_net.cfg
            heading = None if model_cfg.use_heading else ck.sim_config.robot_theta
            self._episode = EpisodeFrameTracker(heading)
        return self._episode

    def reset(self) -> None:
        self.last_action = None
        self.episode_frame.reset()

    def _planning_frame_batch(self, robot: np.ndarray, humans: np.ndarray
                              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One validated world-frame state as a planning-frame batch of one: robot (1, 9), humans (1, N, 5), mask."""
        robot, humans = self.episode_frame.to_episode(*validate_state(robot, humans))
        rg, hg = to_planning_frame(torch.as_tensor(robot, dtype=torch.float32)[None],
                                   torch.as_tensor(humans, dtype=torch.float32)[None], self.input_frame)
        return rg, hg, torch.ones(1, hg.shape[1], dtype=torch.bool)

    def warm_up(self, max_humans: int = DECISION_BUCKETS[-1]) -> list[int]:
        """Prebuild the decision for every crowd size up to ``max_humans`` (a few seconds), so that no
        decision pays a build later; returns the crowd-size buckets built."""
        return self._plan_world.warm_up(max_humans)

    @torch.no_grad()
    def predict(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        """:param robot: (9,) world frame. :param humans: (N, 5) world frame, N >= 0.
        :return: (2,) world-frame velocity, m/s."""
        robot, humans = self.episode_frame.to_episode(*validate_state(robot, humans))
        r = torch.as_tensor(robot, dtype=torch.float32)[None]
        h = torch.as_tensor(humans, dtype=torch.float32)[None]
        action = int(self._plan_world(r, h).item())
        self.last_action = action
        velocity = planning_frame_to_world(self._actions_float64[action], robot, self.input_frame)
        return np.asarray(self.episode_frame.velocity_to_world(velocity), dtype=np.float64)


class SGDQNPolicy(TracedDecisionPolicy):
    """SG-DQN (depth >= 1) or the plain dueling DQN (depth 0) on a trained checkpoint.

    ``predict`` transforms the world-frame state into the goal-aligned frame, plans, and returns
    the chosen action's velocity rotated back into the world frame.
    """

    def __init__(self, checkpoint: Checkpoint, depth: int = PlannerConfig.depth, width: int = PlannerConfig.width,
                 name: str | None = None, terminal_mask: bool = PlannerConfig.terminal_mask) -> None:
        trained_as = trained_policy(checkpoint)
        if depth > 0 and trained_as == "dueling_dqn":
            raise ValueError("this checkpoint was trained as dueling_dqn (planning depth 0, no environment model): "
                             "use --policy dueling_dqn, or an sg_dqn checkpoint for planning")
        self.checkpoint = checkpoint
        sim = checkpoint.sim_config
        self.input_frame = checkpoint.q_net.cfg.input_frame
        self.planning_actions = torch.as_tensor(action_table(sim.robot_v_pref), dtype=torch.float32)
        self._actions_float64 = self.planning_actions.double().numpy()  # the planner's table, for predict()
        self.planner = RolloutPlanner(
            checkpoint.q_net, checkpoint.env_model if depth > 0 else None, self.planning_actions, sim.reward,
            PlannerConfig(depth=depth, width=width, time_step=sim.time_step,
                          terminal_mask=planner_terminal_mask(checkpoint.q_net.cfg, terminal_mask),
                          discount=sim.step_discount()), self.input_frame)
        self._plan_world = _TracedBuckets(_WorldFramePlan(self.planner))
        self.name = name or ("sg_dqn" if depth > 0 else "dueling_dqn")
        self.last_action: int | None = None

    @classmethod
    def from_file(cls, path: str | Path, depth: int = PlannerConfig.depth, width: int = PlannerConfig.width,
                  expect_scenario: str | None = None, name: str | None = None,
                  terminal_mask: bool = PlannerConfig.terminal_mask) -> "SGDQNPolicy":
        return cls(load_checkpoint(path, expect_scenario), depth=depth, width=width, name=name,
                   terminal_mask=terminal_mask)

    @torch.no_grad()
    def attention(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        """Robot-row attention weights of the first graph layer, (1 + N,) [self, humans...]."""
        rg, hg, mask = self._planning_frame_batch(robot, humans)
        _, att = self.checkpoint.q_net(rg, hg, mask, return_attention=True)
        return att[0][0, 0].numpy()
