"""How much does SG-DQN's learned environment model cost it? The same Q network planning with the true next crowd.

The robot is invisible to the humans, so their next state is the simulator's ORCA step from the current
state whatever the robot does. Each case runs twice with the same Q network and planner (d = 1, k = 10): once
with the checkpoint's learned environment model and once with an oracle that returns that true next state
(in the goal frame of the step, the new-goal rule's velocity reset included; the script prints how often
the oracle was exactly the observed next state).
Everything else (Q, reward estimate, top-k, Eq. 12) is the same code, so the difference in success and
navigation time is what the model's prediction error costs. Analysis, not a test: prints both rows.

    python benchmarks/oracle_env_model.py --model results/runs/.../selected_ckpt_9500.pt [--cases 300]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crowd_sim_node.env import CrowdSim, next_reach_count  # noqa: E402
from crowd_sim_node.frames import goal_frame_to_world, to_goal_frame  # noqa: E402
from crowd_sim_node.metrics import compute_metrics  # noqa: E402
from sg_dqn_nav.evaluate import run_episode  # noqa: E402
from sg_dqn_nav.methods.sg_dqn.planner import RolloutPlanner  # noqa: E402
from sg_dqn_nav.methods.sg_dqn.policy import SGDQNPolicy  # noqa: E402


def true_next_humans(sim: CrowdSim) -> np.ndarray:
    """The humans' next state (N, 5), world frame, as the simulator's next step will make it: its own ORCA step
    from the current state (RVO2 is given every position and velocity, so this extra call changes nothing),
    then the new-goal rule's velocity reset for whoever gets a new goal at the end of the step."""
    cfg, b = sim.cfg, sim._batch
    pos, goal, radius = b.human_pos[0], b.human_goal[0], b.human_radius[0]
    new_vel = np.array(b._orca[0].step_lists(pos.tolist(), b.human_vel[0].tolist(), goal.tolist(),
                                             radius.tolist())).reshape(-1, 2)
    next_pos = pos + new_vel * cfg.time_step
    if cfg.regoal and cfg.regoal_resets_velocity:
        at_goal = np.sqrt(((next_pos - goal) ** 2).sum(-1)) < radius
        new_vel[next_reach_count(b.reach_count[0], at_goal, cfg.regoal_count) >= cfg.regoal_steps] = 0.0
    return np.concatenate([next_pos, new_vel, radius[:, None]], -1)


class _OracleModel(torch.nn.Module):
    """Stands in for the environment model: the humans' true next state in the goal frame of the step."""

    def __init__(self) -> None:
        super().__init__()
        self.next_humans_goal_frame: torch.Tensor | None = None

    def forward(self, robot, humans, mask):
        return self.next_humans_goal_frame.expand(robot.shape[0], -1, -1)


class OraclePolicy:
    """SG-DQN's decision with the oracle model, reading the true next crowd from ``sim`` (the simulator the
    episode runs in); counts how often the oracle's prediction was the observed next state."""

    name = "sg_dqn_oracle_model"

    def __init__(self, learned: SGDQNPolicy, sim: CrowdSim) -> None:
        self.sim = sim
        self.actions = learned.planning_actions
        self.oracle = _OracleModel()
        # the learned policy's planner (Q network, reward, depth, width, discount) with the oracle as its model
        self.planner = RolloutPlanner(learned.planner.q_net, self.oracle, self.actions, learned.planner.reward,
                                      learned.planner.cfg)
        self.predicted: np.ndarray | None = None
        self.exact = self.checked = 0

    def reset(self) -> None:
        self.predicted = None

    @torch.no_grad()
    def predict(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        if self.predicted is not None:
            self.checked += 1
            self.exact += bool(np.allclose(humans, self.predicted, atol=1e-6))
        nxt = self.predicted = true_next_humans(self.sim)
        rg, hg = to_goal_frame(torch.as_tensor(robot, dtype=torch.float32)[None],
                               torch.as_tensor(humans, dtype=torch.float32)[None])
        _, next_goal = to_goal_frame(torch.as_tensor(robot, dtype=torch.float32)[None],
                                     torch.as_tensor(nxt, dtype=torch.float32)[None])
        self.oracle.next_humans_goal_frame = next_goal
        action = self.planner.plan(rg, hg, torch.ones(1, hg.shape[1], dtype=torch.bool))
        return goal_frame_to_world(self.actions[action].double().numpy(), robot[None])[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path, required=True, help="an sg_dqn checkpoint")
    parser.add_argument("--cases", type=int, default=300)
    parser.add_argument("--first-case", type=int, default=0)
    parser.add_argument("--phase", default="test")
    args = parser.parse_args()
    torch.set_num_threads(1)
    learned = SGDQNPolicy.from_file(args.model)
    cfg = learned.checkpoint.sim_config
    sim = CrowdSim(cfg)
    oracle = OraclePolicy(learned, sim)
    rows = {"learned model": [], "oracle (true next crowd)": []}
    for case in range(args.first_case, args.first_case + args.cases):
        rows["oracle (true next crowd)"].append(run_episode(sim, oracle, args.phase, case))
        rows["learned model"].append(run_episode(sim, learned, args.phase, case))
    print(f"{args.model} on {cfg.scenario}, {args.phase} cases {args.first_case}..{args.first_case + args.cases - 1}")
    print(f"  the oracle's next crowd was the observed one in {oracle.exact} of {oracle.checked} steps")
    for name, records in rows.items():
        m = compute_metrics(records, cfg.time_limit, cfg.time_step, 0.9, cfg.robot_v_pref)
        print(f"  {name:26s} success {m['success']:.3f}  collision {m['collision']:.3f}  nav time "
              f"{m['nav_time']:.2f} s  disc {m['disc_rate']:.3f}  return {m['avg_return']:.3f}")


if __name__ == "__main__":
    main()
