"""What every learned policy's decision shares: TorchScript traces of the whole world-frame decision per crowd-size
bucket (:class:`TracedBuckets`) and the ``predict`` around them (:class:`TracedDecisionPolicy`)."""
from __future__ import annotations

import functools
import warnings

import numpy as np
import torch

from crowd_sim_node.frames import actions_to_world, to_planning_frame
from crowd_sim_node.kinematics import RobotKinematics

from .policy import EpisodeFrameTracker, validate_state


#: Crowd sizes with a prebuilt decision trace; a crowd of N humans runs in the smallest bucket >= N, padded
#: with masked humans (the simulator's 5 and 10 run unpadded). Larger crowds run eagerly.
DECISION_BUCKETS = (5, 10, 20, 50)


class TracedBuckets:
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
    of its crowd-size bucket (``self._plan_world``, a :class:`TracedBuckets`), and turn the chosen action of
    the float32 planning-frame table into a world-frame velocity. Subclasses set ``checkpoint`` (with its
    ``model_config`` and ``sim_config``), ``_plan_world``, ``batch_decision`` (the untraced decision on planning-frame
    batches, with ``plan_batch`` and ``input_frame``: what batched validation runs), ``planning_actions``,
    ``_actions_float64``, ``input_frame`` and ``name``."""

    _plan_world: TracedBuckets
    input_frame: str = "goal"
    last_action: int | None = None
    _episode: EpisodeFrameTracker | None = None

    @functools.cached_property
    def kinematics(self) -> RobotKinematics:
        """The robot the checkpoint was trained for (a unicycle's actions are relative to its heading); once, not
        per decision."""
        return RobotKinematics.of(self.checkpoint.sim_config)

    @property
    def episode_frame(self) -> EpisodeFrameTracker:
        """The episode frame every decision is made in (:class:`sg_dqn_nav.common.policy.EpisodeFrameTracker`); a
        model that does not read the heading gets its training's constant heading there."""
        if self._episode is None:
            ck = self.checkpoint
            heading = None if ck.model_config.use_heading else ck.sim_config.robot_theta
            self._episode = EpisodeFrameTracker(heading)
        return self._episode

    def reset(self) -> None:
        self.last_action = None
        self.episode_frame.reset()

    def planning_frame_batch(self, robot: np.ndarray, humans: np.ndarray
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
        velocity = actions_to_world(self._actions_float64[action], robot, self.input_frame, self.kinematics)
        return np.asarray(self.episode_frame.velocity_to_world(velocity), dtype=np.float64)
