"""``sg-dqn-nav sweep``: train and evaluate a grid of (policy, scenario) x seeds on a Dask cluster.

Every (policy, scenario) group is one Dask task that trains all its seeds in one process
(:func:`sg_dqn_nav.train.train_seeds`), or, with ``seeds_per_group`` K, one task per K of its seeds (so that
the six seeds of one group can use two workers); when a group's seeds are trained, each seed's model is chosen with
``select`` (validation cases only) and evaluated on test cases 0..N-1 as further tasks. ``SWEEP/manifest.json``
records every run (config, status, wall time, result paths, metrics). Rerunning the same command skips the
finished work and resumes interrupted training exactly (each seed's ``train_state.pt``).

The default cluster is local: ``LocalCluster(host="127.0.0.1")``, one single-threaded worker process per
core, every port on loopback, no dashboard unless asked (then on loopback too). ``--scheduler ADDR`` joins an
existing cluster instead (a ``dask scheduler`` on a head node, dask-jobqueue on SLURM/PBS).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

from .names import LEARNED_POLICIES

MANIFEST_FORMAT = "sg_dqn_nav/sweep-1"


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What a sweep trains and how its models are chosen and tested."""

    policies: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    episodes: int | None = None
    """Training episodes per seed (None: TrainConfig's default, 10000)."""
    test_cases: int = 1000
    select_val_cases: int = 1000
    select_top: int = 8
    overrides: tuple[tuple[str, Any], ...] = ()
    """TrainConfig overrides (``--set``)."""
    seeds_per_group: int | None = None
    """Seeds trained together in one process (one Dask task); None: all of ``seeds``. Six seeds as two tasks of 3
    keep two workers busy where one task of 6 uses one (a task of 3 seeds takes about 1.7x one seed's time,
    interpolated from the S = 2 and S = 4 rows of docs/results.md, against 2.65x for 6)."""

    def __post_init__(self) -> None:
        for p in self.policies:
            if p not in LEARNED_POLICIES:
                raise ValueError(f"sweep trains learned policies {LEARNED_POLICIES}, got {p!r}")
        if not (self.policies and self.scenarios and self.seeds):
            raise ValueError("a sweep needs at least one policy, one scenario and one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {list(self.seeds)}")
        if min(self.test_cases, self.select_val_cases, self.select_top) < 1 or (self.episodes or 1) < 1:
            raise ValueError("episodes, test cases, validation cases and top must be >= 1")
        if self.seeds_per_group is not None and self.seeds_per_group < 1:
            raise ValueError(f"seeds_per_group must be >= 1, got {self.seeds_per_group}")

    def seed_chunks(self) -> list[tuple[int, ...]]:
        """The seeds of every group, cut into the tuples trained together (in ``seeds`` order)."""
        k = self.seeds_per_group or len(self.seeds)
        return [self.seeds[i:i + k] for i in range(0, len(self.seeds), k)]

    def train_config(self, policy: str, scenario: str):
        from .train import policy_train_config

        return policy_train_config(policy, scenario, self.seeds[0], dict(self.overrides), self.episodes)


def group_dir(out: Path, policy: str, scenario: str) -> Path:
    return out / f"{policy}_{scenario}"


# ------------------------------------------------------------------------------------------ tasks
def done_marker_name(seeds: list[int], all_seeds: list[int]) -> str:
    """The file that says these seeds of a group are trained (``train_done.json`` for the whole group)."""
    return "train_done.json" if list(seeds) == list(all_seeds) else f"train_done_seeds_{'_'.join(map(str, seeds))}.json"


def train_group_task(out: str, policy: str, scenario: str, seeds: list[int], cfg_dict: dict,
                     marker: str = "train_done.json") -> dict:
    """Train these seeds of one group in this process; skip them if they finished with the same config."""
    import torch

    from .train import TrainConfig, train_seeds

    torch.set_num_threads(1)
    folder = group_dir(Path(out), policy, scenario)
    done_marker = folder / marker
    want = {"train_config": cfg_dict, "seeds": seeds}
    if done_marker.exists() and json.loads(done_marker.read_text()).get("spec") == want:
        return {"skipped": True, **json.loads(done_marker.read_text())}
    t0 = time.perf_counter()
    cfg = TrainConfig(**cfg_dict)
    outs = [folder / f"seed_{s}" for s in seeds]
    resumed = any((o / "train_state.pt").exists() for o in outs)
    train_seeds(cfg, seeds, outs, resume=True, progress=False)
    result = {"spec": want, "wall_time_s": time.perf_counter() - t0, "resumed": resumed,
              "seed_dirs": [str(o) for o in outs]}
    done_marker.write_text(json.dumps(result, indent=1))
    return {"skipped": False, **result}


def evaluate_seed_task(_trained: dict, out: str, policy: str, scenario: str, seed: int, test_cases: int,
                       val_cases: int, top: int) -> dict:
    """Choose a seed's model with ``select`` (validation cases) and evaluate it on test cases 0..N-1."""
    import torch

    from crowd_sim_node.config import SimConfig

    from .evaluate import evaluate
    from .policies import make_policy
    from .selection import select_checkpoint

    torch.set_num_threads(1)
    folder = group_dir(Path(out), policy, scenario) / f"seed_{seed}"
    result_path = folder / "test_metrics.json"
    trained_at = (folder / "last.pt").stat().st_mtime
    want = {"test_cases": test_cases, "select_val_cases": val_cases, "select_top": top, "trained_at": trained_at}
    if result_path.exists():
        previous = json.loads(result_path.read_text())
        if previous.get("spec") == want:
            return {"skipped": True, **previous}
    t0 = time.perf_counter()
    winner, _ = select_checkpoint(folder, val_cases=val_cases, top=top)
    cfg = SimConfig.for_scenario(scenario)
    metrics, _ = evaluate(make_policy(policy, cfg, winner.path), cfg, first_case=0, cases=test_cases, progress=False)
    result = {"spec": want, "model": str(winner.path), "episode": winner.episode, "val": winner.val,
              "test": metrics, "wall_time_s": time.perf_counter() - t0}
    result_path.write_text(json.dumps(result, indent=1))
    return {"skipped": False, **result}


# ------------------------------------------------------------------------------------------ driver
def _local_cluster(workers: int, dashboard: bool):
    from dask.distributed import LocalCluster

    # Every port on loopback: the scheduler, its HTTP endpoint (health/metrics; the Bokeh dashboard when asked
    # and installed), the workers and their nannies. Without an address the HTTP endpoint takes the host.
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address="127.0.0.1:8787" if dashboard else None,
                        worker_dashboard_address=None, silence_logs=logging.ERROR)


def connect(scheduler: str | None, workers: int | None, dashboard: bool = False):
    """(client, cluster or None). An unreachable ``scheduler`` raises OSError with a one-line message."""
    from dask.distributed import Client

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError) as exc:
            raise OSError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    cluster = _local_cluster(workers or os.cpu_count() or 1, dashboard)
    return Client(cluster), cluster


def run_sweep(spec: SweepSpec, out: str | Path, scheduler: str | None = None, workers: int | None = None,
              dashboard: bool = False, log=print) -> dict:
    """Run (or continue) the sweep into ``out``; returns the manifest (also written to out/manifest.json)."""
    from dask.distributed import as_completed

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "manifest.json"
    groups = [(p, s) for p in spec.policies for s in spec.scenarios]
    manifest: dict = {"format": MANIFEST_FORMAT, "spec": dataclasses.asdict(spec), "runs": {}}
    for policy, scenario in groups:
        cfg = spec.train_config(policy, scenario)
        for seed in spec.seeds:
            manifest["runs"][f"{policy}/{scenario}/{seed}"] = {
                "policy": policy, "scenario": scenario, "seed": seed,
                "train_config": dataclasses.replace(cfg, seed=seed).to_dict(),
                "folder": str(group_dir(out, policy, scenario) / f"seed_{seed}"),
                "status": "pending", "train_wall_time_s": None, "eval_wall_time_s": None,
                "model": None, "test_metrics": None}

    def save() -> None:
        tmp = manifest_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(manifest, indent=1))
        tmp.replace(manifest_path)

    save()
    client, cluster = connect(scheduler, workers, dashboard)
    try:
        futures = {}
        for policy, scenario in groups:
            cfg = spec.train_config(policy, scenario)
            for chunk in spec.seed_chunks():
                seeds = list(chunk)
                trained = client.submit(train_group_task, str(out), policy, scenario, seeds, cfg.to_dict(),
                                        done_marker_name(seeds, list(spec.seeds)),
                                        key=f"train-{policy}-{scenario}-{'-'.join(map(str, seeds))}-{out.name}",
                                        pure=False)
                futures[trained] = ("train", policy, scenario, seeds)
                for seed in seeds:
                    ev = client.submit(evaluate_seed_task, trained, str(out), policy, scenario, seed, spec.test_cases,
                                       spec.select_val_cases, spec.select_top,
                                       key=f"eval-{policy}-{scenario}-{seed}-{out.name}", pure=False)
                    futures[ev] = ("eval", policy, scenario, seed)
        for future in as_completed(list(futures)):
            kind, policy, scenario, seed = futures[future]
            result = future.result()  # a task's exception is raised here, naming its run
            skipped = " (already done)" if result.get("skipped") else ""
            if kind == "train":
                for s in seed:  # the seeds trained together
                    run = manifest["runs"][f"{policy}/{scenario}/{s}"]
                    run["status"] = "trained"
                    run["train_wall_time_s"] = result.get("wall_time_s")
                log(f"trained {policy}/{scenario} seeds {seed}: {result.get('wall_time_s', 0):.1f} s{skipped}")
            else:
                run = manifest["runs"][f"{policy}/{scenario}/{seed}"]
                run.update(status="done", eval_wall_time_s=result["wall_time_s"], model=result["model"],
                           selected_episode=result["episode"], test_metrics=result["test"],
                           result=str(Path(run["folder"]) / "test_metrics.json"))
                m = result["test"]
                log(f"evaluated {policy}/{scenario} seed {seed} (episode {result['episode']}): success "
                    f"{m['success']:.3f}, return {m['avg_return']:.3f}, {result['wall_time_s']:.1f} s{skipped}")
            save()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return manifest


# ------------------------------------------------------------------------------------------ tables
METRICS = ("success", "collision", "timeout", "nav_time", "disc_rate", "avg_return", "run_time_ms")


def sweep_rows(manifest: dict, scenario: str) -> list[tuple[str, dict, dict, int]]:
    """Per policy of ``scenario``: (name, mean per metric, std per metric, number of seeds evaluated)."""
    import numpy as np

    rows = []
    for policy in manifest["spec"]["policies"]:
        runs = [r for r in manifest["runs"].values()
                if r["policy"] == policy and r["scenario"] == scenario and r.get("test_metrics")]
        if not runs:
            continue
        values = {k: np.array([r["test_metrics"][k] for r in runs], dtype=float) for k in METRICS}
        rows.append((policy, {k: float(v.mean()) for k, v in values.items()},
                     {k: float(v.std(ddof=1)) if len(v) > 1 else float("nan") for k, v in values.items()}, len(runs)))
    return rows


def manifest_from_results(paths: list[str | Path]) -> dict:
    """A manifest, for :func:`sweep_rows`, of ``sg-dqn-nav evaluate --json`` files (one per seed's model).

    Raises ValueError for a file that is not such an output or files that did not cover the same test cases."""
    runs, cases = {}, set()
    for i, path in enumerate(paths):
        try:
            data = json.loads(Path(path).read_text())
            key = (data["policy"], data["scenario"])
            metrics = {k: float(data[k]) for k in METRICS}
            cases.add((data.get("phase"), data["first_case"], int(data["cases"])))
        except OSError as exc:  # missing, a folder, unreadable
            raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not JSON ({exc})") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not an `sg-dqn-nav evaluate --json` output of test cases "
                             f"({type(exc).__name__}: {exc})") from None
        runs[str(i)] = {"policy": key[0], "scenario": key[1], "test_metrics": metrics, "file": str(path)}
    if len(cases) != 1:
        raise ValueError(f"the files cover different cases (phase, first case, count): {sorted(cases, key=str)}")
    phase, first, count = cases.pop()
    if phase != "test" or first != 0:
        raise ValueError(f"a table reports test cases 0..N-1; these files are {phase} cases from {first}")
    policies = list(dict.fromkeys(r["policy"] for r in runs.values()))
    scenarios = list(dict.fromkeys(r["scenario"] for r in runs.values()))
    return {"spec": {"policies": policies, "scenarios": scenarios, "test_cases": count}, "runs": runs}


def load_manifest(folder: str | Path) -> dict:
    path = Path(folder) / "manifest.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: run `sg-dqn-nav sweep --out {folder}` first")
    data = json.loads(path.read_text())
    if data.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{path} is not a sweep manifest (format {data.get('format')!r})")
    return data
