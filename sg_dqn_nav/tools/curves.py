"""The paper's Fig. 4 for every method at once: training curves, mean over seeds.

A training run's ``train_log.csv`` has one row per episode (outcome, time, total reward, average return,
discomfort, epsilon; ``sg_dqn_nav.training.train``). Fig. 4 plots, per scenario, "the total reward, average return,
navigation time and discomfort rate per episode, averaged over the last 100 episodes". Here:

- :func:`training_curve` turns a run's episode rows into those 100-episode running means, sampled every 100
  episodes (100 rows for 10,000 episodes): what ``sg-dqn-nav archive`` commits as ``train_curve.csv``, since
  the full log (about 1.3 MB a seed) is not committed.
- :func:`find_runs` collects run folders (any folder with a ``config.json`` of ``sg-dqn-nav train`` and a
  ``train_log.csv`` or ``train_curve.csv``) and refuses a (policy, scenario, seed) given twice.
- :func:`aggregate` averages each (scenario, policy)'s seeds over the episodes every seed reached, with the
  seeds' minimum and maximum; :func:`plot_comparison` draws one figure per scenario (``sg-dqn-nav curves``).

Navigation time is the mean over the window's successful episodes (NaN in a window without one), as in the
per-run figure of :func:`plot_training_curves` (what a training run draws at each validation).
"""
from __future__ import annotations

import csv
import fnmatch
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..common.registry import METHOD_LABELS, METHODS, TABLE_POLICIES

#: The columns of ``train_curve.csv``: the episode, how many episodes the window holds, then running means.
CURVE_COLUMNS = ("episode", "window", "success", "collision", "timeout", "total_reward", "avg_return",
                 "nav_time", "discomfort", "epsilon")

#: Fig. 4's panels, top to bottom (column, axis label).
FIG4_PANELS = (("total_reward", "total reward"), ("avg_return", "average return"),
               ("nav_time", "navigation time (s)"), ("discomfort", "discomfort rate"))

#: One colour per method (its registry row's), the same in both scenarios' figures.
METHOD_COLORS = {name: m.color for name, m in METHODS.items()}


def read_train_log(path: str | Path) -> list[dict]:
    """A run's ``train_log.csv`` as dicts: ``outcome`` a string, every other column a float (NaN where a row has
    no value: a run resumed from an older state has early rows without the newer columns, e.g. ``cpu_time_s``)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist (a `sg-dqn-nav train --out` folder holds it)")
    with open(path, newline="") as f:
        return [{k: (v if k == "outcome" else float(v) if v != "" else math.nan) for k, v in row.items()}
                for row in csv.DictReader(f)]


def running_mean(x, window: int = 100) -> np.ndarray:
    """The mean of each element and the ``window - 1`` before it (fewer at the start), (n,)."""
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    end = np.arange(1, len(c))
    return (c[end] - c[np.maximum(0, end - window)]) / np.minimum(end, window)


def running_nav_time(history: list[dict], window: int = 100) -> np.ndarray:
    """Per episode, the mean time of the successful episodes among it and the ``window - 1`` before it (NaN where
    there is none), (n,): Fig. 4's navigation time."""
    success = np.array([h["outcome"] == "success" for h in history], float)
    times = np.array([h["time"] for h in history], float)
    rate = running_mean(success, window)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(rate > 0, running_mean(success * times, window) / rate, np.nan)


def training_curve(history: list[dict], every: int = 100, window: int = 100) -> list[dict]:
    """Running means over the last ``window`` episodes at every ``every``-th episode of ``history`` (episode
    rows in order, as :func:`read_train_log` gives them); the last episode too if it is not a multiple.

    :return: rows with :data:`CURVE_COLUMNS`; success/collision/timeout are fractions of the window's episodes,
        nav_time (s) the mean over its successful episodes (NaN if none), the others plain means.
    """
    if every < 1 or window < 1:
        raise ValueError(f"every and window must be positive, got {every} and {window}")
    n = len(history)
    if n == 0:
        return []
    outcome = [h["outcome"] for h in history]
    means = {name: running_mean([o == name for o in outcome], window) for name in ("success", "collision", "timeout")}
    for name in ("total_reward", "avg_return", "discomfort", "epsilon"):
        means[name] = running_mean([h[name] for h in history], window)
    means["nav_time"] = running_nav_time(history, window)
    episodes = [int(h["episode"]) for h in history]
    rows = [i for i in range(n) if episodes[i] % every == 0 or i == n - 1]
    return [{"episode": episodes[i], "window": min(i + 1, window),
             **{name: float(means[name][i]) for name in CURVE_COLUMNS[2:]}} for i in rows]


def write_training_curve(path: str | Path, rows: list[dict]) -> Path:
    """Write :func:`training_curve` rows as CSV (NaN as ``nan``)."""
    path = Path(path)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(CURVE_COLUMNS))
        w.writeheader()
        w.writerows(rows)
    return path


def read_training_curve(path: str | Path) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and set(rows[0]) != set(CURVE_COLUMNS):
        raise ValueError(f"{path}: columns {sorted(rows[0])}, expected {list(CURVE_COLUMNS)}")
    return [{k: (int(v) if k in ("episode", "window") else float(v)) for k, v in row.items()} for row in rows]


@dataclass(frozen=True)
class RunCurve:
    """One seed's training curve and where it came from."""

    policy: str
    """The curve's name: the method, or as :func:`find_runs` was asked to name it (the CLI: its table row,
    ``training.config.variant_label``, e.g. 'sg_dqn + counterfactual', so a variant's seeds are their own curve)."""
    scenario: str
    seed: int
    source: Path
    """The run folder."""
    rows: list[dict]


def _run_curve(folder: Path, name: Callable[[dict], str] | None = None) -> RunCurve | None:
    """The curve of a run folder, or None if the folder has no training log or curve; ``name`` gives the curve's
    name from the run's saved train config (default: its policy)."""
    log, curve = folder / "train_log.csv", folder / "train_curve.csv"
    if not log.exists() and not curve.exists():
        return None
    try:
        train = json.loads((folder / "config.json").read_text())["train"]
        policy = train["policy"] if name is None else name(train)
        scenario, seed = train["scenario"], int(train["seed"])
    except (KeyError, TypeError, ValueError) as err:  # a config.json that is not a training run's
        raise ValueError(f"{folder / 'config.json'}: not a `sg-dqn-nav train` config ({err!r})") from None
    rows = training_curve(read_train_log(log)) if log.exists() else read_training_curve(curve)
    return RunCurve(policy, scenario, seed, folder, rows)


def _excluded_by(folder: Path, patterns: list[str]) -> list[str]:
    """The ``patterns`` (shell globs) that match a component of ``folder``'s path."""
    return [p for p in patterns if any(fnmatch.fnmatchcase(part, p) for part in folder.parts)]


def find_runs(paths: list[str | Path], exclude: list[str] | tuple[str, ...] = (),
              name: Callable[[dict], str] | None = None) -> list[RunCurve]:
    """Every training run under ``paths`` (folders, searched recursively for ``config.json``), leaving out the
    run folders whose path has a component matching one of the ``exclude`` globs (e.g. the name of a second run
    of a seed that a sweep also trained).

    The full ``train_log.csv`` is used where present, else the archived ``train_curve.csv``. Raises ValueError
    when a (policy, scenario, seed) appears twice (two runs of one seed would be averaged as two seeds), naming
    both folders, or when an ``exclude`` pattern leaves out no run (a typo would otherwise draw the seed it
    meant to drop, or fail on it as found twice); FileNotFoundError for a path that does not exist or holds no
    run (counting the excluded ones: a path given is expected to hold something).
    """
    exclude = list(exclude)
    used: set[str] = set()
    found: dict[tuple[str, str, int], RunCurve] = {}
    for path in map(Path, paths):
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist")
        configs = sorted(path.rglob("config.json")) if path.is_dir() else []
        runs = [run for run in (_run_curve(c.parent, name) for c in configs) if run is not None]
        if not runs:
            raise FileNotFoundError(f"{path}: no training run (a config.json with a train_log.csv or "
                                    "train_curve.csv beside it)")
        for run in runs:
            hits = _excluded_by(run.source, exclude)
            if hits:
                used.update(hits)
                continue
            key = (run.policy, run.scenario, run.seed)
            if key in found:
                raise ValueError(f"{run.policy} {run.scenario} seed {run.seed} twice: {found[key].source} and "
                                 f"{run.source} (give one of them, or leave one out with --exclude NAME)")
            found[key] = run
    unused = [p for p in exclude if p not in used]
    if unused:
        raise ValueError(f"--exclude {' '.join(unused)}: matches no run folder under {' '.join(map(str, paths))}")
    return list(found.values())


def aggregate(runs: list[RunCurve]) -> dict[tuple[str, str], dict]:
    """Per (scenario, policy): ``episode`` (E,), ``seeds`` (sorted), and for every curve column ``mean``, ``lo``,
    ``hi`` (E,) over the seeds: the mean, minimum and maximum, on the sampled episodes that every seed reached
    (a seed stopped early shortens its method's curve). NaN entries (no success in a window) are left out of
    that episode's statistics."""
    groups: dict[tuple[str, str], list[RunCurve]] = {}
    for run in runs:
        groups.setdefault((run.scenario, run.policy), []).append(run)
    out = {}
    for key, members in groups.items():
        common = set.intersection(*({r["episode"] for r in m.rows} for m in members))
        episode = np.array(sorted(common))
        stats = {}
        for name in CURVE_COLUMNS[2:]:
            values = np.array([[row[name] for row in m.rows if row["episode"] in common] for m in members])
            with warnings.catch_warnings():  # an all-NaN column (no seed had a success yet) stays NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                stats[name] = {"mean": np.nanmean(values, 0), "lo": np.nanmin(values, 0), "hi": np.nanmax(values, 0)}
        out[key] = {"episode": episode, "seeds": sorted(m.seed for m in members), **stats}
    return out


def plot_comparison(runs: list[RunCurve], out: str | Path) -> list[Path]:
    """Fig. 4, one PNG per scenario (``fig4_training_curves_<scenario>.png`` in ``out``): the four panels top to
    bottom, one line per method (mean over its seeds, the band their minimum to maximum), methods in the
    paper's order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    curves = aggregate(runs)
    paths = []
    order = {p: i for i, p in enumerate(TABLE_POLICIES)}
    for scenario in sorted({s for s, _ in curves}, key=lambda s: (s != "simple", s)):
        # a method's variants (row names 'sg_dqn + ...') after it, in its colour, dashed
        methods = sorted((p for s, p in curves if s == scenario),
                         key=lambda p: (order.get(p.split(" ")[0], math.inf), p))
        fig, axes = plt.subplots(len(FIG4_PANELS), 1, figsize=(7.5, 10), sharex=True)
        for policy in methods:
            c = curves[(scenario, policy)]
            if not c["episode"].size:
                continue
            seeds = c["seeds"]
            method_name = policy.split(" ")[0]
            label = (f"{METHOD_LABELS.get(method_name, method_name)}{policy[len(method_name):]} "
                     f"({len(seeds)} seed{'s' if len(seeds) > 1 else ''})")
            for ax, (name, _) in zip(axes, FIG4_PANELS):
                color = METHOD_COLORS.get(method_name)
                line, = ax.plot(c["episode"], c[name]["mean"], label=label, lw=1.4, color=color,
                                ls="-" if policy == method_name else "--")
                if len(seeds) > 1:
                    ax.fill_between(c["episode"], c[name]["lo"], c[name]["hi"], color=line.get_color(), alpha=0.18,
                                    lw=0)
        for ax, (_, title) in zip(axes, FIG4_PANELS):
            ax.set_ylabel(title)
            ax.grid(alpha=0.3)
        axes[0].set_title(f"{scenario} scenario: means of the last 100 training episodes "
                          "(line: mean over seeds; band: min to max)", fontsize=9)
        axes[0].legend(fontsize=8, loc="lower right")
        axes[-1].set_xlabel("episode")
        fig.tight_layout()
        path = out / f"fig4_training_curves_{scenario}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_training_curves(out: Path, history: list[dict]) -> Path | None:
    """The paper's Fig. 4: 100-episode running means of total reward, average return, navigation
    time (successful episodes) and discomfort frequency."""
    if not history:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = np.array([h["episode"] for h in history])
    panels = [("total reward", running_mean([h["total_reward"] for h in history])),
              ("average return", running_mean([h["avg_return"] for h in history])),
              ("navigation time (s)", running_nav_time(history)),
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
