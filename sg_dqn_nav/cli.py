"""``sg-dqn-nav``: the command-line entry point (subcommands: see `sg-dqn-nav --help`)."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from crowd_sim_node.config import SCENARIOS

from .common.registry import LEARNED_POLICIES, POLICY_NAMES, TABLE_POLICIES
from .paper import PAPER_ROWS, PAPER_SEEDS, SG_D3QN_UNICYCLE_LOG
from .schema import add_flags
from .common.settings import PlannerConfig
from .training.config import TrainConfig


def _cmd_orca(args: argparse.Namespace) -> int:
    from crowd_sim_node.orca_cases import load_case, replay_case

    out = replay_case(load_case(args.case), args.steps)
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from crowd_sim_node.config import sim_config_with
    from crowd_sim_node.metrics import format_table
    from crowd_sim_node.social import format_social

    from .evaluate import evaluate
    from .methods import make_policy

    import torch

    torch.set_num_threads(args.threads)
    cfg = sim_config_with(args.scenario, args.sim, "--sim")
    crowds = None
    if args.crowd is not None:
        from crowd_sim_node.crowd_file import load_crowd_file

        crowds = load_crowd_file(args.crowd)  # before the model loads: a bad file fails fast
    policy = make_policy(args.policy, cfg, args.model, args.planning_depth, args.planning_width,
                         terminal_mask=args.planning_terminal_mask)
    detections = None
    if args.detections is not None:
        from crowd_sim_node.detections import DetectorConfig

        if len(args.detections) not in (2, 3):
            raise ValueError(f"--detections takes NOISE_STD MISS_RATE [FALSE_PER_FRAME], got {args.detections}")
        noise, miss, *false = args.detections
        detections = DetectorConfig(noise_std=noise, miss_rate=miss, false_positive_rate=false[0] if false else 0.0)
    metrics, records = evaluate(policy, cfg, first_case=args.first_case, cases=args.cases,
                                phase=args.phase, progress=not args.no_progress, crowds=crowds,
                                moved_scenes=args.moved_scenes, detections=detections,
                                detection_seed=args.detection_seed)
    if crowds is not None:
        print(f"{args.policy} on {args.scenario} settings, {len(crowds)} crowd(s) from {args.crowd}")
    else:
        last = args.first_case + args.cases - 1
        print(f"{args.policy} on {args.scenario}, {args.phase} cases {args.first_case}..{last}")
    print(format_table([(args.policy, metrics)]))
    print(format_social(metrics["social"]))
    if "tracking" in metrics:
        t = metrics["tracking"]
        print(f"through detections {args.detections} and the tracker: position error {t['position_error_m']:.3f} m, "
              f"{t['matched_share']:.3f} of the true humans' states tracked, {t['id_switches']} id switches")
    if args.json:
        source = {"crowd_file": str(args.crowd)} if crowds is not None else {"phase": args.phase,
                                                                             "first_case": args.first_case}
        train_config = None
        if args.policy in LEARNED_POLICIES:  # what the tables name the row by (training.config.variant_label)
            from .common.checkpoint import saved_train_config, shipped_model

            train_config = saved_train_config(args.model if args.model is not None
                                              else shipped_model(args.scenario, args.policy, cfg.robot_kinematics))
        payload = dict(metrics, policy=args.policy, scenario=args.scenario, **source, case_seeds=cfg.case_seeds,
                       model=None if args.model is None else str(args.model), seed=args.seed,
                       robot_kinematics=cfg.robot_kinematics, train_config=train_config,
                       moved_scenes=args.moved_scenes, detections=args.detections,
                       episodes=[r.to_dict() for r in records])
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(payload))
        print(f"wrote {args.json}")
    return 0



def _print_seed_tables(manifest: dict, scenarios: list[str], source: str, per_seed: bool = False) -> None:
    """Table I/II rows (mean +- std over seeds, the paper's row beside) of a sweep-like manifest; with
    ``per_seed`` each seed's own row after them (seed, model, metrics)."""
    from .training.sweep import seed_rows, sweep_rows

    cols = [("Success", "success", 3), ("Collision", "collision", 3), ("Timeout", "timeout", 3),
            ("Nav. Time(s)", "nav_time", 2), ("Disc. Rate", "disc_rate", 3), ("Avg. Return", "avg_return", 3),
            ("Run Time(ms)", "run_time_ms", 2)]
    for scenario in scenarios:
        rows = sweep_rows(manifest, scenario)
        crowds = (" (the reference code's test crowds, --sim case_seeds=reference)"
                  if manifest["spec"].get("case_seeds") == "reference" else "")
        print(f"{scenario} scenario, test cases 0..{manifest['spec']['test_cases'] - 1}{crowds}, mean +- std over "
              f"seeds ({source})")
        print("| Method | seeds | " + " | ".join(c[0] for c in cols) + " |")
        print("|" + "---|" * (len(cols) + 2))
        names = {name for name, *_ in rows}
        for name, mean, std, n in rows:
            cells = [f"{mean[k]:.{d}f} +- {std[k]:.{d}f}" if std[k] == std[k] else f"{mean[k]:.{d}f}"
                     for _, k, d in cols]
            print(f"| {name} | {n} | " + " | ".join(cells) + " |")
            # the paper's row after the method's own row, or after its first variant's when it has no own row
            method_name = name.split(" ")[0]
            paper = PAPER_ROWS[scenario].get(method_name)
            if paper and (name == method_name or method_name not in names):
                names.add(method_name)  # once
                paper_cells = [f"{paper[k]:.{d}f}" if k in paper else "-" for _, k, d in cols]
                print(f"| {method_name} (paper) | {6 if method_name in LEARNED_POLICIES else 1} | "
                      + " | ".join(paper_cells) + " |")
        if not rows:
            print("(no evaluated seed yet)")
        if per_seed and rows:
            print(f"{scenario} scenario, each seed (val: the selection's validation cases, where known)")
            print("| Method | seed | model | val Success / Avg. Return | " + " | ".join(c[0] for c in cols) + " |")
            print("|" + "---|" * (len(cols) + 4))
            for name, seed, model, val, metrics in seed_rows(manifest, scenario):
                cells = [f"{metrics[k]:.{d}f}" for _, k, d in cols]
                known = val and all(isinstance(val.get(k), (int, float)) for k in ("success", "avg_return"))
                chosen_on = f"{val['success']:.3f} / {val['avg_return']:.3f}" if known else "-"
                print(f"| {name} | {'-' if seed is None else seed} | {model or '-'} | {chosen_on} | "
                      + " | ".join(cells) + " |")


def _cmd_seed_tables(args: argparse.Namespace) -> int:
    """Table I/II over seeds from sweep folders and/or result files, merged (each seed once)."""
    from .training.sweep import load_manifest, manifest_from_results, merge_manifests

    sources = [(f"sweep {folder}", load_manifest(folder, archive_ok=True)) for folder in args.sweep or []]
    if args.results:
        sources.append((f"{len(args.results)} result file(s)", manifest_from_results(args.results)))
    manifest = merge_manifests(sources)
    scenarios = [args.scenario] if getattr(args, "scenario", None) else manifest["spec"]["scenarios"]
    _print_seed_tables(manifest, scenarios, "; ".join(name for name, _ in sources), per_seed=args.per_seed)
    return 0


def _cmd_archive(args: argparse.Namespace) -> int:
    from .training.sweep import archive_sweep

    written = archive_sweep(args.sweep, args.to)
    for folder in written:
        print(f"archived {folder}")
    print(f"{len(written)} seed(s) of {args.sweep} archived under {args.to} (commit it; the sweep folder is not)")
    return 0


def _cmd_table(args: argparse.Namespace) -> int:
    if args.sweep or args.results:
        return _cmd_seed_tables(args)
    args.scenario = args.scenario or "simple"
    import torch

    from crowd_sim_node.config import sim_config_with
    from crowd_sim_node.metrics import format_table

    from .evaluate import evaluate
    from .methods import make_policy

    torch.set_num_threads(1)
    cfg = sim_config_with(args.scenario, args.sim, "--sim")
    names = [n.strip() for n in (args.policies or ",".join(TABLE_POLICIES)).split(",") if n.strip()]
    unknown = [n for n in names if n not in POLICY_NAMES]
    if unknown:
        raise ValueError(f"unknown policies {unknown}: choose from {POLICY_NAMES}")
    learned = [n for n in names if n in LEARNED_POLICIES]
    if args.model and len(learned) != 1:
        raise ValueError(f"--model is the checkpoint of one learned policy; --policies lists {learned}")
    if args.policies is None:
        # The default list: every method of the paper's table that has a shipped model here, said out loud.
        from .common.checkpoint import shipped_model

        missing = []
        for n in learned:
            try:
                shipped_model(args.scenario, n, cfg.robot_kinematics)
            except FileNotFoundError:
                missing.append(n)
        if missing:
            robot = "" if cfg.robot_kinematics == "holonomic" else f" {cfg.robot_kinematics}"
            print(f"not in this table (no shipped {args.scenario}{robot} model): {', '.join(missing)}")
        names = [n for n in names if n not in missing]
    rows = []
    for name in names:
        model = args.model if name in LEARNED_POLICIES else None
        metrics, records = evaluate(make_policy(name, cfg, model), cfg, first_case=args.first_case, cases=args.cases,
                                    progress=not args.no_progress)
        rows.append((name, metrics))
        if args.json_dir:
            out = Path(args.json_dir) / f"{name}_{args.scenario}.json"
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(dict(metrics, policy=name, scenario=args.scenario, phase="test",
                                           first_case=args.first_case, episodes=[r.to_dict() for r in records])))
    unicycle = cfg.robot_kinematics == "unicycle"
    robot = f", unicycle robot (rotation within +-{cfg.rotation_constraint:.3f} rad a step)" if unicycle else ""
    print(f"{args.scenario} scenario{robot}, test cases {args.first_case}..{args.first_case + args.cases - 1} (ours)")
    print(format_table([(f"{n} unicycle" if unicycle else n, m) for n, m in rows]))
    # the paper's robot is holonomic: a unicycle table is compared with SG-D3QN's unicycle log instead
    published, label = ((SG_D3QN_UNICYCLE_LOG, "SG-D3QN's unicycle log (+-pi)") if unicycle
                        else (PAPER_ROWS, "the paper's rows"))
    published = published.get(args.scenario, {})
    nan = float("nan")
    paper = [(f"{n} ({'SG-D3QN log' if unicycle else 'paper'})",
              {"timeout": nan, "disc_rate": nan, "avg_return": nan, "run_time_ms": nan, **published[n]})
             for n, _ in rows if n in published]
    if paper:
        print(f"{label}:")
        print(format_table(paper))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from .training.train import main_train

    overrides = {}
    if args.parallel_envs is not None:
        overrides["parallel_envs"] = args.parallel_envs
    if args.threads is not None:
        overrides["threads"] = args.threads
    overrides.update(_parse_overrides(args.set))
    if args.seed is not None and args.seeds is not None:
        raise ValueError("give --seed N (one seed into OUT) or --seeds N [N ...] (OUT/seed_<N>/ each), not both")
    prefill_for = None
    if args.from_bags:
        from .ros.bag_training import prefill_from_bags

        def prefill_for(cfg):  # the run's config says whether terminal transitions are kept
            return prefill_from_bags(args.from_bags, cfg.sim_config(), cfg.terminal_transitions)
    main_train(args.policy, args.scenario, args.seed, args.out, args.episodes, args.resume, overrides,
               progress=not args.no_progress, prefill_for=prefill_for, seeds=args.seeds)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .training.sweep import SweepSpec, run_sweep

    spec = SweepSpec(policies=tuple(args.policies), scenarios=tuple(args.scenarios), seeds=tuple(args.seeds),
                     episodes=args.episodes, test_cases=args.test_cases, select_val_cases=args.select_val_cases,
                     select_top=args.select_top, overrides=tuple(sorted(_parse_overrides(args.set).items())),
                     seeds_per_group=args.seeds_per_group)
    try:
        run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers, dashboard=args.dashboard,
                  log=lambda msg: print(msg, flush=True), archived=args.archived)
    except OSError as exc:  # an unreachable --scheduler
        print(f"sg-dqn-nav sweep: error: {exc}", file=sys.stderr)
        return 1
    args.sweep, args.results, args.scenario, args.per_seed = [args.out], None, None, False
    return _cmd_seed_tables(args)


def _cmd_render(args: argparse.Namespace) -> int:
    from .tools.render import frames_from_policy, write
    from .ros.figure import frames_from_bag

    if (args.bag is None) == (args.policy is None):
        raise ValueError("give either --bag DIR or --policy P (with --scenario and --case)")
    if args.bag is not None:
        frames = frames_from_bag(args.bag)
    else:
        frames = frames_from_policy(args.policy, args.scenario, args.phase, args.case, args.model)
    out = write(frames, args.out, step=args.step, fps=args.fps)
    print(f"wrote {out} ({len(frames.states)} states, {frames.outcome})")
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from .tools.figures import make_figures

    for path in make_figures(args.out, args.scenario, args.case, args.attention_step, args.runs):
        print(f"wrote {path}")
    return 0


def _cmd_curves(args: argparse.Namespace) -> int:
    from .tools.curves import aggregate, find_runs, plot_comparison
    from .training.config import variant_label

    # a training variant's seeds are their own curve, named as the tables name its row
    runs = find_runs(args.runs, exclude=args.exclude, name=lambda train: variant_label(train["policy"], train))
    for (scenario, policy), curve in sorted(aggregate(runs).items()):
        reach = (f"episodes up to {int(curve['episode'][-1])}" if curve["episode"].size
                 else "no sampled episode common to all its seeds (not drawn)")
        print(f"{scenario:8s} {policy:12s} seeds {' '.join(map(str, curve['seeds']))}, {reach}")
    for path in plot_comparison(runs, args.out):
        print(f"wrote {path}")
    return 0


def _cmd_select(args: argparse.Namespace) -> int:
    import shutil

    import torch

    from crowd_sim_node.metrics import format_table

    from .training.selection import select_checkpoint

    torch.set_num_threads(args.threads)
    winner, candidates = select_checkpoint(args.run, val_cases=args.val_cases, top=args.top,
                                           min_episode=args.min_episode)
    print(f"{args.run}: the top {len(candidates)} checkpoints by their 100-case validation, "
          f"re-validated on validation cases 0..{args.val_cases - 1} (the planner of the policy each was trained "
          f"as: sg_dqn d = 1, k = 10; dueling_dqn d = 0)")
    print(format_table([(f"episode {c.episode} (val100 {c.val100.get('success', float('nan')):.2f})", c.val)
                        for c in candidates]))
    print(f"selected: {winner.path} (episode {winner.episode})")
    if args.copy_to:
        Path(args.copy_to).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(winner.path, args.copy_to)
        print(f"copied to {args.copy_to}")
    if args.json:
        # what an archived seed's test_metrics.json records of its selection (selected_episode, val)
        brief = {"run": str(args.run), "val_cases": args.val_cases, "top": args.top, "min_episode": args.min_episode,
                 "selected": str(winner.path), "selected_episode": winner.episode, "val": winner.val,
                 "candidates": [{"episode": c.episode, "val100": c.val100, "val": c.val} for c in candidates]}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(brief, indent=1))
        print(f"wrote {args.json}")
    return 0


def _cmd_bag_metrics(args: argparse.Namespace) -> int:
    from .ros.bags import bag_metrics, format_report

    groups = bag_metrics(args.folder, strict=args.strict)
    print(format_report(groups))
    if args.json:
        payload = [{**key, **metrics, "run_time_ms": None, "episodes": [r.to_dict() for r in records]}
                   for key, records, metrics in groups]  # run time: N/A, bags hold no decision timings
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(payload))
        print(f"wrote {args.json}")
    return 0


def _cmd_bag_repair(args: argparse.Namespace) -> int:
    from .ros.bags import repair_bags, unfinished_bag_folders

    if not args.folder.is_dir():
        raise FileNotFoundError(f"no such folder: {args.folder}")
    if not unfinished_bag_folders(args.folder):
        print(f"no open bags in {args.folder}: nothing to repair")
        return 0
    for open_folder, bag, outcome in repair_bags(args.folder):
        print(f"{open_folder} -> {bag} ({outcome})")
    return 0


def _parse_overrides(items: list[str]) -> dict:
    """``KEY=VALUE`` pairs for TrainConfig fields, converted to each field's type."""
    import dataclasses

    from crowd_sim_node.config import typed_setting

    from .common.settings import RENAMED_SETTINGS

    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = RENAMED_SETTINGS.get(key, key)  # an old name (archived commands) means the setting it became
        if not sep or key not in fields:
            raise ValueError(f"--set expects KEY=VALUE with KEY one of {sorted(fields)}, got {item!r}")
        out[key] = typed_setting(key, value, type(getattr(TrainConfig(), key)), "--set")
    return out


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _add_orca_parser(sub) -> None:
    p = sub.add_parser("orca", help="replay an RVO2 reference case through the crowd model (re-goaling off)")
    p.add_argument("--case", required=True, type=Path,
                   help="an orca-case/1 JSON file (e.g. shared/reference/orca_cases/01_circle5_seed1000.json)")
    p.add_argument("--steps", type=_non_negative_int, default=None,
                   help="number of 0.25 s steps to simulate (default: the file's 'steps')")
    p.set_defaults(func=_cmd_orca)


def _add_evaluate_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="run held-out cases with a policy and print the paper's metrics row")
    p.add_argument("--policy", required=True,
                   help="sg_dqn (planning d=1, k=10), dueling_dqn (trained at d=0), lm_sarl, mp_rgl (value networks "
                        "with a one-step lookahead) or orca; `--policy sg_dqn --planning-depth 0` is the "
                        "'SG-DQN evaluated at d=0' ablation")
    p.add_argument("--scenario", choices=SCENARIOS, default="simple",
                   help="simple = 5 circle-crossing humans; complex = 5 circle + 5 square-crossing")
    p.add_argument("--cases", type=_positive_int, default=1000, help="number of cases to run (default 1000)")
    p.add_argument("--first-case", type=_non_negative_int, default=0, help="first case id (default 0)")
    p.add_argument("--phase", choices=("test", "val", "train"), default="test",
                   help="which case family to draw from (default: test, the held-out cases)")
    p.add_argument("--crowd", type=Path, default=None, metavar="FILE",
                   help="run your own starting crowds instead of cases: a JSON/YAML file with 'humans' "
                        "[[px, py, gx, gy], ...] in m (or 'crowds': [...]; optional robot_start, robot_goal, "
                        "seed); one episode per crowd, the scenario's settings")
    p.add_argument("--model", default=None, help="checkpoint file for learned policies (default: shipped model)")
    p.add_argument("--json", default=None, help="write the metrics and per-episode records to this JSON file")
    p.add_argument("--seed", type=_non_negative_int, default=None,
                   help="the training seed of --model, recorded in --json (what `table --results` groups by)")
    p.add_argument("--moved-scenes", type=_non_negative_int, default=None, metavar="SEED",
                   help="show the policy every episode turned by a random angle and shifted up to 50 m (drawn from "
                        "SEED), its commands turned back: a goal in any direction and place")
    p.add_argument("--detections", type=float, nargs="+", default=None, metavar="X",
                   help="the policy sees the crowd through a people detector and the tracker (sg_dqn_nav.tracking) "
                        "instead of the true states: NOISE_STD (m) MISS_RATE [FALSE_PER_FRAME], e.g. 0.05 0.1")
    p.add_argument("--detection-seed", type=_non_negative_int, default=0, metavar="SEED",
                   help="seeds the detector's noise, misses and false positives (default 0)")
    add_flags(p, PlannerConfig, {"depth": "--planning-depth", "width": "--planning-width",
                                 "terminal_mask": "--planning-terminal-mask"},
              unset=("depth", "width", "terminal_mask"),
              default_note={"depth": "default 1 for sg_dqn; dueling_dqn is always 0; lm_sarl / mp_rgl take none",
                            "terminal_mask": "default true for sg_dqn, false for lm_sarl / mp_rgl (as trained)"})
    p.add_argument("--threads", type=_positive_int, default=1, help="torch intra-op threads (default 1)")
    p.add_argument("--sim", action="append", default=[], metavar="KEY=VALUE",
                   help="override a simulator setting (crowd_sim_node.config.SimConfig; reward.X, orca.X), e.g. "
                        "--sim timeout_rule=time_limit --sim regoal_resets_velocity=false; repeatable")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_evaluate)


def _add_table_parser(sub) -> None:
    p = sub.add_parser("table", help="evaluate several policies on the same test cases and print the paper's table")
    p.add_argument("--scenario", choices=SCENARIOS, default=None, help="default simple")
    p.add_argument("--policies", default=None,
                   help=f"comma-separated policy names (default: {','.join(TABLE_POLICIES)}, those with a "
                        "shipped model)")
    p.add_argument("--cases", type=_positive_int, default=1000, help="number of test cases (default 1000)")
    p.add_argument("--first-case", type=_non_negative_int, default=0, help="first test case id (default 0)")
    p.add_argument("--model", default=None, help="checkpoint for the one learned policy listed (default: each "
                   "policy's shipped model)")
    p.add_argument("--json-dir", default=None, help="write one JSON per policy (metrics + episodes) here")
    p.add_argument("--sweep", nargs="+", type=Path, default=None, metavar="SWEEP",
                   help="print Table I/II from `sg-dqn-nav sweep --out SWEEP` folders (or their `archive --to` "
                        "folders) instead (no evaluation): "
                        "every method's mean +- std over its seeds beside the paper's row (all their scenarios "
                        "unless --scenario); combinable with --results")
    p.add_argument("--results", nargs="+", type=Path, default=None, metavar="JSON",
                   help="print Table I/II from result files instead, one per seed's model: `sg-dqn-nav evaluate "
                        "--json` outputs or a sweep's (or `archive`'s) seed_<N>/test_metrics.json; each (policy, "
                        "scenario)'s mean +- std beside the paper's row. All sources must cover the same test "
                        "cases, and a seed may appear once")
    p.add_argument("--per-seed", action="store_true",
                   help="with --sweep/--results: each seed's row (seed, selected model) after the means")
    p.add_argument("--sim", action="append", default=[], metavar="KEY=VALUE",
                   help="override a simulator setting (crowd_sim_node.config.SimConfig; reward.X, orca.X), e.g. "
                        "--sim timeout_rule=time_limit --sim regoal_resets_velocity=false; repeatable")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    p.set_defaults(func=_cmd_table)


def _add_train_parser(sub) -> None:
    p = sub.add_parser("train", help="train a learned policy (Algorithm 1), one seed or several at once")
    p.add_argument("--policy", default="sg_dqn", choices=LEARNED_POLICIES,
                   help="sg_dqn (planner + jointly trained environment model), dueling_dqn (trained at "
                        "planning depth 0), lm_sarl or mp_rgl (value network + one-step lookahead, MP-RGL with its "
                        "motion predictor); default sg_dqn")
    p.add_argument("--scenario", choices=SCENARIOS, default="simple", help="training scenario")
    p.add_argument("--seed", type=_non_negative_int, default=None,
                   help="one network/replay/exploration seed, results in OUT (default 7)")
    p.add_argument("--seeds", type=_non_negative_int, nargs="+", default=None, metavar="N",
                   help="several seeds trained at once in one process (e.g. the paper's 7 17 27 37 47 57), "
                        "each into OUT/seed_<N>/")
    p.add_argument("--out", required=True, help="output folder: best.pt, last.pt, train_state.pt, logs, curves")
    add_flags(p, TrainConfig, {"episodes": "--episodes"}, unset=("episodes",))
    p.add_argument("--resume", action="store_true",
                   help="continue exactly from OUT/train_state.pt (with --seeds: every OUT/seed_<N>/train_state.pt)")
    # Not given (None): the config's value, which --resume takes from the run's saved config.
    add_flags(p, TrainConfig, {"parallel_envs": "--parallel-envs", "threads": "--threads"},
              unset=("parallel_envs", "threads"))
    p.add_argument("--from-bags", default=None, metavar="DIR",
                   help="prefill the replay memory (Q and environment model) with the episodes recorded in DIR")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any training hyperparameter (sg_dqn_nav.training.config.TrainConfig), e.g. "
                        "--set terminal_transitions=false --set epsilon_decay_episodes=5000; repeatable")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_train)


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="train and test a grid of policies x scenarios x seeds on a Dask cluster")
    p.add_argument("--policies", nargs="+", default=["sg_dqn"], choices=LEARNED_POLICIES)
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    p.add_argument("--seeds", nargs="+", type=_non_negative_int, default=list(PAPER_SEEDS),
                   help="seeds of every group, trained together in one process (default: the paper's six)")
    p.add_argument("--seeds-per-group", type=_positive_int, default=None, metavar="K",
                   help="train a group's seeds K at a time, one process (Dask task) each, e.g. 3 to keep two "
                        "workers busy with six seeds (default: all of them in one process)")
    p.add_argument("--episodes", type=_positive_int, default=None, help="training episodes (default 10000)")
    p.add_argument("--test-cases", type=_positive_int, default=1000, help="test cases 0..N-1 (default 1000)")
    p.add_argument("--select-val-cases", type=_positive_int, default=1000,
                   help="validation cases `select` re-validates the candidates on (default 1000)")
    p.add_argument("--select-top", type=_positive_int, default=8, help="candidates `select` re-validates (default 8)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="TrainConfig override; repeatable")
    p.add_argument("--out", required=True, type=Path, help="sweep folder: manifest.json and one folder per group")
    p.add_argument("--archived", type=Path, default=None, metavar="DIR",
                   help="this sweep's committed `archive --to DIR` folder: its seeds count as done (same settings "
                        "checked) and are not trained again, e.g. on a new machine where the sweep folder is gone")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="join this Dask scheduler (e.g. tcp://127.0.0.1:8786) instead of starting a local cluster")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="local cluster: worker processes, one thread each (default: one per core)")
    p.add_argument("--dashboard", action="store_true", help="local cluster: serve the Dask dashboard on 127.0.0.1:8787")
    p.set_defaults(func=_cmd_sweep)


def _add_archive_parser(sub) -> None:
    p = sub.add_parser("archive", help="copy a sweep's evaluated seeds (configs, logs, curves, selected checkpoints, "
                                       "test metrics) to a folder to commit")
    p.add_argument("sweep", type=Path, help="a `sg-dqn-nav sweep --out` folder")
    p.add_argument("--to", required=True, type=Path, help="destination, e.g. results/runs/<name>; written as "
                   "<policy>_<scenario>/seed_<N>/ plus sweep_manifest.json")
    p.set_defaults(func=_cmd_archive)


def _add_render_parser(sub) -> None:
    p = sub.add_parser("render", help="draw one episode as a GIF (or one step as a PNG), from a bag or a policy")
    p.add_argument("--bag", type=Path, default=None, help="an episode bag folder (recorded by the recorder)")
    p.add_argument("--policy", default=None, choices=POLICY_NAMES, help="simulate this policy instead")
    p.add_argument("--scenario", choices=SCENARIOS, default="simple")
    p.add_argument("--phase", choices=("test", "val", "train"), default="test")
    p.add_argument("--case", type=_non_negative_int, default=0, help="case id (default 0)")
    p.add_argument("--model", default=None, help="checkpoint for learned policies (default: shipped model)")
    p.add_argument("--out", required=True, type=Path, help="FILE.gif (animation) or FILE.png (one step)")
    p.add_argument("--step", type=_non_negative_int, default=None, help="PNG: the step to draw (default: last)")
    p.add_argument("--fps", type=float, default=4.0, help="GIF frames per second (default 4 = real time)")
    p.set_defaults(func=_cmd_render)


def _add_figures_parser(sub) -> None:
    p = sub.add_parser("figures", help="regenerate the paper-style figures (Fig. 5 trajectories, Fig. 6 attention, "
                                       "Fig. 4 training curves from --runs)")
    p.add_argument("--out", type=Path, default=Path("docs/figures"), help="folder (default docs/figures)")
    p.add_argument("--scenario", choices=SCENARIOS, default="complex")
    p.add_argument("--case", type=_non_negative_int, default=3, help="the test case of Fig. 5 and 6 (default 3)")
    p.add_argument("--attention-step", type=_non_negative_int, default=20,
                   help="the decision (step) of Fig. 6 (default 20, i.e. t = 5 s)")
    p.add_argument("--runs", nargs="*", default=[], help="training run folders for Fig. 4 curves")
    p.set_defaults(func=_cmd_figures)


def _add_curves_parser(sub) -> None:
    p = sub.add_parser("curves", help="Fig. 4 for every method at once: training curves, mean over seeds, from "
                                      "training run folders (train_log.csv or an archive's train_curve.csv)")
    p.add_argument("runs", nargs="+", type=Path,
                   help="run folders or folders of them (searched for config.json), e.g. results/runs")
    p.add_argument("--out", type=Path, default=Path("docs/figures"),
                   help="folder for fig4_training_curves_<scenario>.png (default docs/figures)")
    p.add_argument("--exclude", action="append", default=[], metavar="NAME",
                   help="leave out the run folders with a path component matching NAME (a shell glob), e.g. a "
                        "second run of a seed that a sweep also trained (repeatable; a NAME matching nothing is an "
                        "error)")
    p.set_defaults(func=_cmd_curves)


def _add_select_parser(sub) -> None:
    p = sub.add_parser("select", help="re-validate a training run's checkpoints on more validation cases, pick one")
    p.add_argument("run", type=Path, help="a `sg-dqn-nav train --out` folder (its ckpt_<episode>.pt files)")
    p.add_argument("--val-cases", type=_positive_int, default=1000, help="validation cases (default 1000)")
    p.add_argument("--top", type=_positive_int, default=8,
                   help="re-validate this many checkpoints, the best by their 100-case validation (default 8)")
    p.add_argument("--min-episode", type=_non_negative_int, default=0, help="ignore earlier checkpoints")
    p.add_argument("--copy-to", default=None, help="copy the selected checkpoint here")
    p.add_argument("--json", type=Path, default=None,
                   help="write the selection here (the chosen episode and its validation, every candidate's)")
    p.add_argument("--threads", type=_positive_int, default=1, help="torch intra-op threads (default 1)")
    p.set_defaults(func=_cmd_select)


def _add_bag_metrics_parser(sub) -> None:
    p = sub.add_parser("bag-metrics", help="the paper's metrics from a folder of recorded episode bags (no ROS graph)")
    p.add_argument("folder", type=Path, help="a bag folder, or a folder of bags (the recorder's output_dir)")
    p.add_argument("--strict", action="store_true",
                   help="fail (exit 2) on the first bag that cannot count instead of skipping it with a warning")
    p.add_argument("--json", default=None, help="write the metrics and per-episode records to this JSON file")
    p.set_defaults(func=_cmd_bag_metrics)


def _add_bag_repair_parser(sub) -> None:
    p = sub.add_parser("bag-repair", help="close the bags a killed recorder left open (.partial folders) into "
                                          "ordinary bags, up to their last whole chunk")
    p.add_argument("folder", type=Path, help="the recorder's output_dir")
    p.set_defaults(func=_cmd_bag_repair)


#: Every subcommand, in the order ``--help`` lists them: each adds its parser (flags and handler).
SUBCOMMAND_PARSERS = (
    _add_orca_parser, _add_evaluate_parser, _add_table_parser, _add_train_parser, _add_sweep_parser,
    _add_archive_parser, _add_render_parser, _add_figures_parser, _add_curves_parser, _add_select_parser,
    _add_bag_metrics_parser, _add_bag_repair_parser)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sg-dqn-nav",
        description="SG-DQN crowd navigation: simulator, evaluation harness and tools. "
                    "Units: metres, seconds, m/s.")
    sub = parser.add_subparsers(dest="command", required=True)
    for add_parser in SUBCOMMAND_PARSERS:
        add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()  # here, not at exit: a reader gone before the last block is handled below
        return code
    except (ValueError, FileNotFoundError) as exc:
        print(f"sg-dqn-nav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of stdout went away (`sg-dqn-nav table ... | head`): stop quietly, as cat does. Point stdout
        # at /dev/null so that the interpreter's final flush does not raise again (the Python docs' recipe).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
