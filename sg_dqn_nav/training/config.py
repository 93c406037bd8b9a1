"""Training's hyperparameters (:class:`TrainConfig`, every setting of a run) and how saved run configs are read
back (settings added or renamed since a run saved its config).

Torch-free on purpose: the command line builds its flags from :class:`TrainConfig` without importing torch.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from crowd_sim_node.config import GAMMA, SimConfig
from crowd_sim_node.frames import N_ACTIONS

from ..common.registry import LEARNED_POLICIES, method
from ..common.settings import PlannerConfig, Q_NETWORK_FORMS, check_choices, check_input_frame, upgrade_settings

#: ``TrainConfig.replay_sampling``: 'uniform' (every minibatch drawn with replacement) or 'shuffled' (the reference's
#: DataLoader: each episode's minibatches are consecutive slices of a fresh permutation of the memory).
REPLAY_SAMPLINGS = ("uniform", "shuffled")
#: ``TrainConfig.counterfactual_choice``: which K actions give counterfactual transitions of a stored state.
COUNTERFACTUAL_CHOICES = ("top_q", "random")
#: ``TrainConfig.counterfactual_update``: 'extra' (a second optimizer step on the counterfactual minibatch, as
#: SG-D3QN) or 'joint' (its TD loss added to the real minibatch's, one step).
COUNTERFACTUAL_UPDATES = ("extra", "joint")


@dataclass
class TrainConfig:
    """Hyperparameters (design_decisions.md §3; paper §III-E; reference code @29957a2)."""

    scenario: str = "simple"
    """'simple' or 'complex'."""
    seed: int = 7
    """Seeds network initialisation, replay sampling and exploration (paper: 7, 17, ..., 57)."""
    policy: str = "sg_dqn"
    """The learned policy: 'sg_dqn', 'dueling_dqn' (trained at planning depth 0), 'lm_sarl' or 'mp_rgl'
    (value networks with a one-step lookahead; planning_depth / planning_width do not apply)."""
    episodes: int = 10000
    """Training episodes (paper: 10000)."""
    replay_capacity: int = 100_000
    """Transitions kept in the replay memory (paper: 1e5)."""
    batch_size: int = 100
    """Minibatch size (code: 100)."""
    updates_per_episode: int = 50
    """Minibatch updates per collected episode (paper: 50; the code's loop does 51)."""
    target_update_episodes: int = 500
    """Target network copy period C, episodes (paper: 500)."""
    epsilon_start: float = 0.5
    """Exploration rate of the first episode (code: 0.5)."""
    epsilon_end: float = 0.1
    """Exploration rate after the decay (code: 0.1)."""
    epsilon_decay_episodes: int = 4000
    """Linear decay length (code: 4000; paper text: 5000)."""
    learning_rate: float = 5e-4
    """Adam, for Q and for the environment model (paper: 0.0005)."""
    gamma: float = GAMMA
    """Discount per second at v_pref (per step: gamma^(dt * v_pref) ~ 0.974)."""
    double_dqn: bool = True
    """a' from the online net, value from the target net (code; paper Eq. 11 writes a plain max)."""
    terminal_transitions: bool = False
    """Store the terminal transition with a done flag (collision/success stop the bootstrap, timeout does
    not). Default False = the reference code v1, which drops it, so Q learns the shaping reward only and the
    planner's reward estimate alone carries +10 / -2.5. Storing them (design_decisions.md §2) trapped the
    complex-scenario run in a "wander to delay the collision" optimum: 0.00 vs 0.81 validation success
    after 1000 episodes (docs/design.md)."""
    planning_depth: int = 1
    """Depth of the planner that chooses the greedy actions during training (paper: d = 1; dueling_dqn: 0)."""
    planning_width: int = PlannerConfig.width
    """Width k of that planner (paper: 10)."""
    val_interval: int = 500
    """Validate and checkpoint every this many episodes."""
    val_cases: int = 100
    """Validation cases 0..val_cases-1 (paper: 100)."""
    parallel_envs: int = 4
    """Episodes per seed collected in one round with the batched simulator (1 = the paper's sequential loop)."""
    threads: int = 1
    """torch intra-op threads (on 2 cores, 1 thread per run was fastest; run two trainings in parallel)."""
    attention_hidden: int = 0
    """Attention FCN hidden size (0 = linear, the original GAT form); see ModelConfig."""
    input_frame: str = "goal"
    """What the networks see and how the actions are laid out (``crowd_sim_node.frames``): 'goal' (the goal-aligned
    frame, actions relative to the goal), 'reference' (each network's input as in the reference code, actions fixed
    in the episode frame) or, for mp_rgl only, 'translated' (the earlier diagnostic). Saved in the checkpoint."""
    activation: str = "relu"
    """Q networks' MLP activation: 'relu' (paper) or 'reference_leaky' (the code's LeakyReLU(-0.2)); ModelConfig."""
    attention_form: str = "paper"
    """'paper' (query/key projections) or 'reference' (the code's MLP on [h_i || h_j], no nonlinearity after the
    aggregation); ModelConfig."""
    dueling_mean: str = "sample"
    """'sample' (advantage mean over the actions) or 'batch' (the code's mean over the batch and the actions; the
    TD targets are then computed per minibatch, not cached, and the planner has no terminal mask); ModelConfig."""
    env_model_output: str = "residual"
    """'residual' (next = current + head) or 'absolute' (the code's direct prediction); ModelConfig."""
    replay_sampling: str = "uniform"
    """One of :data:`REPLAY_SAMPLINGS`."""
    robot_kinematics: str = "holonomic"
    """The robot trained for (``SimConfig.robot_kinematics``): 'holonomic' (the paper's) or 'unicycle'."""
    rotation_constraint: float = math.pi
    """Its largest turn a step, rad (``SimConfig.rotation_constraint``; unicycle only)."""
    counterfactual_actions: int = 0
    """K: per stored transition of a minibatch, K other actions give exact transitions (the robot moved by its
    kinematics, the humans from the stored next state, reward and done from the simulator's reward function:
    ``sg_dqn_nav.common.counterfactual``); 0 = the paper's loop; the action count (81) = every action. Q methods."""
    counterfactual_choice: str = "top_q"
    """One of :data:`COUNTERFACTUAL_CHOICES`: the K best by the current Q (SG-D3QN) or K drawn at random."""
    counterfactual_update: str = "extra"
    """One of :data:`COUNTERFACTUAL_UPDATES`."""

    def __post_init__(self) -> None:
        if self.policy not in LEARNED_POLICIES:
            raise ValueError(f"policy must be one of {LEARNED_POLICIES}, got {self.policy!r}")
        check_input_frame(self.policy, self.input_frame)
        check_choices(self, {**Q_NETWORK_FORMS, "replay_sampling": REPLAY_SAMPLINGS,
                             "counterfactual_choice": COUNTERFACTUAL_CHOICES,
                             "counterfactual_update": COUNTERFACTUAL_UPDATES})
        if not 0 <= self.counterfactual_actions <= N_ACTIONS:
            raise ValueError(f"counterfactual_actions must be 0 (off) to {N_ACTIONS} (every action), got "
                             f"{self.counterfactual_actions}")
        if self.counterfactual_actions and method(self.policy).learns != "Q":
            raise ValueError(f"counterfactual_actions applies to the Q methods (sg_dqn, dueling_dqn), not "
                             f"{self.policy}")
        changed = [name for name, choices in Q_NETWORK_FORMS.items() if getattr(self, name) != choices[0]]
        if changed and method(self.policy).learns != "Q":
            raise ValueError(f"{', '.join(changed)} shape the Q networks (sg_dqn, dueling_dqn), not {self.policy}")
        self.sim_config()  # the robot settings are checked where they live
        for name in ("episodes", "batch_size", "target_update_episodes", "val_interval", "val_cases",
                     "parallel_envs", "threads", "replay_capacity"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def sim_config(self) -> SimConfig:
        """The simulator a run trains in: its scenario with its robot."""
        return SimConfig.for_scenario(self.scenario, robot_kinematics=self.robot_kinematics,
                                      rotation_constraint=self.rotation_constraint)


#: Settings added after runs had saved their configs, each with the value that reproduces those runs: a saved
#: config without the key was trained with that value (a resume or an archived sweep seed reads it so).
ADDED_SETTINGS = {"input_frame": "goal", **{name: choices[0] for name, choices in Q_NETWORK_FORMS.items()},
                  "replay_sampling": "uniform", "robot_kinematics": "holonomic", "rotation_constraint": math.pi,
                  "counterfactual_actions": 0, "counterfactual_choice": "top_q", "counterfactual_update": "extra"}

def with_added_settings(saved: dict) -> dict:
    """A saved TrainConfig dict under today's names (:data:`RENAMED_SETTINGS`), completed with
    :data:`ADDED_SETTINGS` for the keys it predates."""
    return {**ADDED_SETTINGS, **upgrade_settings(saved)}


def config_differences(had: dict, want: dict, shared_only: bool = False) -> list[str]:
    """Each setting whose value in ``had`` (a run's saved config) is not the one in ``want``, as
    ``"key <had> there, <want> now"``, sorted by key. ``shared_only``: compare only the keys both have (a key
    only one side has is an option added or removed since that run); otherwise a missing key reads as None."""
    keys = had.keys() & want.keys() if shared_only else had.keys() | want.keys()
    return [f"{k} {had.get(k)!r} there, {want.get(k)!r} now" for k in sorted(keys) if had.get(k) != want.get(k)]


#: Settings that say which run this is or how it was watched, not how it learned: they never make a variant.
RUN_BOOKKEEPING = ("scenario", "seed", "policy", "episodes", "val_interval", "val_cases", "threads")
#: Named training recipes (each a set of settings away from the paper's), for the tables' row names, matched in this
#: order (a recipe takes its settings out before the next is tried). 'counterfactual': issue 41's variant
#: (docs/design.md, "counterfactual transitions"; README, faster training). 'reference forms': every network and
#: update form of the reference code (docs/design.md, "input frame" and the form switches), its 51 updates an
#: episode aside (they are the paper loop's, and the counterfactual recipe has its own count); 'reference inputs':
#: the reference code's input frame alone.
TRAINING_RECIPES = {"counterfactual": {"counterfactual_actions": 5, "updates_per_episode": 20,
                                       "target_update_episodes": 50},
                    "reference forms": {"input_frame": "reference", "activation": "reference_leaky",
                                        "attention_form": "reference", "dueling_mean": "batch",
                                        "env_model_output": "absolute", "replay_sampling": "shuffled"},
                    "reference inputs": {"input_frame": "reference"}}


def training_changes(saved: dict) -> dict:
    """The settings of a saved TrainConfig dict (a checkpoint's ``train_info.train_config``) that differ from the
    paper's training of its policy (today's defaults, the policy's fixed planning depth), bookkeeping
    (:data:`RUN_BOOKKEEPING`) and settings this code no longer has left out: ``{name: saved value}``."""
    saved = with_added_settings(saved)
    policy = saved.get("policy", "sg_dqn")
    row = method(policy)
    paper = TrainConfig(policy=policy, **({} if row.planning_depth is None else
                                          {"planning_depth": row.planning_depth})).to_dict()
    if row.learns != "Q":  # a value network's one-step lookahead has no depth or width to set
        for name in ("planning_depth", "planning_width"):
            paper[name] = saved.get(name, paper[name])
    return {k: v for k, v in saved.items()
            if k in paper and k not in RUN_BOOKKEEPING and v != paper[k]}


def variant_label(policy: str, saved: dict | None = None, robot_kinematics: str = "holonomic") -> str:
    """A table row's name for a model of ``policy`` trained with the saved config ``saved``: the policy, then
    'unicycle' (and its rotation limit unless +-pi), then each named recipe it follows (:data:`TRAINING_RECIPES`,
    '+ counterfactual'), then any other setting that differs from the paper's as ``[name=value, ...]``; e.g.
    'sg_dqn', 'sg_dqn unicycle + counterfactual', 'sg_dqn [target_update_episodes=50]'. Without ``saved`` (an
    older result file), the policy and the robot only."""
    changes = training_changes(saved) if saved is not None else {"robot_kinematics": robot_kinematics}
    name = policy
    if changes.pop("robot_kinematics", "holonomic") == "unicycle":
        rotation = changes.pop("rotation_constraint", math.pi)
        name += " unicycle" + ("" if math.isclose(rotation, math.pi) else f" +-{rotation:.3f} rad")
    changes.pop("rotation_constraint", None)  # only a unicycle turns within a limit
    for recipe, settings in TRAINING_RECIPES.items():
        if all(changes.get(k) == v for k, v in settings.items()):
            name += f" + {recipe}"
            for k in settings:
                del changes[k]
    if changes:
        name += " [" + ", ".join(f"{k}={v}" for k, v in sorted(changes.items())) + "]"
    return name
