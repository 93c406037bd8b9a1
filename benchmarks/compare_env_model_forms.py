"""Offline comparison of the environment model's forms on the same transitions (issue 38, step 3).

The humans' next state does not depend on the robot (it is invisible), so one replay memory serves every form:
this reads the transitions of a training run's ``train_state.pt`` (world-frame memory: a run trained with
``input_frame=reference``), splits them into a training block and a held-out block (contiguous, so whole
episodes), and trains the environment model in each form on identical minibatches from identical
initialisations:

- input frame 'goal' (goal-aligned, robot-centric, re-rotated every step) or 'reference' (raw world frame, the
  reference code's ``StatePredictor`` input);
- output 'residual' (next = current + head, ours) or 'absolute' (the head predicts the next state, the reference's).

It prints, on the held-out block, the loss the training minimises (MSE over the 5 features) and the position /
velocity RMSE in metres and m/s, beside two fixed guesses: the current state and constant velocity. Analysis,
not a test; the numbers go to docs/results.md with the command:

    python benchmarks/compare_env_model_forms.py --state RUN/seed_17/train_state.pt --steps 10000
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crowd_sim_node.frames import to_planning_frame  # noqa: E402
from sg_dqn_nav.methods.sg_dqn.networks import EnvironmentModel, ModelConfig  # noqa: E402

TIME_STEP = 0.25  # s; the simulator's (crowd_sim_node.config.SimConfig.time_step)
FRAMES = ("goal", "reference")
OUTPUTS = ("residual", "absolute")


def load_world_transitions(path: Path) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """robot (n, 9), humans (n, N, 5), next humans (n, N, 5), world frame, from a reference-frame run's state."""
    state = torch.load(path, map_location="cpu", weights_only=False)
    frame = state["train_config"].get("input_frame", "goal")
    if frame != "reference":
        raise SystemExit(f"{path}: trained with input_frame={frame!r}; this needs a world-frame memory "
                         "(a run with --set input_frame=reference)")
    memory = state["memory"]
    n = memory["size"]
    if not bool(memory["mask"][:n].all()):
        raise SystemExit(f"{path}: padded crowds; this comparison expects one crowd size")
    return memory["robot"][:n], memory["humans"][:n], memory["pred_target"][:n]


def features_rmse(pred: torch.Tensor, target: torch.Tensor) -> dict[str, float]:
    """The loss (MSE over all 5 features) and the position / velocity RMSE. A rotation and a translation keep every
    human's squared position and velocity errors: all three are the same in either frame."""
    err = pred - target
    return {"mse": float((err ** 2).mean()), "pos_rmse_m": float(err[..., 0:2].pow(2).sum(-1).mean().sqrt()),
            "vel_rmse_mps": float(err[..., 2:4].pow(2).sum(-1).mean().sqrt())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--state", type=Path, required=True, help="train_state.pt of a run with input_frame=reference")
    ap.add_argument("--steps", type=int, default=10000, help="minibatch steps per form (default 10000)")
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--held-out", type=float, default=0.2, help="fraction held out (default 0.2)")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--forms", nargs="+", default=[f"{f}:{o}" for f in FRAMES for o in OUTPUTS],
                    help="FRAME:OUTPUT pairs to train (default all four)")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    robot_w, humans_w, next_w = load_world_transitions(args.state)
    n = robot_w.shape[0]
    cut = int(n * args.held_out)
    print(f"{n} transitions from {args.state}; held out: the first {cut} (contiguous), training: the other {n - cut}")
    rows = []
    data = {}
    for frame in FRAMES:
        r, h = to_planning_frame(robot_w, humans_w, frame)
        _, t = to_planning_frame(robot_w, next_w, frame)  # the next humans in the frame of t
        data[frame] = (r, h, t)
    # The fixed guesses, on the held-out block.
    _, h, t = (x[:cut] for x in data["goal"])
    constant_velocity = h.clone()
    constant_velocity[..., 0:2] += h[..., 2:4] * TIME_STEP
    for name, guess in (("current state", h), ("constant velocity", constant_velocity)):
        rows.append({"form": name, **features_rmse(guess, t)})
    for frame in FRAMES:
        r, h, t = data[frame]
        mask = torch.ones(h.shape[:2], dtype=torch.bool)
        for output in OUTPUTS:
            if f"{frame}:{output}" not in args.forms:
                continue
            torch.manual_seed(args.seed)
            model = EnvironmentModel(ModelConfig(input_frame=frame, env_model_output=output))
            opt = torch.optim.Adam(model.parameters(), lr=5e-4)
            sampler = torch.Generator().manual_seed(args.seed)  # the same minibatches for every form
            t0 = time.perf_counter()
            for _ in range(args.steps):
                idx = torch.randint(cut, n, (args.batch,), generator=sampler)
                loss = ((model(r[idx], h[idx], mask[idx]) - t[idx]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
            with torch.no_grad():
                pred = torch.cat([model(r[i:i + 2000], h[i:i + 2000], mask[i:i + 2000]) for i in range(0, cut, 2000)])
            rows.append({"form": f"{frame} frame, {output}", "train_s": round(time.perf_counter() - t0, 1),
                         **features_rmse(pred, t[:cut])})
            print(json.dumps(rows[-1]), flush=True)
    print(f"\nheld-out block, {args.steps} steps of {args.batch} per form (Adam 5e-4, seed {args.seed}):\n")
    print("| form | loss (MSE, 5 features) | position RMSE (m) | velocity RMSE (m/s) |")
    print("|---|---|---|---|")
    for row in rows:
        print(f"| {row['form']} | {row['mse']:.5f} | {row['pos_rmse_m']:.4f} | {row['vel_rmse_mps']:.4f} |")
    if args.json:
        args.json.write_text(json.dumps({"state": str(args.state), "steps": args.steps, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
