"""Training of every learned policy: the paper's Algorithm 1 (deep Q-learning), S seeds at once.

Reads top to bottom like the algorithm: seeds, simulator, the method's learner (``sg_dqn_nav.methods.make_learner``:
Q + target + environment model for SG-DQN, Q + target for the dueling DQN, V + target for the value methods), one
replay memory per seed, epsilon-greedy rollouts with the learner's greedy choice (SG-DQN: the online planner),
minibatch updates, the target copy every C = 500 episodes, validation and checkpoints every 500 episodes.

Seeds: ``train_seeds(cfg, seeds=[7, 17, ...])`` trains independent learners in one process, their parameters
stacked along a seed dimension, so that every forward, backward and optimizer step serves all seeds in one
batched call (per-operator overhead, not arithmetic, dominates at batch 100 on a CPU). Each seed has its own
initialisation, replay memory, sampling and exploration streams, target copies, validation, best checkpoint
and output folder, and trains exactly as it would alone (``train(cfg)`` is the one-seed form; tests check it).

Schedule (docs/design.md): collection in rounds of ``parallel_envs`` episodes per seed with the batched
simulator and one batched greedy call per step; after a round, ``updates_per_episode`` (50) minibatch updates
per collected episode, the paper's ratio of gradient steps to experience. Rounds stop at every validation
point and target copy, so both happen at exact episode counts and a resumed run continues exactly.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import BatchCrowdSim, Outcome
from crowd_sim_node.frames import N_ACTIONS, actions_to_world, to_planning_frame
from crowd_sim_node.metrics import EpisodeRecord, compute_metrics, discounted_return_per_step

from ..common.checkpoint import read_checkpoint
from ..common.learner import SeedStackLearner
from ..common.registry import LEARNED_POLICIES, method
from ..common.settings import upgrade_settings
from ..methods import make_learner
from ..tools.curves import plot_training_curves
from .config import TrainConfig, config_differences, with_added_settings

TRAIN_STATE_FORMAT = "sg_dqn_nav/train-state-2"


# ---------------------------------------------------------------------------------------------------
# Replay memory: one per seed, stored as (S, capacity, ...) float32 tensors in the planning frame.
# ---------------------------------------------------------------------------------------------------
class ReplayMemory:
    FIELDS = ("robot", "humans", "mask", "action", "reward", "next_robot", "next_humans", "next_mask",
              "done", "pred_target")
    CACHE_FIELDS = ("next_target_q", "target_stale")

    def __init__(self, capacity: int, n_humans: int, seeds: int = 1, target_width: int = N_ACTIONS,
                 input_frame: str = "goal") -> None:
        S = self.seeds = seeds
        self.input_frame = input_frame
        """Transitions are stored in its planning frame (``crowd_sim_node.frames.to_planning_frame``)."""
        self.capacity = capacity
        self.size = [0] * S
        self.pos = [0] * S
        self.robot = torch.zeros(S, capacity, 9)
        self.humans = torch.zeros(S, capacity, n_humans, 5)
        self.mask = torch.zeros(S, capacity, n_humans, dtype=torch.bool)
        self.action = torch.zeros(S, capacity, dtype=torch.long)
        self.reward = torch.zeros(S, capacity)
        self.next_robot = torch.zeros(S, capacity, 9)
        self.next_humans = torch.zeros(S, capacity, n_humans, 5)
        self.next_mask = torch.zeros(S, capacity, n_humans, dtype=torch.bool)
        self.done = torch.zeros(S, capacity)
        self.pred_target = torch.zeros(S, capacity, n_humans, 5)
        """The humans at t+1 in the planning frame of t: what the environment model must predict."""
        self.next_target_q = torch.zeros(S, capacity, target_width)
        """Q_target(s', .) per transition (value learners: V_target(s'), width 1), cached: the target network
        changes only every C episodes, so its values are computed once per transition and copy
        (:meth:`sync_target_q`), not per minibatch."""
        self.target_stale = torch.ones(S, capacity, dtype=torch.bool)

    def add(self, world_robot: np.ndarray, world_humans: np.ndarray, action: np.ndarray, reward: np.ndarray,
            next_world_robot: np.ndarray, next_world_humans: np.ndarray, done: np.ndarray,
            mask: np.ndarray | None = None, next_mask: np.ndarray | None = None, seed: int = 0) -> None:
        """Add a batch of world-frame transitions to seed index ``seed``'s memory: robot (B, 9), humans
        (B, N, 5), action (B,), reward (B,), next robot/humans, done (B,)."""
        n = world_robot.shape[0]
        if n == 0:
            return
        frame = self.input_frame
        r, h = to_planning_frame(world_robot, world_humans, frame)
        r2, h2 = to_planning_frame(next_world_robot, next_world_humans, frame)
        _, target = to_planning_frame(world_robot, next_world_humans, frame)
        mask = np.ones(world_humans.shape[:2], bool) if mask is None else mask
        next_mask = mask if next_mask is None else next_mask
        idx = torch.as_tensor((self.pos[seed] + np.arange(n)) % self.capacity)
        t = torch.as_tensor
        s = seed
        self.robot[s, idx] = t(r, dtype=torch.float32)
        self.humans[s, idx] = t(h, dtype=torch.float32)
        self.mask[s, idx] = t(mask)
        self.action[s, idx] = t(action, dtype=torch.long)
        self.reward[s, idx] = t(reward, dtype=torch.float32)
        self.next_robot[s, idx] = t(r2, dtype=torch.float32)
        self.next_humans[s, idx] = t(h2, dtype=torch.float32)
        self.next_mask[s, idx] = t(next_mask)
        self.done[s, idx] = t(done, dtype=torch.float32)
        self.pred_target[s, idx] = t(target, dtype=torch.float32)
        self.target_stale[s, idx] = True
        self.pos[s] = int((self.pos[s] + n) % self.capacity)
        self.size[s] = int(min(self.size[s] + n, self.capacity))

    def sample(self, batch_size: int, generators: list[torch.Generator], active: list[bool]) -> dict[str, torch.Tensor]:
        """A uniform minibatch per active seed, every field as (S, batch_size, ...) plus ``next_target_q``
        (valid after :meth:`sync_target_q`). Inactive seeds draw nothing from their generator (their rows
        are filler), so a seed samples exactly what it would sample alone."""
        idx = torch.zeros(self.seeds, batch_size, dtype=torch.long)
        for s in range(self.seeds):
            if active[s]:
                idx[s] = torch.randint(0, self.size[s], (batch_size,), generator=generators[s])
        return self.gather(idx)

    def gather(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        """The transitions at ``idx`` (S, B) (row s indexes seed s's memory), every field as (S, B, ...) plus
        ``next_target_q``."""
        rows = torch.arange(self.seeds)[:, None]
        return {f: getattr(self, f)[rows, idx] for f in self.FIELDS + ("next_target_q",)}

    def shuffled_batches(self, batch_size: int, count: int, generators: list[torch.Generator], active: list[bool]):
        """``count`` minibatches as the reference's shuffled DataLoader gives one episode's updates: per active seed
        one permutation of its memory, cut into consecutive slices (no transition twice). Yields (batch, which
        seeds take part): a seed whose memory holds fewer full slices sits the later ones out (the reference's
        loop ends early then; its last, partial batch is not used)."""
        orders = [torch.randperm(self.size[s], generator=generators[s]) if active[s] else None
                  for s in range(self.seeds)]
        for k in range(count):
            idx = torch.zeros(self.seeds, batch_size, dtype=torch.long)
            takes = []
            for s, order in enumerate(orders):
                takes.append(order is not None and (k + 1) * batch_size <= len(order))
                if takes[-1]:
                    idx[s] = order[k * batch_size:(k + 1) * batch_size]
            yield self.gather(idx), takes

    def invalidate_target_q(self) -> None:
        """The target networks changed: every cached Q_target(s', .) must be recomputed."""
        self.target_stale[:] = True

    @torch.no_grad()
    def sync_target_q(self, learner: SeedStackLearner, chunk: int = 4096) -> None:
        """Compute Q_target(s', .) for the transitions added (or invalidated) since the last call, all seeds
        in one batched call per chunk (seeds with fewer stale entries are padded; padding is not written)."""
        if self.next_target_q.shape[-1] == 0:  # a learner that caches nothing (SeedStackLearner.target_width)
            return
        stale = [torch.nonzero(self.target_stale[s, : self.size[s]]).squeeze(1) for s in range(self.seeds)]
        longest = max(len(x) for x in stale)
        rows = torch.arange(self.seeds)[:, None]
        for start in range(0, longest, chunk):
            parts = [x[start:start + chunk] for x in stale]
            width = max(len(x) for x in parts)
            idx = torch.zeros(self.seeds, width, dtype=torch.long)
            for s, x in enumerate(parts):
                idx[s, : len(x)] = x
            values = learner.target_values(self.next_robot[rows, idx], self.next_humans[rows, idx],
                                           self.next_mask[rows, idx])
            for s, x in enumerate(parts):
                self.next_target_q[s, x] = values[s, : len(x)]
        for s in range(self.seeds):
            self.target_stale[s, : self.size[s]] = False

    def seed_state_dict(self, s: int) -> dict:
        n = self.size[s]
        return {"size": n, "pos": self.pos[s],
                **{f: getattr(self, f)[s, :n].clone() for f in self.FIELDS + self.CACHE_FIELDS}}

    def load_seed_state_dict(self, s: int, state: dict) -> None:
        self.size[s], self.pos[s] = state["size"], state["pos"]
        for f in self.FIELDS + self.CACHE_FIELDS:
            getattr(self, f)[s, : state["size"]] = state[f]


def epsilon_at(cfg: TrainConfig, episode: int) -> float:
    frac = min(1.0, episode / max(1, cfg.epsilon_decay_episodes))
    return cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)


def _planning_frame_stacks(robot: np.ndarray, humans: np.ndarray, S: int, input_frame: str
                           ) -> tuple[torch.Tensor, torch.Tensor]:
    """World-frame (S * X, ...) arrays -> planning-frame float32 tensors (S, X, ...)."""
    rg, hg = to_planning_frame(torch.as_tensor(robot, dtype=torch.float32),
                               torch.as_tensor(humans, dtype=torch.float32), input_frame)
    return rg.reshape(S, -1, rg.shape[-1]), hg.reshape(S, -1, *hg.shape[1:])


def validate_seeds(learner: SeedStackLearner, sim_cfg: SimConfig, phase: str,
                   case_ids: list[int]) -> list[list[EpisodeRecord]]:
    """Every seed's greedy policy on the same cases, all S x len(case_ids) episodes in one batched simulator
    (each step one greedy call for all of them); returns the records per seed."""
    S, V = learner.seeds, len(case_ids)
    sims = BatchCrowdSim(sim_cfg, S * V)
    for s in range(S):
        for i, case in enumerate(case_ids):
            sims.reset_episode(s * V + i, phase, case)
    rewards: list[list[float]] = [[] for _ in range(S * V)]
    discomfort = np.zeros(S * V, dtype=np.int64)
    outcome = np.zeros(S * V, dtype=np.int64)
    end_time = np.zeros(S * V)
    while not sims.done.all():
        obs = sims.observe()
        actions = learner.greedy(*_planning_frame_stacks(obs.robot, obs.humans, S, learner.input_frame)).reshape(-1)
        live = ~sims.done
        velocity = actions_to_world(learner.planning_actions[actions].double().numpy(), obs.robot,
                                    learner.input_frame, learner.kinematics)
        _, reward, done, info = sims.step(velocity, active=live)
        for b in np.flatnonzero(live):
            rewards[b].append(float(reward[b]))
        discomfort += info.discomfort
        outcome = np.where(done, info.outcome, outcome)
        end_time = np.where(done, info.time, end_time)
    return [[EpisodeRecord(case_id=int(c), outcome=Outcome(int(outcome[s * V + i])).name.lower(),
                           time=float(end_time[s * V + i]), rewards=rewards[s * V + i],
                           discomfort_steps=int(discomfort[s * V + i])) for i, c in enumerate(case_ids)]
            for s in range(S)]


# ---------------------------------------------------------------------------------------------------
# Algorithm 1, for S seeds at once
# ---------------------------------------------------------------------------------------------------
class _SeedRun:
    """One seed's bookkeeping: its folder, streams, logs and best validation."""

    def __init__(self, cfg: TrainConfig, out: Path) -> None:
        self.cfg, self.out = cfg, out
        self.sample_rng = torch.Generator().manual_seed(cfg.seed)
        self.explore_rng = np.random.default_rng(cfg.seed)
        self.history: list[dict] = []
        self.val_history: list[dict] = []
        self.best: dict | None = None


@dataclass
class _Round:
    """What one collection round gathered, per slot (seed s, episode j at slot s * P + j)."""

    rewards: list[list[float]]
    discomfort: np.ndarray
    outcome: np.ndarray
    time: np.ndarray
    epsilon: list[float]


class SeedGroupTrainer:
    """Algorithm 1 for S seeds at once; :meth:`run` is the loop, the other methods its steps."""

    def __init__(self, cfg: TrainConfig, seeds: list[int], outs: list[str | Path], sim_cfg: SimConfig | None,
                 progress: bool, timings: dict) -> None:
        if len(seeds) != len(outs) or not seeds or len(set(seeds)) != len(seeds):
            raise ValueError(f"need one output folder per seed and distinct seeds, got seeds {seeds} and "
                             f"{len(outs)} folders")
        self.cfg, self.S, self.P = cfg, len(seeds), cfg.parallel_envs
        self.runs = [_SeedRun(dataclasses.replace(cfg, seed=seed), Path(out)) for seed, out in zip(seeds, outs)]
        for run in self.runs:
            run.out.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(cfg.threads)
        self.sim_cfg = sim_cfg or cfg.sim_config()
        self.learner = make_learner(cfg.policy, cfg, self.sim_cfg, seeds)
        self.memory = ReplayMemory(cfg.replay_capacity, self.sim_cfg.human_num, self.S, self.learner.target_width,
                                   cfg.input_frame)
        self.sims = BatchCrowdSim(self.sim_cfg, self.S * self.P)
        self.episodes_done, self.elapsed_before, self.cpu_before = 0, 0.0, 0.0
        self.timings = timings
        for key in ("collect_s", "update_s", "validate_s"):
            timings.setdefault(key, 0.0)
        self.bar = None
        if progress:
            from tqdm import tqdm
            self.bar = tqdm(total=cfg.episodes, unit="ep", dynamic_ncols=True,
                            desc=f"train {cfg.policy} {cfg.scenario} seeds {','.join(map(str, seeds))}")
        self.log = self.bar.write if self.bar is not None else (lambda msg: print(msg, flush=True))
        self.t_start, self.cpu_start = time.perf_counter(), time.process_time()

    def wall_time(self) -> float:
        """Seconds of wall clock the run has trained, over every process that trained it (resumed runs)."""
        return self.elapsed_before + time.perf_counter() - self.t_start

    def cpu_time(self) -> float:
        """CPU seconds the training processes have used (all threads; NaN once resumed from a state that did not
        count them): what two runs that shared the cores unevenly compare by."""
        return self.cpu_before + time.process_time() - self.cpu_start

    # ------------------------------------------------------------------------------- the loop
    def run(self, resume: bool, prefill) -> list[Path]:
        cfg = self.cfg
        restored = resume and self.restore()
        if not restored and prefill is not None:
            prefill(self.memory)
        self.write_configs()
        if not restored:  # (a state saved at episode 0 was saved by this validation: not again)
            self.validate_and_checkpoint()  # the untrained networks, episode 0 (reference code does the same)
        while self.episodes_done < cfg.episodes:
            # A round ends at the next validation point, target copy or the end, so both happen at exact counts.
            boundary = min(cfg.episodes, (self.episodes_done // cfg.val_interval + 1) * cfg.val_interval,
                           (self.episodes_done // cfg.target_update_episodes + 1) * cfg.target_update_episodes)
            n = min(self.P, boundary - self.episodes_done)
            collected = self.collect_round(n)      # n epsilon-greedy episodes per seed into its replay memory
            losses, active = self.update_round(n)  # 50 minibatch updates per collected episode, all seeds at once
            self.log_round(n, collected, losses, active)
            self.episodes_done += n
            if self.episodes_done % cfg.target_update_episodes == 0 or self.episodes_done == cfg.episodes:
                self.learner.copy_target()
                self.memory.invalidate_target_q()
            if self.episodes_done % cfg.val_interval == 0 or self.episodes_done == cfg.episodes:
                self.validate_and_checkpoint()
        if self.bar is not None:
            self.bar.close()
        for run in self.runs:
            plot_training_curves(run.out, run.history)
        return [run.out / "best.pt" for run in self.runs]

    # ------------------------------------------------------------------------------- its steps
    def collect_round(self, n: int) -> _Round:
        """n episodes per seed (train cases episodes_done .. + n - 1, the same for every seed), every
        live episode of every seed stepped together, one greedy call per step."""
        t0 = time.perf_counter()
        S, P, sims, learner, cfg = self.S, self.P, self.sims, self.learner, self.cfg
        for s in range(S):
            for j in range(n):
                sims.reset_episode(s * P + j, "train", self.episodes_done + j)
        got = _Round([[] for _ in range(S * P)], np.zeros(S * P, dtype=np.int64), np.zeros(S * P, dtype=np.int64),
                     np.zeros(S * P), [epsilon_at(cfg, self.episodes_done + j) for j in range(P)])
        while not sims.done.all():
            obs = sims.observe()
            live = ~sims.done
            greedy = learner.greedy(*_planning_frame_stacks(obs.robot, obs.humans, S, learner.input_frame)).numpy()
            action = np.zeros(S * P, dtype=np.int64)
            for s, run in enumerate(self.runs):  # epsilon-greedy, each seed with its own stream, slots in order
                for j in range(P):
                    b = s * P + j
                    if live[b]:
                        explore = run.explore_rng.random() < got.epsilon[j]
                        action[b] = run.explore_rng.integers(N_ACTIONS) if explore else greedy[s, j]
            velocity = actions_to_world(learner.planning_actions[action].double().numpy(), obs.robot,
                                        learner.input_frame, learner.kinematics)
            next_obs, reward, done, info = sims.step(velocity, active=live)
            terminal = (info.outcome == Outcome.SUCCESS) | (info.outcome == Outcome.COLLISION)
            keep = live if cfg.terminal_transitions else (live & ~done)
            for s in range(S):
                k = np.flatnonzero(keep[s * P:(s + 1) * P]) + s * P
                self.memory.add(obs.robot[k], obs.humans[k], action[k], reward[k], next_obs.robot[k],
                                next_obs.humans[k], terminal[k], seed=s)
            for b in np.flatnonzero(live):
                got.rewards[b].append(float(reward[b]))
            got.discomfort += info.discomfort
            got.outcome = np.where(done, info.outcome, got.outcome)
            got.time = np.where(done, info.time, got.time)
        self.timings["collect_s"] += time.perf_counter() - t0
        return got

    def update_round(self, n: int) -> tuple[torch.Tensor, list[bool]]:
        """The round's minibatch updates; a seed whose memory holds less than a batch skips them (as alone).
        Returns the losses (updates, S, 2) and which seeds updated."""
        t0 = time.perf_counter()
        cfg, S = self.cfg, self.S
        active = [self.memory.size[s] >= cfg.batch_size for s in range(S)]
        losses = torch.full((cfg.updates_per_episode * n, S, 2), math.nan)
        if any(active):
            self.memory.sync_target_q(self.learner)
            generators = [run.sample_rng for run in self.runs]
            for u, (batch, takes) in enumerate(self._minibatches(n, generators, active)):
                takes_t = torch.tensor(takes)
                losses[u] = self.learner.update(batch, takes_t)
                losses[u, ~takes_t] = math.nan
        self.timings["update_s"] += time.perf_counter() - t0
        return losses, active

    def _minibatches(self, n: int, generators: list[torch.Generator], active: list[bool]):
        """The round's ``updates_per_episode * n`` minibatches, each with the seeds that take part: uniform draws,
        or (``replay_sampling = 'shuffled'``) one shuffled pass of the memory per collected episode."""
        cfg = self.cfg
        if cfg.replay_sampling == "shuffled":
            for _ in range(n):
                yield from self.memory.shuffled_batches(cfg.batch_size, cfg.updates_per_episode, generators, active)
            return
        for _ in range(cfg.updates_per_episode * n):
            yield self.memory.sample(cfg.batch_size, generators, active), active

    def log_round(self, n: int, got: _Round, losses: torch.Tensor, active: list[bool]) -> None:
        cfg, P = self.cfg, self.P
        step_discount = self.learner.step_discount
        now, cpu = self.wall_time(), self.cpu_time()
        for s, run in enumerate(self.runs):
            for j in range(n):
                b, ep = s * P + j, self.episodes_done + j
                rewards = got.rewards[b]
                chunk = losses[j * cfg.updates_per_episode:(j + 1) * cfg.updates_per_episode, s]
                run.history.append({
                    "episode": ep + 1, "case_id": ep, "outcome": Outcome(int(got.outcome[b])).name.lower(),
                    "time": float(got.time[b]), "total_reward": float(sum(rewards)),
                    "avg_return": discounted_return_per_step(rewards, step_discount),
                    "discomfort": int(got.discomfort[b]) / max(1, len(rewards)),
                    "epsilon": got.epsilon[j],
                    # nanmean: a seed may sit some of an episode's updates out (shuffled sampling, a small memory).
                    "q_loss": float(chunk[:, 0].nanmean()) if active[s] else math.nan,
                    "model_loss": float(chunk[:, 1].nanmean()) if active[s] else math.nan,
                    "wall_time_s": now,
                    "cpu_time_s": cpu,
                })
        done = self.episodes_done + n
        if self.bar is not None:
            self.bar.update(n)
            recent = [h for run in self.runs for h in run.history[-100:]]
            self.bar.set_postfix(eps=f"{got.epsilon[n - 1]:.2f}",
                                 success=f"{sum(h['outcome'] == 'success' for h in recent) / len(recent):.2f}")
        elif done % 100 < n or done == cfg.episodes:
            for run in self.runs:
                recent = run.history[-100:]
                self.log(f"seed {run.cfg.seed} episode {done}: epsilon {recent[-1]['epsilon']:.3f}, success "
                         f"(last 100) {sum(h['outcome'] == 'success' for h in recent) / len(recent):.2f}, q_loss "
                         f"{recent[-1]['q_loss']:.4f}, {now:.0f} s")

    def validate_and_checkpoint(self) -> None:
        """Every seed on the validation cases (one batched simulator), then per seed: last.pt, ckpt_<episode>.pt,
        best.pt if better, train_state.pt (exact resume), logs."""
        t0 = time.perf_counter()
        cfg, sim_cfg, learner, episodes = self.cfg, self.sim_cfg, self.learner, self.episodes_done
        per_seed = validate_seeds(learner, sim_cfg, "val", list(range(cfg.val_cases)))
        # the run's clocks at this point, one reading for every seed's logs, checkpoint and state
        wall, cpu = self.wall_time(), self.cpu_time()
        for s, (run, records) in enumerate(zip(self.runs, per_seed)):
            metrics = compute_metrics(records, sim_cfg.time_limit, sim_cfg.time_step, cfg.gamma, sim_cfg.robot_v_pref)
            metrics.pop("run_time_ms")
            metrics["episode"] = episodes
            # what time to a validation level is read from (benchmarks/time_to_level.py)
            metrics["wall_time_s"], metrics["cpu_time_s"] = wall, cpu
            run.val_history.append(metrics)
            info = {"episodes": episodes, "seed": run.cfg.seed, "policy": cfg.policy, "val": metrics,
                    "train_config": run.cfg.to_dict(), "wall_time_s": wall}
            learner.save_seed_checkpoint(s, run.out / "last.pt", sim_cfg, info)
            # every validation point is kept (364 KB each): `sg-dqn-nav select` re-validates them on more cases
            shutil.copyfile(run.out / "last.pt", run.out / f"ckpt_{episodes}.pt")
            score = (metrics["success"], metrics["avg_return"])
            if run.best is None or score > tuple(run.best["score"]):
                run.best = {"score": list(score), "episode": episodes, "val": metrics}
                learner.save_seed_checkpoint(s, run.out / "best.pt", sim_cfg, dict(info, selected_as_best=True))
            tmp = run.out / "train_state.tmp"
            torch.save({
                "format": TRAIN_STATE_FORMAT, "train_config": run.cfg.to_dict(), "learner": learner.seed_state(s),
                "memory": self.memory.seed_state_dict(s), "sample_rng": run.sample_rng.get_state(),
                "explore_rng": run.explore_rng.bit_generator.state, "episodes_done": episodes,
                "best": run.best, "elapsed": wall, "cpu_elapsed": cpu,
                "history": run.history,
                "val_history": run.val_history,
            }, tmp)
            tmp.replace(run.out / "train_state.pt")
            write_logs(run.out, run.history, run.val_history)
            self.log(f"seed {run.cfg.seed} episode {episodes}: val success {metrics['success']:.2f} collision "
                     f"{metrics['collision']:.2f} nav {metrics['nav_time']:.2f}s return {metrics['avg_return']:.3f}")
        self.timings["validate_s"] += time.perf_counter() - t0

    def restore(self) -> bool:
        """Resume every seed from its train_state.pt; False if there is none (a fresh start)."""
        states = [run.out / "train_state.pt" for run in self.runs]
        present = [p.exists() for p in states]
        if not any(present):
            return False
        if not all(present):
            missing = [str(p) for p, ok in zip(states, present) if not ok]
            raise ValueError(f"--resume: the group's seeds must resume together; missing {missing}")
        done_counts = set()
        for s, (run, path) in enumerate(zip(self.runs, states)):
            st = torch.load(path, map_location="cpu", weights_only=False)
            if st.get("format") != TRAIN_STATE_FORMAT:
                raise ValueError(f"--resume: {path} was written by an older sg_dqn_nav (before the seed-batched "
                                 f"trainer); it cannot continue exactly: start a new --out folder")
            saved_cfg = with_added_settings(st["train_config"])
            if saved_cfg != run.cfg.to_dict():
                diff = ", ".join(config_differences(saved_cfg, run.cfg.to_dict()))
                raise ValueError(f"--resume: {path} was written with a different config ({diff}): resume with "
                                 "the same flags, or train into a new --out folder")
            self.learner.load_seed_state(s, st["learner"])
            self.memory.load_seed_state_dict(s, st["memory"])
            run.sample_rng.set_state(st["sample_rng"])
            run.explore_rng.bit_generator.state = st["explore_rng"]
            run.best, run.history, run.val_history = st["best"], st["history"], st["val_history"]
            done_counts.add(st["episodes_done"])
            self.elapsed_before = max(self.elapsed_before, st["elapsed"])
            # a state saved before CPU time was counted makes it unknown (NaN) for the rest of the run
            cpu = st.get("cpu_elapsed", math.nan)
            self.cpu_before = math.nan if math.isnan(cpu) or math.isnan(self.cpu_before) else max(self.cpu_before, cpu)
        if len(done_counts) != 1:
            raise ValueError(f"--resume: the seeds' states are at different episodes {sorted(done_counts)}")
        self.episodes_done = done_counts.pop()
        if self.bar is not None:
            self.bar.update(self.episodes_done)
        return True

    def write_configs(self) -> None:
        for run in self.runs:
            write_logs(run.out, run.history, run.val_history)
            (run.out / "config.json").write_text(json.dumps({"train": run.cfg.to_dict(), "sim": self.sim_cfg.to_dict(),
                                                             "model": self.learner.model_cfg.to_dict()}, indent=2))


def train_seeds(cfg: TrainConfig, seeds: list[int], outs: list[str | Path], resume: bool = False,
                progress: bool = True, sim_cfg: SimConfig | None = None, prefill=None,
                timings: dict | None = None) -> list[Path]:
    """Train ``cfg.policy`` for every seed in ``seeds`` at once, seed ``seeds[i]`` into ``outs[i]``; returns
    each seed's best checkpoint (``outs[i]/best.pt``).

    :param resume: continue exactly from every ``outs[i]/train_state.pt`` (a fresh start if there is none).
    :param prefill: optional callable(memory) that fills the replay memories before training (bags).
    :param timings: if given, receives the wall time (s) spent in collection, updates and validation.
    """
    trainer = SeedGroupTrainer(cfg, seeds, outs, sim_cfg, progress, {} if timings is None else timings)
    return trainer.run(resume, prefill)


def train(cfg: TrainConfig, out: str | Path, resume: bool = False, progress: bool = True,
          sim_cfg: SimConfig | None = None, prefill=None) -> Path:
    """The one-seed form of :func:`train_seeds`: seed ``cfg.seed`` into ``out``; returns ``out/best.pt``."""
    return train_seeds(cfg, [cfg.seed], [out], resume, progress, sim_cfg, prefill)[0]


# ---------------------------------------------------------------------------------------------------
# Logs and figures
# ---------------------------------------------------------------------------------------------------
def write_logs(out: Path, history: list[dict], val_history: list[dict]) -> None:
    if history:
        with open(out / "train_log.csv", "w", newline="") as f:
            # every column any row has (a run resumed from an older state has rows without the newer ones)
            w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(key for row in history for key in row)))
            w.writeheader()
            w.writerows(history)
    (out / "val_log.json").write_text(json.dumps(val_history, indent=1))
    if len(history) >= 2:
        plot_training_curves(out, history)


def policy_train_config(policy: str, scenario: str, seed: int = 7, overrides: dict | None = None,
                        episodes: int | None = None) -> TrainConfig:
    """The TrainConfig of one learned policy: ``overrides`` (TrainConfig fields) on the defaults, and a method with a
    fixed planning depth (the dueling DQN: 0) at that depth (ValueError if asked for another)."""
    if policy not in LEARNED_POLICIES:
        raise ValueError(f"no trainer for policy {policy!r}: trainable policies are {LEARNED_POLICIES}")
    overrides = upgrade_settings(dict(overrides or {}))  # an archived sweep's --set may use an old name
    row = method(policy)
    if row.fixed_depth:
        if overrides.get("planning_depth", row.planning_depth) != row.planning_depth:
            raise ValueError(f"{policy} trains at planning depth {row.planning_depth}; use --policy sg_dqn for "
                             f"depth > 0")
        overrides["planning_depth"] = row.planning_depth
    if episodes is not None:
        overrides["episodes"] = episodes
    return TrainConfig(scenario=scenario, seed=seed, policy=policy, **overrides)


def main_train(policy: str, scenario: str, seed: int | None, out: str, episodes: int | None, resume: bool,
               overrides: dict | None = None, progress: bool = True, prefill_for=None,
               seeds: list[int] | None = None) -> list[Path]:
    """``sg-dqn-nav train``: one seed into OUT (``seed``), or several into OUT/seed_<N>/ (``seeds``).

    :param prefill_for: optional callable(TrainConfig) -> the ``prefill`` of :func:`train_seeds` (the CLI's
        ``--from-bags`` passes the bag prefill of ``sg_dqn_nav.ros.bag_training``, which the core does not import)."""
    group = seeds is not None
    seed_list = list(seeds) if group else [7 if seed is None else seed]
    cfg = policy_train_config(policy, scenario, seed_list[0], overrides, episodes)
    outs = [Path(out) / f"seed_{s}" for s in seed_list] if group else [Path(out)]
    prefill = None if prefill_for is None else prefill_for(cfg)
    bests = train_seeds(cfg, seed_list, outs, resume=resume, progress=progress, prefill=prefill)
    for s, best in zip(seed_list, bests):
        info = read_checkpoint(best)[0].get("train_info", {})
        print(f"seed {s}: best checkpoint {best} (episode {info.get('episodes')}, val {json.dumps(info.get('val'))})")
    return bests
