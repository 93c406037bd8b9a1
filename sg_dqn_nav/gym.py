"""A Gymnasium environment over our simulator: ``sg_dqn_nav/CrowdNav-v0``.

``import sg_dqn_nav.gym`` registers it; ``gymnasium.make("sg_dqn_nav/CrowdNav-v0", scenario="simple")`` builds
it. The dynamics, reward and outcomes are :class:`crowd_sim_node.CrowdSim`'s (no copy of the simulator).

- Observation: ``Dict(robot=Box((9,)), humans=Box((N, 5)))``, float64. World frame (default): robot
  ``[px, py, vx, vy, radius, gx, gy, v_pref, theta]`` and humans ``[px, py, vx, vy, radius]`` in m, m/s, rad;
  ``frame="goal"``: the goal-aligned robot-centric frame of :func:`crowd_sim_node.frames.to_goal_frame`
  (x axis from the robot to its goal).
- Action: ``Discrete(81)`` (default): our action table (stop, then 16 headings x 5 speeds), what the learned policies
  choose from: headings relative to the goal direction (``action_frame="goal"``, the default, as a goal-frame model's
  ``last_action``) or fixed in the world (``action_frame="reference"``, as a reference-input model's and the
  reference code's); ``action_type="velocity"``: ``Box((2,))``, a world-frame velocity in m/s, scaled down to v_pref
  by the simulator when faster. The cases are the benchmark's, whose world is the episode frame of every policy
  (``crowd_sim_node.frames.EpisodeFrame``): a policy's ``predict`` here is exactly ``evaluate``'s.
- ``reset(options={"phase": "test", "case": 17})`` is exactly case 17 of the test cases (``evaluate``'s
  episode for that case); ``reset(seed=s)`` alone draws a training case from ``s``, deterministically.
- ``terminated`` on success or collision, ``truncated`` at the time limit; ``info``: ``outcome``, ``time`` (s),
  ``min_separation`` (m), ``discomfort``, ``phase``, ``case``.
- ``render_mode="rgb_array"``: the scene as an (H, W, 3) uint8 image (robot, humans with radii, goal, trails).
- ``gymnasium.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point")``: :class:`CrowdNavVectorEnv`,
  N episodes in one call of the batched simulator.
"""
from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from crowd_sim_node.config import PHASES, SimConfig
from crowd_sim_node.env import CrowdSim, Observation, Outcome
from crowd_sim_node.frames import N_ACTIONS, actions_to_world, sim_action_table, to_goal_frame
from crowd_sim_node.kinematics import RobotKinematics

ENV_ID = "sg_dqn_nav/CrowdNav-v0"
#: Training cases drawn by ``reset(seed=s)`` come from ids 0 .. TRAIN_CASES - 1.
TRAIN_CASES = 2**31 - 1


class CrowdNavEnv(gymnasium.Env):
    """One episode at a time over :class:`~crowd_sim_node.CrowdSim` (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, scenario: str = "simple", frame: str = "world", action_type: str = "discrete",
                 render_mode: str | None = None, sim_config: SimConfig | None = None,
                 action_frame: str = "goal") -> None:
        if frame not in ("world", "goal"):
            raise ValueError(f"frame must be 'world' or 'goal', got {frame!r}")
        if action_frame not in ("goal", "reference"):
            raise ValueError(f"action_frame must be 'goal' (headings relative to the goal) or 'reference' (fixed in "
                             f"the world), got {action_frame!r}")
        self.action_frame = action_frame
        if action_type not in ("discrete", "velocity"):
            raise ValueError(f"action_type must be 'discrete' or 'velocity', got {action_type!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.cfg = sim_config or SimConfig.for_scenario(scenario)
        self.sim = CrowdSim(self.cfg)
        self.frame, self.action_type, self.render_mode = frame, action_type, render_mode
        n = self.cfg.human_num
        self.observation_space = spaces.Dict({
            "robot": spaces.Box(-np.inf, np.inf, (9,), np.float64),
            "humans": spaces.Box(-np.inf, np.inf, (n, 5), np.float64),
        })
        v = self.cfg.robot_v_pref
        self.action_space = (spaces.Discrete(N_ACTIONS) if action_type == "discrete"
                             else spaces.Box(-v, v, (2,), np.float64))
        # (81, 2) in the planning frame of action_frame (relative to the heading for a unicycle robot): the float32
        # table the learned policies plan with, as their predict sends it
        self._actions = sim_action_table(self.cfg).astype(np.float32).astype(np.float64)
        self._kinematics = RobotKinematics.of(self.cfg)
        self._world: Observation | None = None
        self._trail: list[np.ndarray] = []
        self._phase, self._case = "train", 0

    # ------------------------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"phase", "case"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}: use 'phase' and 'case'")
        if "case" in options:
            self._phase, self._case = options.get("phase", "test"), int(options["case"])
        else:
            if "phase" in options and options["phase"] != "train":
                raise ValueError("a phase other than 'train' needs a 'case' id (the held-out cases are chosen)")
            self._phase, self._case = "train", int(self.np_random.integers(TRAIN_CASES))
        if self._phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {self._phase!r}")
        self._world = self.sim.reset(self._phase, self._case)
        self._trail = [np.concatenate([self._world.robot[0:2], self._world.humans[:, 0:2].ravel()])]
        return self._observation(), {"phase": self._phase, "case": self._case}

    def step(self, action):
        if self._world is None or self.sim.done:
            raise RuntimeError("call reset() before step() (the episode is over or was never started)")
        velocity = self.velocity_of(action, self._world.robot)
        res = self.sim.step(velocity)
        self._world = res.observation
        self._trail.append(np.concatenate([self._world.robot[0:2], self._world.humans[:, 0:2].ravel()]))
        info = {"outcome": res.outcome.name.lower(), "time": res.time, "min_separation": res.min_separation,
                "discomfort": res.discomfort, "phase": self._phase, "case": self._case}
        terminated = res.outcome in (Outcome.SUCCESS, Outcome.COLLISION)
        truncated = res.outcome == Outcome.TIMEOUT
        return self._observation(), float(res.reward), bool(terminated), bool(truncated), info

    def velocity_of(self, action, robot: np.ndarray) -> np.ndarray:
        """The world-frame velocity (m/s) an action commands for the world-frame robot state (9,)."""
        if self.action_type == "discrete":
            index = np.asarray(action)
            if index.shape != () or not np.issubdtype(index.dtype, np.integer) or not 0 <= int(index) < N_ACTIONS:
                raise ValueError(f"action must be an integer in [0, {N_ACTIONS}), got {action!r}")
            return actions_to_world(self._actions[int(index)], robot, self.action_frame, self._kinematics)
        velocity = np.asarray(action, dtype=np.float64)
        if velocity.shape != (2,) or not np.isfinite(velocity).all():
            raise ValueError(f"action must be a finite world-frame velocity (vx, vy) in m/s, got {action!r}")
        return velocity

    def render(self):
        if self.render_mode != "rgb_array" or self._world is None:
            return None
        from .tools.render import render_scene

        return render_scene(self._world, self.sim.human_goals, np.array(self._trail), self.cfg,
                            f"{self._phase} case {self._case}, t = {self.sim.time:.2f} s")

    # ------------------------------------------------------------------------------------ helpers
    def _observation(self) -> dict[str, np.ndarray]:
        robot, humans = self._world.robot.copy(), self._world.humans.copy()
        if self.frame == "goal":
            robot, humans = to_goal_frame(robot, humans)
        return {"robot": np.asarray(robot, np.float64), "humans": np.asarray(humans, np.float64)}


class CrowdNavVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` episodes stepped in one call of the batched simulator (:class:`BatchCrowdSim`).

    The same observations, actions, rewards and flags as ``num_envs`` :class:`CrowdNavEnv` (sub-env ``i``
    seeded ``seed + i``), with gymnasium's next-step autoreset: the step after an episode ended resets that
    sub-env (a new training case from its own stream) and returns its first observation with reward 0.
    ``reset(options={"phase": "test", "cases": [...]})`` starts given cases (one per sub-env).
    """

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, scenario: str = "simple", frame: str = "world",
                 action_type: str = "discrete", sim_config: SimConfig | None = None,
                 action_frame: str = "goal") -> None:
        from gymnasium.vector.utils import batch_space

        from crowd_sim_node.env import BatchCrowdSim

        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.single = CrowdNavEnv(scenario, frame, action_type, None, sim_config, action_frame)  # spaces, actions
        self.cfg, self.num_envs = self.single.cfg, num_envs
        self.batch = BatchCrowdSim(self.cfg, num_envs)
        self.single_observation_space = self.single.observation_space
        self.single_action_space = self.single.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._phase = ["train"] * num_envs
        self._case = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=bool)

    def _start(self, i: int, phase: str, case: int) -> None:
        self._phase[i], self._case[i] = phase, case
        self.batch.reset_episode(i, phase, int(case))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        from gymnasium.utils import seeding

        if seed is not None:
            self._rngs = [seeding.np_random(seed + i)[0] for i in range(self.num_envs)]
        options = dict(options or {})
        if "cases" in options:
            cases = list(options["cases"])
            if len(cases) != self.num_envs:
                raise ValueError(f"need {self.num_envs} case ids, got {len(cases)}")
            for i, case in enumerate(cases):
                self._start(i, options.get("phase", "test"), int(case))
        else:
            for i in range(self.num_envs):
                self._start(i, "train", int(self._rngs[i].integers(TRAIN_CASES)))
        self._autoreset[:] = False
        return self._observation(), {"phase": np.array(self._phase), "case": self._case.copy()}

    def step(self, actions):
        n = self.num_envs
        obs = self.batch.observe()
        velocity = np.zeros((n, 2))
        stepping = ~self._autoreset
        for i in np.flatnonzero(stepping):
            velocity[i] = self.single.velocity_of(actions[i], obs.robot[i])
        _, reward, _, info = self.batch.step(velocity, active=stepping)
        outcome = np.where(stepping, info.outcome, int(Outcome.RUNNING))
        terminated = (outcome == Outcome.SUCCESS) | (outcome == Outcome.COLLISION)
        truncated = outcome == Outcome.TIMEOUT
        for i in np.flatnonzero(self._autoreset):  # the step after an end: a new episode
            self._start(i, "train", int(self._rngs[i].integers(TRAIN_CASES)))
        self._autoreset = terminated | truncated
        infos = {"outcome": np.array([Outcome(int(o)).name.lower() for o in outcome]),
                 "time": np.where(stepping, info.time, 0.0), "min_separation": info.min_separation,
                 "discomfort": info.discomfort, "phase": np.array(self._phase), "case": self._case.copy()}
        return self._observation(), np.where(stepping, reward, 0.0), terminated, truncated, infos

    def _observation(self) -> dict[str, np.ndarray]:
        obs = self.batch.observe()
        robot, humans = obs.robot.copy(), obs.humans.copy()
        if self.single.frame == "goal":
            robot, humans = to_goal_frame(robot, humans)
        return {"robot": np.asarray(robot, np.float64), "humans": np.asarray(humans, np.float64)}


def register() -> None:
    """Register ``sg_dqn_nav/CrowdNav-v0`` with gymnasium (idempotent); ``gymnasium.make_vec(ENV_ID,
    num_envs=N, vectorization_mode="vector_entry_point")`` gives :class:`CrowdNavVectorEnv`."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="sg_dqn_nav.gym:CrowdNavEnv",
                           vector_entry_point="sg_dqn_nav.gym:CrowdNavVectorEnv")


register()
