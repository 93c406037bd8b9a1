"""Typed configuration of the crowd simulator and of the reward.

Every field says its unit and where its default comes from. "code" means the SG-DQN reference code
@29957a2 (see ``docs/design.md``); "paper" means Zhou et al. 2021. Built in code (:func:`SimConfig.for_scenario`
gives the two scenarios of the paper) and changed field by field with ``KEY=VALUE`` settings
(:func:`sim_config_with`: ``--sim`` of the CLI, the ``sim`` parameter of the crowd_sim node).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

TIME_STEP = 0.25
"""The control period of the paper and the reference code, s: one simulator step, one planner decision."""
GAMMA = 0.9
"""The paper's discount per second at v_pref (per step: ``GAMMA ** (TIME_STEP * v_pref)`` ~ 0.974), training's and the
Avg. Return metric's (code: hard-coded 0.9 in its trainer)."""
SCENARIOS = ("simple", "complex")
PHASES = ("train", "val", "test")
TIMEOUT_RULES = ("reference", "time_limit")
REGOAL_COUNTS = ("since_regoal", "consecutive")
#: How a (phase, case id) seeds its episode (``crowd_sim_node.scenarios.case_rng``).
CASE_SEEDS = ("ours", "reference")
#: The robot's kinematics (``SimConfig.robot_kinematics``; ``crowd_sim_node.kinematics``).
KINEMATICS = ("holonomic", "unicycle")


@dataclass(frozen=True)
class RewardConfig:
    """The x10-scaled reward of the reference code (design_decisions.md §0).

    The paper's literal constants are ``RewardConfig.paper_literal()``.
    """

    success_reward: float = 10.0
    """Reward when the robot ends a step within ``goal_radius`` of its goal (paper r_g = 10)."""
    collision_penalty: float = -2.5
    """Reward when the closest approach to any human is below the sum of radii (paper r_c = -2.5)."""
    progress_weight: float = 0.1
    """Reward per metre of reduced distance to the goal (code: 0.01 x 10; paper: 0.1)."""
    discomfort_dist: float = 0.2
    """Separation d_s in m under which every human adds a discomfort penalty (paper and code: 0.2)."""
    discomfort_factor: float = 1.25
    """Penalty per metre below ``discomfort_dist``, per human, per step (code 1.25; paper 0.125)."""
    goal_radius: float = 0.3
    """Success when the robot's end-of-step position is closer than this to the goal, m (code 0.3; paper 0.2)."""

    @staticmethod
    def paper_literal() -> "RewardConfig":
        """The constants as printed in the paper's Eqs. 4-7 (0.2 m goal radius, 0.125 discomfort factor)."""
        return RewardConfig(discomfort_factor=0.125, goal_radius=0.2)


@dataclass(frozen=True)
class OrcaConfig:
    """RVO2 parameters of the humans' centralized ORCA (code: CentralizedORCA)."""

    neighbor_dist: float = 10.0
    """m."""
    max_neighbors: int = 10
    time_horizon: float = 5.0
    """s."""
    time_horizon_obst: float = 5.0
    """s."""
    radius_padding: float = 0.01
    """Added to every human radius inside RVO2, m."""
    max_speed: float = 1.0
    """Hard-coded in the code (ignores v_pref), m/s."""
    pref_unit_threshold: float = 1.0
    """Preferred velocity = unit vector to goal when farther than this, else the raw vector (m)."""


@dataclass(frozen=True)
class SimConfig:
    """Crowd simulator configuration. Defaults = the simple scenario of the reference code."""

    scenario: str = "simple"
    """'simple' (5 circle-crossing humans) or 'complex' (5 circle- + 5 square-crossing)."""
    circle_humans: int = 5
    """Number of circle-crossing humans."""
    square_humans: int = 0
    """Number of square-crossing humans (complex: 5)."""
    time_step: float = TIME_STEP
    """Control period, s."""
    time_limit: float = 30.0
    """Nominal episode length, s; when the episode times out is ``timeout_rule``'s business. The
    metrics count a timed-out episode as this long (code)."""
    timeout_rule: str = "reference"
    """'reference' (code): the step that *starts* at simulated time >= ``time_limit`` - 1 s times out
    (``global_time >= time_limit - 1``: the 117th step of 0.25 s, ending at 29.25 s);
    'time_limit': the step that *ends* at ``time_limit`` (120 steps)."""
    circle_radius: float = 4.0
    """m."""
    square_width: float = 10.0
    """Side of the square-crossing area, m (code; RGL uses 20)."""
    start_noise: float = 0.5
    """Circle start noise: uniform in +-start_noise*v_pref on x and y, m."""
    human_radius: float = 0.3
    """m."""
    human_v_pref: float = 1.0
    """m/s."""
    robot_radius: float = 0.3
    """m."""
    robot_v_pref: float = 1.0
    """m/s; also the top speed of the action space."""
    robot_start: tuple[float, float] = (0.0, -4.0)
    """m, world frame."""
    robot_goal: tuple[float, float] = (0.0, 4.0)
    """m, world frame."""
    robot_theta: float = math.pi / 2
    """The robot's heading at the start of an episode, rad; never updated in holonomic mode (code)."""
    robot_kinematics: str = "holonomic"
    """'holonomic' (the paper's: the commanded velocity at once) or 'unicycle' (a differential-drive base: it turns
    towards the commanded direction by at most ``rotation_constraint`` in a step and drives along its heading;
    its 81 actions are speeds x turns relative to the heading)."""
    rotation_constraint: float = math.pi
    """Unicycle only: the largest turn in one step, rad, in (0, pi]; the 16 action turns span +- it (SG-D3QN's
    unicycle robot: pi)."""
    regoal: bool = True
    """Non-stop humans: draw a new goal after ``regoal_steps`` steps at the goal."""
    regoal_steps: int = 2
    """Steps ending within the human radius of the goal before a new goal (code: 2)."""
    regoal_count: str = "since_regoal"
    """How those steps are counted: 'since_regoal' (code: every step at the goal since the last new
    goal counts, the count is reset only by a new goal) or 'consecutive' (leaving the goal resets it)."""
    regoal_resets_velocity: bool = True
    """A new goal also sets the human's velocity to zero before its next ORCA step (code:
    ``human.set(px, py, gx, gy, 0, 0, 0)``); False keeps the velocity."""
    regoal_rule: str = "circle"
    """'circle' (code: new goal on the circle for every human) or 'square' (paper's text)."""
    case_seeds: str = "ours"
    """How a case's crowd and later new goals are drawn: 'ours' (a stream per (phase, case id), phases disjoint) or
    'reference' (the reference code's ``np.random.seed(base + case)`` stream, bases train 2010, val 10, test 2100:
    test case k is the paper's k-th test crowd; its training cases 90..1089 are those test crowds, the reference's
    leak, so train on 'ours')."""
    terminal_priority: tuple[str, ...] = ("timeout", "collision", "success")
    """Order in which simultaneous terminal events are resolved (code: timeout > collision > success)."""
    orca: OrcaConfig = field(default_factory=OrcaConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got {self.scenario!r}")
        if self.circle_humans < 0 or self.square_humans < 0:
            raise ValueError("human counts must be non-negative")
        if not (self.time_step > 0 and self.time_limit > 0):
            raise ValueError("time_step and time_limit must be positive (seconds)")
        if self.timeout_rule not in TIMEOUT_RULES:
            raise ValueError(f"timeout_rule must be one of {TIMEOUT_RULES}, got {self.timeout_rule!r}")
        if self.case_seeds not in CASE_SEEDS:
            raise ValueError(f"case_seeds must be one of {CASE_SEEDS}, got {self.case_seeds!r}")
        if self.regoal_count not in REGOAL_COUNTS:
            raise ValueError(f"regoal_count must be one of {REGOAL_COUNTS}, got {self.regoal_count!r}")
        if self.timeout_rule == "reference" and self.time_limit - 1.0 <= 0:
            raise ValueError("timeout_rule 'reference' times out at time_limit - 1 s: time_limit must exceed 1 s")
        if self.regoal_steps < 1:
            raise ValueError(f"regoal_steps must be >= 1, got {self.regoal_steps}")
        if self.regoal_rule not in ("circle", "square"):
            raise ValueError(f"regoal_rule must be 'circle' or 'square', got {self.regoal_rule!r}")
        if self.robot_kinematics not in KINEMATICS:
            raise ValueError(f"robot_kinematics must be one of {KINEMATICS}, got {self.robot_kinematics!r}")
        if not 0.0 < self.rotation_constraint <= math.pi:
            raise ValueError(f"rotation_constraint must be in (0, pi] rad, got {self.rotation_constraint}")
        if sorted(self.terminal_priority) != ["collision", "success", "timeout"]:
            raise ValueError("terminal_priority must order exactly 'timeout', 'collision', 'success'")

    @property
    def human_num(self) -> int:
        return self.circle_humans + self.square_humans

    @property
    def max_steps(self) -> int:
        """The step (counted from 1) that times out: 117 under the code's rule, 120 under 'time_limit'."""
        if self.timeout_rule == "reference":
            # The step k (from 1) starts at (k - 1) * time_step; the first start >= time_limit - 1 times out.
            # The 1e-9 absorbs float error in the division (the code accumulates global_time instead).
            return int(math.ceil((self.time_limit - 1.0) / self.time_step - 1e-9)) + 1
        return int(math.ceil(self.time_limit / self.time_step - 1e-9))

    def step_discount(self, gamma: float = GAMMA) -> float:
        """The discount of one step, ``gamma ** (time_step * robot_v_pref)`` (0.9 ** 0.25 ~ 0.974 by default)."""
        return gamma ** (self.time_step * self.robot_v_pref)

    @staticmethod
    def for_scenario(scenario: str, **overrides: Any) -> "SimConfig":
        """The paper's scenario: 'simple' = 5 circle-crossing, 'complex' = 5 circle + 5 square."""
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r}: choose one of {SCENARIOS}")
        square = 5 if scenario == "complex" else 0
        return SimConfig(scenario=scenario, square_humans=square, **overrides)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> "SimConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise a ValueError that names them."""
        data = dict(data)
        known = {f.name for f in dataclasses.fields(SimConfig)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown SimConfig keys: {sorted(unknown)}")
        if "orca" in data and isinstance(data["orca"], Mapping):
            data["orca"] = OrcaConfig(**data["orca"])
        if "reward" in data and isinstance(data["reward"], Mapping):
            data["reward"] = RewardConfig(**data["reward"])
        for key in ("robot_start", "robot_goal", "terminal_priority"):
            if key in data:
                data[key] = tuple(data[key])
        return SimConfig(**data)


def parse_setting(kind: type, text: str):
    """``text`` as a value of the field type ``kind`` (bool, int, float, str), or a ValueError that says why."""
    if kind is bool:
        if text.lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"needs true or false, got {text!r}")
        return text.lower() in ("true", "1")
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"needs {'an' if kind is int else 'a'} {kind.__name__}, got {text!r}") from None


def typed_setting(key: str, value: str, kind: type, flag: str):
    """``value`` (text) as ``kind`` (bool, int, float, str), or a ValueError naming ``flag`` and ``key``."""
    try:
        return parse_setting(kind, value)
    except ValueError as exc:
        raise ValueError(f"{flag} {key} {exc}") from None


def sim_config_with(scenario: str, settings: list[str], flag: str = "--sim") -> SimConfig:
    """The scenario's SimConfig with ``KEY=VALUE`` settings: any scalar field by name, ``reward.X`` and
    ``orca.X`` for the nested ones; values converted to the field's type and checked by SimConfig itself.
    The one parser behind ``sg-dqn-nav evaluate/table --sim`` and the ``crowd_sim`` node's ``sim`` parameter.
    ValueError (prefixed with ``flag``) names the wrong key or value."""
    base = SimConfig.for_scenario(scenario)
    top: dict = {}
    nested: dict[str, dict] = {"reward": {}, "orca": {}}
    for item in settings:
        key, sep, value = item.strip().partition("=")
        group, dot, name = key.partition(".")
        target = getattr(base, group) if dot and group in nested else base
        field_name = name if dot and group in nested else key
        scalars = {f.name for f in dataclasses.fields(target)
                   if isinstance(getattr(target, f.name), (bool, int, float, str))}
        if not sep or field_name not in scalars:
            choices = sorted(scalars - {"scenario"}) + [f"{g}.<field>" for g in nested]
            raise ValueError(f"{flag} expects KEY=VALUE with KEY one of {choices}, got {item!r}")
        if field_name == "scenario":
            raise ValueError(f"{flag} scenario: set the scenario itself instead")
        typed = typed_setting(key, value, type(getattr(target, field_name)), flag)
        (nested[group] if target is not base else top)[field_name] = typed
    for group, values in nested.items():
        if values:
            top[group] = dataclasses.replace(getattr(base, group), **values)
    return dataclasses.replace(base, **top)
