"""The step every lookahead shares: K candidate actions from each state, one prediction of the humans for all (the
robot is invisible to them), the exact robot motion and the simulator's own reward (SG-DQN's rollout planner and
the value methods' one-step lookahead)."""
from __future__ import annotations

import torch

from crowd_sim_node.config import RewardConfig
from crowd_sim_node.frames import to_planning_frame
from crowd_sim_node.kinematics import HOLONOMIC, RobotKinematics
from crowd_sim_node.reward import compute_reward


def candidate_steps(robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor, next_humans: torch.Tensor,
                    velocities: torch.Tensor, reward_cfg: RewardConfig, time_step: float, input_frame: str,
                    kinematics: RobotKinematics = HOLONOMIC):
    """One step of K candidate actions from each of B planning-frame states, the humans' next state given (the robot
    is invisible: one prediction serves every candidate): the exact robot motion, the reward of each candidate, and
    each successor state in its own planning frame. What the SG-DQN planner and the value baselines' lookahead share.

    :param robot: (B, 9). :param humans: (B, N, 5). :param mask: (B, N) bool. :param next_humans: (B, N, 5) in the
        frame of s. :param velocities: (B, K, 2) candidate velocities in the frame of s, m/s, as the robot's
        ``kinematics`` move it (a unicycle robot's heading turns with them).
    :return: (reward (``compute_reward``'s result, (B, K) fields), successor robot (B * K, 9), humans (B * K, N, 5),
        mask (B * K, N)), the successors candidate-major within each state."""
    B, N = mask.shape
    K = velocities.shape[1]
    start = robot[:, None, 0:2].expand(B, K, 2)  # the robot's position in the frame of s
    velocities, heading = kinematics.follow(velocities, robot[:, None, 8].expand(B, K))
    end = start + velocities * time_step
    reward = compute_reward(
        start, end, robot[:, None, 5:7].expand(B, K, 2), robot[:, None, 4],
        humans[:, None, :, 0:2].expand(B, K, N, 2), next_humans[:, None, :, 0:2].expand(B, K, N, 2),
        humans[:, None, :, 4].expand(B, K, N), reward_cfg, human_mask=mask[:, None, :].expand(B, K, N))
    next_robot = robot[:, None, :].expand(B, K, robot.shape[-1]).clone()
    next_robot[..., 0:2] = end
    next_robot[..., 2:4] = velocities
    if kinematics.unicycle:
        next_robot[..., 8] = heading
    dim = next_humans.shape[-1]
    r2, h2 = to_planning_frame(next_robot.reshape(B * K, -1),
                               next_humans[:, None].expand(B, K, N, dim).reshape(B * K, N, dim), input_frame)
    return reward, r2, h2, mask.repeat_interleave(K, dim=0)
