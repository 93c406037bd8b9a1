"""SG-DQN training: the paper's Algorithm 1 (deep Q-learning) with the environment model trained jointly.

Reads top to bottom like the algorithm: seed, simulator, Q network + target + environment model,
replay memory, epsilon-greedy rollouts with the online planner choosing the greedy actions, one
Double-DQN update of Q and one update of the environment model per minibatch, evaluation on the
validation cases and the target copy every C = 500 episodes, checkpoints.

Throughput (documented in docs/design.md): ``parallel_envs`` episodes are collected at once with the
batched simulator and one batched planner call per step; every finished episode is followed by
``updates_per_episode`` (50) minibatch updates, the paper's ratio of gradient steps to experience.
Collection drains at every validation point and target copy (500 episodes), so validation, the target copy and the checkpoint
happen at exact episode counts and a resumed run continues exactly.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import random
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import BatchCrowdSim, Outcome
from crowd_sim_node.frames import N_ACTIONS, action_table, goal_frame_to_world, to_goal_frame
from crowd_sim_node.metrics import compute_metrics, discounted_return_per_step

from .evaluate import run_batched_episodes
from .model import DuelingQNetwork, EnvironmentModel, ModelConfig
from .planner import PlannerConfig, RolloutPlanner
from .sgdqn import load_checkpoint, save_checkpoint


@dataclass
class TrainConfig:
    """Hyperparameters (design_decisions.md §3; paper §III-E; reference code @29957a2)."""

    scenario: str = "simple"
    """'simple' or 'complex'."""
    seed: int = 7
    """Seeds network initialisation, replay sampling and exploration (paper: 7, 17, ..., 57)."""
    episodes: int = 10000
    """Training episodes (paper: 10000)."""
    replay_capacity: int = 100_000
    """Transitions kept in the replay memory (paper: 1e5)."""
    batch_size: int = 100
    """Minibatch size (code: 100)."""
    updates_per_episode: int = 50
    """Minibatch updates after each episode (paper: 50; the code's loop does 51)."""
    target_update_episodes: int = 500
    """Target network copy period C, episodes (paper: 500)."""
    epsilon_start: float = 0.5
    epsilon_end: float = 0.1
    epsilon_decay_episodes: int = 4000
    """Linear decay length (code: 4000; paper text: 5000)."""
    learning_rate: float = 5e-4
    """Adam, for Q and for the environment model (paper: 0.0005)."""
    gamma: float = 0.9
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
    """Depth of the planner that chooses the greedy actions during training (paper: d = 1)."""
    planning_width: int = 10
    """Width k of that planner (paper: 10)."""
    val_interval: int = 500
    """Validate, checkpoint (and copy the target) every this many episodes."""
    val_cases: int = 100
    """Validation cases 0..val_cases-1 (paper: 100)."""
    parallel_envs: int = 4
    """Episodes collected at once with the batched simulator (1 = the paper's sequential loop)."""
    threads: int = 1
    """torch intra-op threads (on 2 cores, 1 thread per run was fastest; run two trainings in parallel)."""
    attention_hidden: int = 0
    """Attention FCN hidden size (0 = linear, the original GAT form); see ModelConfig."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------------------------------
# Replay memory: transitions already transformed into the goal frame, as float32 tensors.
# ---------------------------------------------------------------------------------------------------
class ReplayMemory:
    FIELDS = ("robot", "humans", "mask", "action", "reward", "next_robot", "next_humans", "next_mask",
              "done", "pred_target")

    def __init__(self, capacity: int, n_humans: int) -> None:
        self.capacity, self.size, self.pos = capacity, 0, 0
        self.robot = torch.zeros(capacity, 9)
        self.humans = torch.zeros(capacity, n_humans, 5)
        self.mask = torch.zeros(capacity, n_humans, dtype=torch.bool)
        self.action = torch.zeros(capacity, dtype=torch.long)
        self.reward = torch.zeros(capacity)
        self.next_robot = torch.zeros(capacity, 9)
        self.next_humans = torch.zeros(capacity, n_humans, 5)
        self.next_mask = torch.zeros(capacity, n_humans, dtype=torch.bool)
        self.done = torch.zeros(capacity)
        self.pred_target = torch.zeros(capacity, n_humans, 5)
        """The humans at t+1 in the goal frame of t: what the environment model must predict."""
        self.next_target_q = torch.zeros(capacity, N_ACTIONS)
        """Q_target(s', .) per transition, cached: the target network changes only every C episodes, so
        its values are computed once per transition and copy (:meth:`sync_target_q`), not per minibatch."""
        self.target_stale = torch.ones(capacity, dtype=torch.bool)

    def add(self, world_robot: np.ndarray, world_humans: np.ndarray, action: np.ndarray, reward: np.ndarray,
            next_world_robot: np.ndarray, next_world_humans: np.ndarray, done: np.ndarray,
            mask: np.ndarray | None = None, next_mask: np.ndarray | None = None) -> None:
        """Add a batch of world-frame transitions: robot (B, 9), humans (B, N, 5), action (B,), ..."""
        n = world_robot.shape[0]
        r, h = to_goal_frame(world_robot, world_humans)
        r2, h2 = to_goal_frame(next_world_robot, next_world_humans)
        _, target = to_goal_frame(world_robot, next_world_humans)
        mask = np.ones(world_humans.shape[:2], bool) if mask is None else mask
        next_mask = mask if next_mask is None else next_mask
        idx = (self.pos + np.arange(n)) % self.capacity
        t = torch.as_tensor
        self.robot[idx] = t(r, dtype=torch.float32)
        self.humans[idx] = t(h, dtype=torch.float32)
        self.mask[idx] = t(mask)
        self.action[idx] = t(action, dtype=torch.long)
        self.reward[idx] = t(reward, dtype=torch.float32)
        self.next_robot[idx] = t(r2, dtype=torch.float32)
        self.next_humans[idx] = t(h2, dtype=torch.float32)
        self.next_mask[idx] = t(next_mask)
        self.done[idx] = t(done, dtype=torch.float32)
        self.pred_target[idx] = t(target, dtype=torch.float32)
        self.target_stale[idx] = True
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    CACHE_FIELDS = ("next_target_q", "target_stale")

    def sample(self, batch_size: int) -> dict[str, torch.Tensor]:
        """A uniform minibatch: every field, plus ``next_target_q`` (valid after :meth:`sync_target_q`)."""
        idx = torch.randint(0, self.size, (batch_size,))
        return {f: getattr(self, f)[idx] for f in self.FIELDS + ("next_target_q",)}

    def invalidate_target_q(self) -> None:
        """The target network changed: every cached Q_target(s', .) must be recomputed."""
        self.target_stale[:] = True

    @torch.no_grad()
    def sync_target_q(self, target_net: DuelingQNetwork, chunk: int = 4096) -> None:
        """Compute Q_target(s', .) for the transitions added (or invalidated) since the last call."""
        stale = torch.nonzero(self.target_stale[: self.size]).squeeze(1)
        for start in range(0, len(stale), chunk):
            i = stale[start:start + chunk]
            self.next_target_q[i] = target_net(self.next_robot[i], self.next_humans[i], self.next_mask[i])
        self.target_stale[stale] = False

    def state_dict(self) -> dict:
        return {"size": self.size, "pos": self.pos,
                **{f: getattr(self, f)[: self.size].clone() for f in self.FIELDS + self.CACHE_FIELDS}}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.pos = state["size"], state["pos"]
        for f in self.FIELDS + self.CACHE_FIELDS:
            getattr(self, f)[: self.size] = state[f]


# ---------------------------------------------------------------------------------------------------
# The two updates of one minibatch
# ---------------------------------------------------------------------------------------------------
def td_loss(q_net: DuelingQNetwork, target_net: DuelingQNetwork | None, batch: dict[str, torch.Tensor],
            step_discount: float, double_dqn: bool) -> torch.Tensor:
    """mean (y - Q(s, a))^2 with y = r + gamma (1 - done) Q'(s', a'); a' = argmax Q(s', .) (Double DQN) or
    argmax Q'(s', .). Q'(s', .) is ``batch["next_target_q"]`` when ``target_net`` is None (the cache)."""
    q_sa = q_net(batch["robot"], batch["humans"], batch["mask"]).gather(1, batch["action"][:, None]).squeeze(1)
    with torch.no_grad():
        if target_net is None:
            next_target = batch["next_target_q"]
        else:
            next_target = target_net(batch["next_robot"], batch["next_humans"], batch["next_mask"])
        if double_dqn:
            next_online = q_net(batch["next_robot"], batch["next_humans"], batch["next_mask"])
            next_value = next_target.gather(1, next_online.argmax(1, keepdim=True)).squeeze(1)
        else:
            next_value = next_target.max(1).values
        td_target = batch["reward"] + step_discount * (1.0 - batch["done"]) * next_value
    return torch.mean((td_target - q_sa) ** 2)


def model_loss(env_model: EnvironmentModel, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """MSE between predicted and real next human states (goal frame of t), padding excluded."""
    pred = env_model(batch["robot"], batch["humans"], batch["mask"])
    err = (pred - batch["pred_target"]) ** 2
    m = batch["mask"][..., None].float()
    return (err * m).sum() / (m.sum() * err.shape[-1]).clamp(min=1.0)


def td_update(q_net: DuelingQNetwork, target_net: DuelingQNetwork | None, optimizer: torch.optim.Optimizer,
              batch: dict[str, torch.Tensor], step_discount: float, double_dqn: bool) -> float:
    """One Q step on :func:`td_loss`; returns the loss."""
    loss = td_loss(q_net, target_net, batch, step_discount, double_dqn)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return loss.item()


def joint_update(q_net: DuelingQNetwork, env_model: EnvironmentModel, optimizer: torch.optim.Optimizer,
                 batch: dict[str, torch.Tensor], step_discount: float, double_dqn: bool) -> tuple[float, float]:
    """One Q step and one environment-model step on the same minibatch, with cached target values.

    The two networks share no parameters, so one backward of the summed losses and one Adam step over
    both parameter sets give exactly the two separate updates (Adam is per parameter), at less overhead.
    """
    q_l = td_loss(q_net, None, batch, step_discount, double_dqn)
    m_l = model_loss(env_model, batch)
    optimizer.zero_grad(set_to_none=True)
    (q_l + m_l).backward()
    optimizer.step()
    return q_l.item(), m_l.item()


def epsilon_at(cfg: TrainConfig, episode: int) -> float:
    frac = min(1.0, episode / max(1, cfg.epsilon_decay_episodes))
    return cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)


def make_batch_policy(planner: RolloutPlanner, actions_goal: torch.Tensor):
    """World-frame batched policy for validation: (robot (B, 9), humans (B, N, 5)) -> (B, 2)."""
    def policy(robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        rg, hg = to_goal_frame(torch.as_tensor(robot, dtype=torch.float32), torch.as_tensor(humans, dtype=torch.float32))
        a = planner.plan(rg, hg, torch.ones(hg.shape[:2], dtype=torch.bool))
        return goal_frame_to_world(actions_goal[a].double().numpy(), robot)
    return policy


# ---------------------------------------------------------------------------------------------------
# Algorithm 1
# ---------------------------------------------------------------------------------------------------
def train(cfg: TrainConfig, out: str | Path, resume: bool = False, progress: bool = True,
          sim_cfg: SimConfig | None = None, prefill=None) -> Path:
    """Train SG-DQN; returns the path of the best checkpoint (``out/best.pt``).

    :param prefill: optional callable(memory) that fills the replay memory before training (bags).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    random.seed(cfg.seed)
    np.random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    explore_rng = np.random.default_rng(cfg.seed)

    sim_cfg = sim_cfg or SimConfig.for_scenario(cfg.scenario)
    step_discount = cfg.gamma ** (sim_cfg.time_step * sim_cfg.robot_v_pref)
    model_cfg = ModelConfig(attention_hidden=cfg.attention_hidden)
    q_net, target_net, env_model = DuelingQNetwork(model_cfg), DuelingQNetwork(model_cfg), EnvironmentModel(model_cfg)
    target_net.load_state_dict(q_net.state_dict())
    target_net.requires_grad_(False)
    # One Adam over both networks = Adam for Q and Adam for the model with the same lr (it is per parameter).
    optimizer = torch.optim.Adam([*q_net.parameters(), *env_model.parameters()], lr=cfg.learning_rate, fused=True)
    memory = ReplayMemory(cfg.replay_capacity, sim_cfg.human_num)
    actions_goal = torch.as_tensor(action_table(sim_cfg.robot_v_pref), dtype=torch.float32)
    planner = RolloutPlanner(q_net, env_model, actions_goal, sim_cfg.reward,
                             PlannerConfig(depth=cfg.planning_depth, width=cfg.planning_width,
                                           discount=step_discount, time_step=sim_cfg.time_step))
    sims = BatchCrowdSim(sim_cfg, cfg.parallel_envs)
    episodes_done, best, elapsed_before = 0, None, 0.0
    history: list[dict] = []
    val_history: list[dict] = []

    state_path = out / "train_state.pt"
    if resume and state_path.exists():
        st = torch.load(state_path, map_location="cpu", weights_only=False)
        if "optimizer" not in st:
            raise ValueError(f"--resume: {state_path} was written by an older sg_dqn_nav (separate Q and model "
                             f"optimizers); it cannot continue exactly: start a new --out folder")
        if st["train_config"] != cfg.to_dict():
            raise ValueError(f"--resume: {state_path} was written with a different config: {st['train_config']}")
        q_net.load_state_dict(st["q_net"]); target_net.load_state_dict(st["target_net"])
        env_model.load_state_dict(st["env_model"])
        optimizer.load_state_dict(st["optimizer"])
        memory.load_state_dict(st["memory"])
        torch.set_rng_state(st["torch_rng"]); np.random.set_state(st["np_rng"]); random.setstate(st["py_rng"])
        explore_rng.bit_generator.state = st["explore_rng"]
        episodes_done, best, elapsed_before = st["episodes_done"], st["best"], st["elapsed"]
        history, val_history = st["history"], st["val_history"]
    elif prefill is not None:
        prefill(memory)
    write_logs(out, history, val_history)
    (out / "config.json").write_text(json.dumps({"train": cfg.to_dict(), "sim": sim_cfg.to_dict(),
                                                 "model": model_cfg.to_dict()}, indent=2))

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=cfg.episodes, initial=episodes_done, unit="ep", dynamic_ncols=True,
                   desc=f"train {cfg.scenario} seed {cfg.seed}")
    t_start = time.perf_counter()
    started = episodes_done
    slot_episode = np.full(cfg.parallel_envs, -1)
    ep_rewards: list[list[float]] = [[] for _ in range(cfg.parallel_envs)]
    ep_discomfort = np.zeros(cfg.parallel_envs, dtype=np.int64)
    losses: list[tuple[float, float]] = []

    def validate_and_checkpoint() -> None:
        nonlocal best
        q_net.eval(); env_model.eval()
        records = run_batched_episodes(make_batch_policy(planner, actions_goal), sim_cfg, "val",
                                       list(range(cfg.val_cases)))
        q_net.train(); env_model.train()
        metrics = compute_metrics(records, sim_cfg.time_limit, sim_cfg.time_step, cfg.gamma, sim_cfg.robot_v_pref)
        metrics.pop("run_time_ms")
        metrics["episode"] = episodes_done
        val_history.append(metrics)
        info = {"episodes": episodes_done, "seed": cfg.seed, "val": metrics, "train_config": cfg.to_dict(),
                "wall_time_s": elapsed_before + time.perf_counter() - t_start}
        save_checkpoint(out / "last.pt", q_net, env_model, sim_cfg, info)
        # every validation point is kept (364 KB each): `sg-dqn-nav select` re-validates them on more cases
        shutil.copyfile(out / "last.pt", out / f"ckpt_{episodes_done}.pt")
        score = (metrics["success"], metrics["avg_return"])
        if best is None or score > tuple(best["score"]):
            best = {"score": list(score), "episode": episodes_done, "val": metrics}
            save_checkpoint(out / "best.pt", q_net, env_model, sim_cfg, dict(info, selected_as_best=True))
        torch.save({
            "train_config": cfg.to_dict(), "q_net": q_net.state_dict(), "target_net": target_net.state_dict(),
            "env_model": env_model.state_dict(), "optimizer": optimizer.state_dict(),
            "memory": memory.state_dict(), "torch_rng": torch.get_rng_state(), "np_rng": np.random.get_state(),
            "py_rng": random.getstate(), "explore_rng": explore_rng.bit_generator.state,
            "episodes_done": episodes_done, "best": best, "elapsed": info["wall_time_s"],
            "history": history, "val_history": val_history,
        }, state_path.with_suffix(".tmp"))
        state_path.with_suffix(".tmp").replace(state_path)
        write_logs(out, history, val_history)
        log = bar.write if bar is not None else (lambda msg: print(msg, flush=True))
        log(f"episode {episodes_done}: val success {metrics['success']:.2f} collision "
            f"{metrics['collision']:.2f} nav {metrics['nav_time']:.2f}s return {metrics['avg_return']:.3f}")

    if episodes_done == 0 and not (resume and state_path.exists()):
        validate_and_checkpoint()  # the untrained network, episode 0 (reference code does the same)

    obs = sims.observe()
    while episodes_done < cfg.episodes:
        # collection drains at every validation point and every target copy, so both happen at exact counts
        block_end = min(cfg.episodes, (episodes_done // cfg.val_interval + 1) * cfg.val_interval,
                        (episodes_done // cfg.target_update_episodes + 1) * cfg.target_update_episodes)
        # ---- start episodes in free slots, up to the block boundary
        for slot in range(cfg.parallel_envs):
            if sims.done[slot] and started < block_end:
                sims.reset_episode(slot, "train", started)
                slot_episode[slot] = started
                ep_rewards[slot], ep_discomfort[slot] = [], 0
                started += 1
        live = ~sims.done
        obs = sims.observe()
        if live.any():
            # ---- epsilon-greedy over the planner's choice
            idx = np.flatnonzero(live)
            rg, hg = to_goal_frame(torch.as_tensor(obs.robot[idx], dtype=torch.float32),
                                   torch.as_tensor(obs.humans[idx], dtype=torch.float32))
            q_net.eval(); env_model.eval()
            greedy = planner.plan(rg, hg, torch.ones(hg.shape[:2], dtype=torch.bool)).numpy()
            q_net.train(); env_model.train()
            action = np.zeros(cfg.parallel_envs, dtype=np.int64)
            for j, slot in enumerate(idx):
                eps = epsilon_at(cfg, int(slot_episode[slot]))
                action[slot] = explore_rng.integers(81) if explore_rng.random() < eps else greedy[j]
            velocity = goal_frame_to_world(actions_goal[action].double().numpy(), obs.robot)
            next_obs, reward, done, info = sims.step(velocity, active=live)
            terminal = (info.outcome == Outcome.SUCCESS) | (info.outcome == Outcome.COLLISION)
            keep = live if cfg.terminal_transitions else (live & ~done)
            if keep.any():
                memory.add(obs.robot[keep], obs.humans[keep], action[keep], reward[keep],
                           next_obs.robot[keep], next_obs.humans[keep], terminal[keep])
            for slot in idx:
                ep_rewards[slot].append(float(reward[slot]))
                ep_discomfort[slot] += int(info.discomfort[slot])
            # ---- after every finished episode: 50 minibatch updates (Q, then the environment model)
            for slot in np.flatnonzero(done):
                episodes_done += 1
                q_losses, m_losses = [], []
                if memory.size >= cfg.batch_size:
                    memory.sync_target_q(target_net)
                    for _ in range(cfg.updates_per_episode):
                        q_l, m_l = joint_update(q_net, env_model, optimizer, memory.sample(cfg.batch_size),
                                                step_discount, cfg.double_dqn)
                        q_losses.append(q_l)
                        m_losses.append(m_l)
                outcome = Outcome(int(info.outcome[slot])).name.lower()
                rewards = ep_rewards[slot]
                history.append({
                    "episode": episodes_done, "case_id": int(slot_episode[slot]), "outcome": outcome,
                    "time": float(info.time[slot]), "total_reward": float(sum(rewards)),
                    "avg_return": discounted_return_per_step(rewards, step_discount),
                    "discomfort": int(ep_discomfort[slot]) / max(1, len(rewards)),
                    "epsilon": epsilon_at(cfg, int(slot_episode[slot])),
                    "q_loss": float(np.mean(q_losses)) if q_losses else math.nan,
                    "model_loss": float(np.mean(m_losses)) if m_losses else math.nan,
                    "wall_time_s": elapsed_before + time.perf_counter() - t_start,
                })
                recent = history[-100:]
                if bar is None and episodes_done % 100 == 0:
                    print(f"episode {episodes_done}: epsilon {history[-1]['epsilon']:.3f}, success (last 100) "
                          f"{sum(h['outcome'] == 'success' for h in recent) / len(recent):.2f}, q_loss "
                          f"{history[-1]['q_loss']:.4f}, {history[-1]['wall_time_s']:.0f} s", flush=True)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(eps=f"{history[-1]['epsilon']:.2f}",
                                    success=f"{sum(h['outcome'] == 'success' for h in recent) / len(recent):.2f}",
                                    loss=f"{history[-1]['q_loss']:.3f}")
        # ---- block boundary: every slot idle -> target copy, validation, checkpoint
        if sims.done.all() and started == block_end == episodes_done:
            if episodes_done % cfg.target_update_episodes == 0 or episodes_done == cfg.episodes:
                target_net.load_state_dict(q_net.state_dict())
                memory.invalidate_target_q()
            if episodes_done % cfg.val_interval == 0 or episodes_done == cfg.episodes:
                validate_and_checkpoint()
    if bar is not None:
        bar.close()
    plot_training_curves(out, history)
    return out / "best.pt"


# ---------------------------------------------------------------------------------------------------
# Logs and figures
# ---------------------------------------------------------------------------------------------------
def write_logs(out: Path, history: list[dict], val_history: list[dict]) -> None:
    if history:
        with open(out / "train_log.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(history[0].keys()))
            w.writeheader()
            w.writerows(history)
    (out / "val_log.json").write_text(json.dumps(val_history, indent=1))
    if len(history) >= 2:
        plot_training_curves(out, history)


def running_mean(x: np.ndarray, window: int = 100) -> np.ndarray:
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    n = np.minimum(np.arange(1, len(x) + 1), window)
    return (c[1:] - c[np.maximum(0, np.arange(1, len(x) + 1) - window)]) / n


def plot_training_curves(out: Path, history: list[dict]) -> Path | None:
    """The paper's Fig. 4: 100-episode running means of total reward, average return, navigation
    time (successful episodes) and discomfort frequency."""
    if not history:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = np.array([h["episode"] for h in history])
    success = np.array([h["outcome"] == "success" for h in history])
    nav = np.array([h["time"] if h["outcome"] == "success" else np.nan for h in history])
    nav_mean = np.array([np.nanmean(nav[max(0, i - 99): i + 1]) if success[max(0, i - 99): i + 1].any() else np.nan
                         for i in range(len(nav))])
    panels = [("total reward", running_mean([h["total_reward"] for h in history])),
              ("average return", running_mean([h["avg_return"] for h in history])),
              ("navigation time (s)", nav_mean),
              ("discomfort frequency", running_mean([h["discomfort"] for h in history]))]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.2))
    for ax, (title, y) in zip(axes, panels):
        ax.plot(ep, y)
        ax.set_title(title)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "training_curves.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main_train(policy: str, scenario: str, seed: int, out: str, episodes: int | None, resume: bool,
               overrides: dict | None = None, progress: bool = True, from_bags: str | None = None) -> Path:
    if policy not in ("sg_dqn",):
        raise ValueError(f"training is implemented for policy 'sg_dqn' (dueling_dqn = the same model at depth 0), "
                         f"got {policy!r}")
    cfg = TrainConfig(scenario=scenario, seed=seed, **(overrides or {}))
    if episodes is not None:
        cfg = dataclasses.replace(cfg, episodes=episodes)
    prefill = None
    if from_bags:
        from .bag_training import prefill_from_bags

        prefill = prefill_from_bags(from_bags, SimConfig.for_scenario(scenario), cfg.terminal_transitions)
    best = train(cfg, out, resume=resume, progress=progress, prefill=prefill)
    ck = load_checkpoint(best)
    print(f"best checkpoint {best} (episode {ck.meta['train_info'].get('episodes')}, "
          f"val {json.dumps(ck.meta['train_info'].get('val'))})")
    return best
