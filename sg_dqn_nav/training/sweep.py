"""``sg-dqn-nav sweep``: train and evaluate a grid of (policy, scenario) x seeds on a Dask cluster.

Every (policy, scenario) group is one Dask task that trains all its seeds in one process
(:func:`sg_dqn_nav.training.train.train_seeds`), or, with ``seeds_per_group`` K, one task per K of its seeds (so that
the six seeds of one group can use two workers); when a group's seeds are trained, each seed's model is chosen with
``select`` (validation cases only) and evaluated on test cases 0..N-1 as further tasks. ``SWEEP/manifest.json``
records every run (config, status, wall time, result paths, metrics). Rerunning the same command skips the
finished work and resumes interrupted training exactly (each seed's ``train_state.pt``). On another machine,
where the sweep folder is gone but its evaluated seeds were committed with ``archive``, ``--archived DIR``
counts those seeds as done (checked against this sweep's config) and trains only the rest.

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

from crowd_sim_node.config import SCENARIOS

from ..common.registry import LEARNED_POLICIES, TABLE_POLICIES
from .config import config_differences, variant_label, with_added_settings

MANIFEST_FORMAT = "sg_dqn_nav/sweep-1"
ARCHIVED_MANIFEST = "sweep_manifest.json"
"""The sweep's manifest as ``archive`` copies it into an ``archive --to`` folder (beside the seed folders)."""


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


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as JSON whole or not at all (a temporary file, then a rename): a sweep killed mid-write
    leaves the previous file or none, never a truncated one that would stop the next run."""
    partial = path.with_suffix(".tmp")
    partial.write_text(json.dumps(data, indent=1))
    partial.replace(path)


def group_dir(out: Path, policy: str, scenario: str) -> Path:
    return out / f"{policy}_{scenario}"


# ------------------------------------------------------------------------------------------ tasks
def done_marker_name(seeds: list[int], all_seeds: list[int]) -> str:
    """The file that says these seeds of a group are trained (``train_done.json`` for the whole group)."""
    return "train_done.json" if list(seeds) == list(all_seeds) else f"train_done_seeds_{'_'.join(map(str, seeds))}.json"


def train_group_task(out: str, policy: str, scenario: str, seeds: list[int], cfg_dict: dict,
                     marker: str = "train_done.json", _after: list | None = None) -> dict:
    """Train these seeds of one group in this process; skip them if they finished with the same config.
    ``_after``: results of the evaluations this training waits for (unused: only the order matters, run_sweep)."""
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
    # The training's own clock, summed over every process that trained it (a resumed group's wall_time_s is this
    # process's part only); the seeds of a group share it. Read from the last checkpoint, which the final episode's
    # validation wrote.
    trained_s = torch.load(outs[0] / "last.pt", map_location="cpu", weights_only=False)["train_info"]["wall_time_s"]
    result = {"spec": want, "wall_time_s": time.perf_counter() - t0, "train_elapsed_s": float(trained_s),
              "resumed": resumed,
              "seed_dirs": [str(o) for o in outs],
              "malloc_trim_threshold": os.environ.get("MALLOC_TRIM_THRESHOLD_")}  # see slow_worker_note
    write_json_atomic(done_marker, result)
    return {"skipped": False, **result}


def slow_worker_note(result: dict) -> str | None:
    """A warning for the sweep's log when a group trained on a worker with ``MALLOC_TRIM_THRESHOLD_`` set (an
    external cluster's worker started with Dask's default): that training ran 1.2-1.7x slower than it could."""
    value = result.get("malloc_trim_threshold")
    if value is None:
        return None
    return (f"note: this group trained on a worker with MALLOC_TRIM_THRESHOLD_={value} (Dask's default), which "
            "makes training 1.2-1.7x slower; start the cluster's workers without it (docs/design.md, Sweeps)")


def evaluate_seed_task(_trained: dict, out: str, policy: str, scenario: str, seed: int, test_cases: int,
                       val_cases: int, top: int) -> dict:
    """Choose a seed's model with ``select`` (validation cases) and evaluate it on test cases 0..N-1."""
    import torch

    from crowd_sim_node.config import SimConfig

    from ..common.checkpoint import read_checkpoint, train_config_of
    from ..evaluate import evaluate
    from ..methods import make_policy
    from .selection import select_checkpoint

    torch.set_num_threads(1)
    folder = group_dir(Path(out), policy, scenario) / f"seed_{seed}"
    result_path = folder / "test_metrics.json"
    trained_at = (folder / "last.pt").stat().st_mtime
    want = {"test_cases": test_cases, "select_val_cases": val_cases, "select_top": top, "trained_at": trained_at}
    if result_path.exists():
        previous = read_seed_result(result_path)
        if previous.get("spec") == want:
            return {"skipped": True, "test": _metrics_of(previous), **previous}
    t0 = time.perf_counter()
    winner, candidates = select_checkpoint(folder, val_cases=val_cases, top=top)
    saved, robot = read_checkpoint(winner.path)  # (and the robot the seed was trained for)
    cfg = SimConfig.for_scenario(scenario, robot_kinematics=robot.robot_kinematics,
                                 rotation_constraint=robot.rotation_constraint)
    metrics, _ = evaluate(make_policy(policy, cfg, winner.path), cfg, first_case=0, cases=test_cases, progress=False)
    # The fields of an `sg-dqn-nav evaluate --json` output (so `table --results` reads this file as it is), then
    # where the model came from: the seed, the selection (every re-validated candidate) and this task's spec.
    result = dict(metrics, policy=policy, scenario=scenario, phase="test", first_case=0, seed=seed,
                  robot_kinematics=robot.robot_kinematics, train_config=train_config_of(saved),
                  model=str(winner.path), episode=winner.episode, val=winner.val,
                  candidates=[{"episode": c.episode, "val100": c.val100, "val": c.val} for c in candidates],
                  spec=want, wall_time_s=time.perf_counter() - t0)
    write_json_atomic(result_path, result)
    return {"skipped": False, "test": _metrics_of(result), **result}


def read_seed_result(path: str | Path) -> dict:
    """A sweep seed's ``test_metrics.json`` in the ``evaluate --json`` layout (metrics at the top level, with
    policy, scenario, phase, first_case). Files of the first sweep format kept the metrics under ``"test"`` and
    named policy, scenario and seed only by their folder, ``<policy>_<scenario>/seed_<N>``: lifted here."""
    path = Path(path)
    data = json.loads(path.read_text())
    if "test" in data and "policy" not in data:
        group, seed = path.parent.parent.name, path.parent.name
        policy = next((p for p in LEARNED_POLICIES if group.startswith(p + "_")), None)
        if policy is None or not seed.startswith("seed_"):
            raise ValueError(f"{path}: a first-format sweep result outside <policy>_<scenario>/seed_<N>/")
        data = dict(data.pop("test"), policy=policy, scenario=group[len(policy) + 1:], phase="test",
                    first_case=0, seed=int(seed[len("seed_"):]), **data)
    return data


def archived_seed(archived: Path, policy: str, scenario: str, seed: int, train_config: dict,
                  spec: SweepSpec) -> dict | None:
    """The manifest fields of a seed that ``archive`` committed under ``archived`` (None if it is not there).
    Raises ValueError if it was trained or selected differently from what this sweep asks for: its results
    would not be this sweep's seeds."""
    folder = archived / f"{policy}_{scenario}" / f"seed_{seed}"
    if not (folder / "test_metrics.json").exists():
        return None
    result = read_seed_result(folder / "test_metrics.json")
    trained = json.loads((folder / "config.json").read_text())["train"]
    # Keys only one side has are options added (or removed) since that run; every shared key must agree, and an
    # option added since reads as the value the run had (ADDED_SETTINGS).
    differ = config_differences(with_added_settings(trained), train_config, shared_only=True)
    asked = {"test_cases": spec.test_cases, "select_val_cases": spec.select_val_cases, "select_top": spec.select_top}
    differ += config_differences({k: result.get("spec", {}).get(k) for k in asked}, asked)
    if differ:
        raise ValueError(f"{folder} was trained or selected with other settings than this sweep's ({', '.join(differ)}"
                         f"); leave out --archived or give the same settings")
    model = folder / result["archived_model"]
    if not model.exists():
        raise FileNotFoundError(f"{model}: the archived checkpoint of {policy}/{scenario} seed {seed} is missing")
    return {"status": "done", "archived": str(folder), "model": str(model), "selected_episode": result["episode"],
            "val": result.get("val"), "test_metrics": _metrics_of(result), "result": str(folder / "test_metrics.json"),
            # what the sweep that trained it recorded (None for seeds archived before these were kept)
            "trained_with_seeds": result.get("trained_with_seeds"),
            "train_wall_time_s": result.get("train_wall_time_s"),
            # the select + test time; its test_metrics.json keeps it as wall_time_s
            "eval_wall_time_s": result.get("wall_time_s")}


def _metrics_of(result: dict) -> dict:
    """A seed's test metrics as the manifest keeps them, the same whether the seed was evaluated now, skipped as
    already evaluated, or taken from an archive: the table's metrics, the case count and the social metrics (for
    results that have them)."""
    return {k: result[k] for k in (*METRICS, "cases", "social") if k in result}


# ------------------------------------------------------------------------------------------ driver
def _workers_malloc_like_a_plain_process() -> None:
    """Drop ``MALLOC_TRIM_THRESHOLD_`` from the environment Dask's nanny gives the workers it spawns.

    Dask sets it (``distributed.nanny.pre-spawn-environ``, 65536) to return freed memory to the OS. In glibc any
    such setting also freezes the mmap threshold at 128 KiB, so every tensor above it (most activations of a
    minibatch update) is a fresh mmap whose pages fault in one by one and are unmapped again: with six seeds in
    one process, 80-200x the page faults and 1.2x (dueling DQN) to 1.7x (MP-RGL) the CPU time of the same training
    in a plain process (docs/results.md, benchmarks/bench_sweep_malloc.py). Without it the workers run training as
    ``sg-dqn-nav train`` does. Set for the driver's lifetime, so a worker the nanny restarts gets the same."""
    import dask
    import distributed  # noqa: F401  (registers the distributed.* config defaults)

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    dask.config.set({"distributed.nanny.pre-spawn-environ": environ})


def _local_cluster(workers: int, dashboard: bool):
    from dask.distributed import LocalCluster

    _workers_malloc_like_a_plain_process()

    # Every port on loopback: the scheduler, its HTTP endpoint (health/metrics; the Bokeh dashboard when asked
    # and installed), the workers and their nannies. The endpoint always runs; unasked it takes a free port (the
    # default 8787 is taken by the first of two sweeps side by side, and the second would warn about it).
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address="127.0.0.1:8787" if dashboard else "127.0.0.1:0",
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
              dashboard: bool = False, log=print, archived: str | Path | None = None) -> dict:
    """Run (or continue) the sweep into ``out``; returns the manifest (also written to out/manifest.json).
    ``archived``: an ``archive --to`` folder of this sweep; its seeds are not trained again (:func:`archived_seed`)."""
    from dask.distributed import as_completed

    if archived is not None and not Path(archived).is_dir():  # a typo would silently retrain every seed
        raise FileNotFoundError(f"{archived}: no such folder (give the `archive --to` folder of this sweep)")
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "manifest.json"
    groups = [(p, s) for p in spec.policies for s in spec.scenarios]
    manifest: dict = {"format": MANIFEST_FORMAT, "spec": dataclasses.asdict(spec), "runs": {}}
    for policy, scenario in groups:
        cfg = spec.train_config(policy, scenario)
        for seed in spec.seeds:
            run = manifest["runs"][f"{policy}/{scenario}/{seed}"] = {
                "policy": policy, "scenario": scenario, "seed": seed,
                "train_config": dataclasses.replace(cfg, seed=seed).to_dict(),
                "folder": str(group_dir(out, policy, scenario) / f"seed_{seed}"),
                "status": "pending", "train_wall_time_s": None, "eval_wall_time_s": None,
                "model": None, "test_metrics": None}
            if archived is not None:
                found = archived_seed(Path(archived), policy, scenario, seed, run["train_config"], spec)
                if found is not None:
                    run.update(found)
                    log(f"archived {policy}/{scenario} seed {seed}: {found['archived']} (not trained again)")

    def save() -> None:
        write_json_atomic(manifest_path, manifest)

    save()
    client, cluster = connect(scheduler, workers, dashboard)
    try:
        futures = {}
        # Each training waits for the evaluations of the training `slots` places before it. Without this a free
        # worker takes the next (hours-long) training before the evaluation of the seed it just trained (Dask
        # prefers it; `priority=` did not change that), and a sweep stopped at a session's end keeps no test
        # metrics of its finished seeds. With `slots` = the cluster's threads, no worker idles while it waits
        # (an external scheduler with no worker yet: no waiting, since its later workers could not be counted).
        slots = sum(client.nthreads().values()) or len(groups) * len(spec.seeds)
        evals_of_training: list[list] = []
        for policy, scenario in groups:
            cfg = spec.train_config(policy, scenario)
            for chunk in spec.seed_chunks():
                seeds = [s for s in chunk if "archived" not in manifest["runs"][f"{policy}/{scenario}/{s}"]]
                if not seeds:
                    continue
                after = evals_of_training[-slots] if len(evals_of_training) >= slots else []
                trained = client.submit(train_group_task, str(out), policy, scenario, seeds, cfg.to_dict(),
                                        done_marker_name(seeds, list(spec.seeds)), after,
                                        key=f"train-{policy}-{scenario}-{'-'.join(map(str, seeds))}-{out.name}",
                                        pure=False)
                futures[trained] = ("train", policy, scenario, seeds)
                evals_of_training.append([])
                for seed in seeds:
                    ev = client.submit(evaluate_seed_task, trained, str(out), policy, scenario, seed, spec.test_cases,
                                       spec.select_val_cases, spec.select_top,
                                       key=f"eval-{policy}-{scenario}-{seed}-{out.name}", pure=False)
                    futures[ev] = ("eval", policy, scenario, seed)
                    evals_of_training[-1].append(ev)
        for future in as_completed(list(futures)):
            kind, policy, scenario, seed = futures[future]
            result = future.result()  # a task's exception is raised here, naming its run
            skipped = " (already done)" if result.get("skipped") else ""
            if kind == "train":
                for s in seed:  # the seeds trained together
                    run = manifest["runs"][f"{policy}/{scenario}/{s}"]
                    run["status"] = "trained"
                    # over all the processes that trained it (a marker written before train_elapsed_s: this one's)
                    run["train_wall_time_s"] = result.get("train_elapsed_s", result.get("wall_time_s"))
                    # the stack it trained in: a seed's numbers depend on it (docs/design.md, "several seeds")
                    run["trained_with_seeds"] = list(seed)
                total = result.get("train_elapsed_s")
                resumed_note = (f" ({total:.1f} s of training in all)" if result.get("resumed") and total is not None
                                else "")
                log(f"trained {policy}/{scenario} seeds {seed}: {result.get('wall_time_s', 0):.1f} s"
                    f"{resumed_note}{skipped}")
                note = slow_worker_note(result)
                if note is not None:
                    log(note)
            else:
                run = manifest["runs"][f"{policy}/{scenario}/{seed}"]
                run.update(status="done", eval_wall_time_s=result["wall_time_s"], model=result["model"],
                           selected_episode=result["episode"], val=result.get("val"), test_metrics=result["test"],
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


def row_name(run: dict) -> str:
    """The table row a manifest run counts in: its method and training variant
    (:func:`~sg_dqn_nav.training.config.variant_label`), so a sweep trained with ``--set`` overrides is not
    averaged into the paper's row. A run without a saved ``train_config`` (a :func:`manifest_from_results` run,
    already named by its variant) keeps its ``policy``."""
    saved = run.get("train_config")
    return variant_label(run["policy"], saved) if isinstance(saved, dict) else run["policy"]


def _row_order(name: str) -> tuple[int, bool, str]:
    """Rows in the paper's order of methods (others after them), a method's variants right after it, by name."""
    method_name = name.split(" ")[0]
    known = method_name in TABLE_POLICIES
    return TABLE_POLICIES.index(method_name) if known else len(TABLE_POLICIES), name != method_name, name


def _runs_by_row(manifest: dict, scenario: str) -> dict[str, list[dict]]:
    """The evaluated runs of ``scenario`` of the manifest's policies, by row name (:func:`row_name`), in
    :func:`_row_order`."""
    rows: dict[str, list[dict]] = {}
    for r in manifest["runs"].values():
        if r["policy"] in manifest["spec"]["policies"] and r["scenario"] == scenario and r.get("test_metrics"):
            rows.setdefault(row_name(r), []).append(r)
    return {name: rows[name] for name in sorted(rows, key=_row_order)}


def sweep_rows(manifest: dict, scenario: str) -> list[tuple[str, dict, dict, int]]:
    """Per row of ``scenario`` (method and training variant, :func:`row_name`): (name, mean per metric, std per
    metric, number of seeds evaluated)."""
    import numpy as np

    rows = []
    for name, runs in _runs_by_row(manifest, scenario).items():
        values = {k: np.array([r["test_metrics"][k] for r in runs], dtype=float) for k in METRICS}
        rows.append((name, {k: float(v.mean()) for k, v in values.items()},
                     {k: float(v.std(ddof=1)) if len(v) > 1 else float("nan") for k, v in values.items()}, len(runs)))
    return rows


def seed_rows(manifest: dict, scenario: str) -> list[tuple[str, int | None, str | None, dict | None, dict]]:
    """Every evaluated run of ``scenario``: (row name, seed or None, model file name or None, the selection's
    validation metrics or None, test metrics), by row (as :func:`sweep_rows`) and seed. The validation metrics
    (cases 0..999, what chose the checkpoint) are what the shipped-model rule compares across seeds."""
    rows = []
    for name, runs in _runs_by_row(manifest, scenario).items():
        for r in sorted(runs, key=lambda r: (r.get("seed") is None, r.get("seed") or 0)):
            model = Path(str(r["model"]).split(" ")[0]).name if r.get("model") else None
            val = r.get("val") if isinstance(r.get("val"), dict) else None
            rows.append((name, r.get("seed"), model, val, r["test_metrics"]))
    return rows


def manifest_from_results(paths: list[str | Path]) -> dict:
    """A manifest, for :func:`sweep_rows`, of ``sg-dqn-nav evaluate --json`` files (one per seed's model), one row
    per method and training variant (its ``policy`` is :func:`~sg_dqn_nav.training.config.variant_label`'s name:
    a counterfactual-trained or a unicycle seed is not averaged with the paper's training of the same method).

    Raises ValueError for a file that is not such an output or files that did not cover the same test cases."""
    runs, cases = {}, set()
    for i, path in enumerate(paths):
        try:
            data = json.loads(Path(path).read_text())
            # a row per method *and* training variant / robot: a counterfactual or unicycle seed is not the paper's
            policy, saved = data["policy"], data.get("train_config")  # data["..."]: a TypeError if not an object
            name = variant_label(policy, saved if isinstance(saved, dict) else None,
                                 data.get("robot_kinematics") or "holonomic")
            key = (name, data["scenario"])
            metrics = {k: float(data[k]) for k in METRICS}
            cases.add((data.get("phase"), data["first_case"], int(data["cases"]), data.get("case_seeds", "ours")))
            seed = None if data.get("seed") is None else int(data["seed"])  # a sweep's or an archived result
        except OSError as exc:  # missing, a folder, unreadable
            raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not JSON ({exc})") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not an `sg-dqn-nav evaluate --json` output of test cases "
                             f"({type(exc).__name__}: {exc})") from None
        if any(Path(r["file"]).resolve() == Path(path).resolve() for r in runs.values()):
            raise ValueError(f"{path} is given twice: each seed's result counts once in a mean")
        runs[str(i)] = {"policy": key[0], "scenario": key[1], "seed": seed, "model": data.get("model"),
                        "val": data.get("val"), "test_metrics": metrics, "file": str(path)}
    if len(cases) != 1:
        raise ValueError(f"the files cover different cases (phase, first case, count, case seeds): "
                         f"{sorted(cases, key=str)}")
    phase, first, count, case_seeds = cases.pop()
    if phase != "test" or first != 0:
        raise ValueError(f"a table reports test cases 0..N-1; these files are {phase} cases from {first}")
    policies = list(dict.fromkeys(r["policy"] for r in runs.values()))
    scenarios = list(dict.fromkeys(r["scenario"] for r in runs.values()))
    return {"spec": {"policies": policies, "scenarios": scenarios, "test_cases": count, "case_seeds": case_seeds},
            "runs": runs}


def merge_manifests(sources: list[tuple[str, dict]]) -> dict:
    """One manifest, for :func:`sweep_rows`, of the evaluated runs of several (name, manifest) sources (sweeps and
    :func:`manifest_from_results`), e.g. SG-DQN's seeds trained alone and the baselines' sweeps.

    Raises ValueError when the sources cover different test cases or give one seed of a (policy, scenario) twice
    (it would count twice in the mean)."""
    runs, counts, seen = {}, {}, {}
    policies, scenarios = [], []
    for name, manifest in sources:
        spec = manifest["spec"]
        counts.setdefault((int(spec["test_cases"]), spec.get("case_seeds", "ours")), []).append(name)
        policies += [p for p in manifest["spec"]["policies"] if p not in policies]
        scenarios += [s for s in manifest["spec"]["scenarios"] if s not in scenarios]
        for key, run in manifest["runs"].items():
            if not run.get("test_metrics"):
                continue  # a sweep's run not evaluated yet
            if run.get("seed") is not None:
                ident = (row_name(run), run["scenario"], int(run["seed"]))  # a seed counts once in its row
                if ident in seen:
                    raise ValueError(f"seed {ident[2]} of {ident[0]}/{ident[1]} is given twice ({seen[ident]} and "
                                     f"{run.get('file', name)}): each seed counts once in a mean")
                seen[ident] = run.get("file", name)
            runs[f"{name}:{key}"] = run
    if len(counts) > 1:
        raise ValueError("the sources cover different test cases: " + "; ".join(
            f"0..{n - 1} ({seeds} case seeds) in {', '.join(names)}" for (n, seeds), names in sorted(counts.items())))
    policies.sort(key=_row_order)  # the paper's order, whatever order the sources came in
    scenarios.sort(key=lambda s: SCENARIOS.index(s) if s in SCENARIOS else len(SCENARIOS))  # Table I, then II
    count, case_seeds = next(iter(counts))
    return {"spec": {"policies": policies, "scenarios": scenarios, "test_cases": count, "case_seeds": case_seeds},
            "runs": runs}


def archive_seed(src: Path, model: Path, result: dict, target: Path) -> Path:
    """Copy what later work needs of one seed's training folder ``src`` into ``target``: config.json, val_log.json,
    training_curves.png, ``train_curve.csv`` (the 100-episode means of its train_log.csv every 100 episodes,
    ``sg_dqn_nav.tools.curves``), the selected checkpoint ``model`` as ``selected_<name>`` (an earlier archive's
    choice removed) and ``result`` (an ``evaluate --json`` layout) as test_metrics.json, without per-episode records
    and with ``archived_model``. Used by :func:`archive_sweep` and ``scripts/archive_train_seed.py``."""
    import shutil

    from ..tools.curves import read_train_log, training_curve, write_training_curve

    target.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "val_log.json", "training_curves.png"):
        if (src / name).exists():
            shutil.copy2(src / name, target / name)
    if (src / "train_log.csv").exists():  # the full log is ~1.3 MB a seed: its Fig. 4 means instead
        write_training_curve(target / "train_curve.csv", training_curve(read_train_log(src / "train_log.csv")))
    for stale in target.glob("selected_ckpt_*.pt"):  # an earlier archive's choice, if the seed was re-selected
        stale.unlink()
    shutil.copy2(model, target / f"selected_{model.name}")
    result = {k: v for k, v in result.items() if k != "episodes"}
    result["archived_model"] = f"selected_{model.name}"
    (target / "test_metrics.json").write_text(json.dumps(result, indent=1))
    return target


def archive_sweep(folder: str | Path, dest: str | Path) -> list[Path]:
    """Copy what later work needs of a sweep's evaluated seeds into ``dest/<policy>_<scenario>/seed_<N>/``:
    config.json, val_log.json, training_curves.png, ``train_curve.csv`` (the 100-episode means of its
    train_log.csv every 100 episodes, ``sg_dqn_nav.tools.curves``), the selected checkpoint
    (``selected_ckpt_<episode>.pt``) and ``test_metrics.json`` (the ``evaluate --json`` layout plus seed,
    selection and spec; no per-episode records), and the manifest as ``dest/sweep_manifest.json``. Not the replay
    states or the other checkpoints. Returns the seed folders written; rerunning overwrites them (a sweep archived
    again when more seeds are done). Seeds the sweep counted as done from an earlier archive (``--archived``) are
    left where they are."""
    import shutil

    folder, dest = Path(folder), Path(dest)
    manifest = load_manifest(folder)
    # Seeds the sweep took from an earlier archive (``--archived``) have nothing in this folder to copy.
    done = [r for r in manifest["runs"].values() if r.get("status") == "done" and "archived" not in r]
    if not done:
        raise ValueError(f"{folder}: no seed is evaluated yet (nothing to archive)")
    written = []
    for run in done:
        # The sweep folder, not the manifest's absolute paths: a sweep folder may have been moved or copied.
        src = group_dir(folder, run["policy"], run["scenario"]) / f"seed_{run['seed']}"
        result = read_seed_result(src / "test_metrics.json")
        model = src / Path(result["model"]).name
        if not model.exists():
            raise FileNotFoundError(f"{model}: the selected checkpoint of {run['policy']}/{run['scenario']} seed "
                                    f"{run['seed']} is missing")
        target = dest / f"{run['policy']}_{run['scenario']}" / f"seed_{run['seed']}"
        # the seed's own record, kept beyond this manifest (which a later sweep with other seeds per group rewrites)
        result["trained_with_seeds"] = run.get("trained_with_seeds")
        result["train_wall_time_s"] = run.get("train_wall_time_s")
        written.append(archive_seed(src, model, result, target))
    shutil.copy2(folder / "manifest.json", dest / ARCHIVED_MANIFEST)
    return written


def load_manifest(folder: str | Path, archive_ok: bool = False) -> dict:
    """The manifest of the sweep folder ``folder`` (``manifest.json``). With ``archive_ok``, an ``archive --to``
    folder is read too (its ``sweep_manifest.json``, the sweep's manifest when it was archived), so the committed
    archives give their table; ``archive`` itself reads only a sweep folder."""
    path, archived = Path(folder) / "manifest.json", Path(folder) / ARCHIVED_MANIFEST
    if archive_ok and not path.exists() and archived.exists():
        path = archived
    if not path.exists():
        also = " (or give its `sg-dqn-nav archive --to` folder)" if archive_ok else ""
        raise FileNotFoundError(f"{path} does not exist: run `sg-dqn-nav sweep --out {folder}` first{also}")
    data = json.loads(path.read_text())
    if data.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{path} is not a sweep manifest (format {data.get('format')!r})")
    return data
