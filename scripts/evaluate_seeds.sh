#!/usr/bin/env bash
# Every committed seed's selected model (the files scripts/six_seed_tables.sh reads) evaluated on test cases 0..999
# with extra `sg-dqn-nav evaluate` arguments, then Table I/II of the results.
# Usage: scripts/evaluate_seeds.sh OUT POLICIES [EVALUATE ARGS...]
#   OUT: folder of the per-seed results, <policy>[_<variant>]_<scenario>_seed<N>.json (a training variant, e.g.
#        sg_dqn_counterfactual, is its own file and row; holonomic models only) (metrics and, per episode, case, outcome and
#        time); a file that exists is not evaluated again (rerun to resume).
#   POLICIES: e.g. "sg_dqn" or "orca lm_sarl mp_rgl dueling_dqn sg_dqn" (ORCA: one deterministic run).
#   JOBS=K in the environment: K evaluations at once (default 1; one per core). CASES=N: fewer cases (a trial).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -z "${SG_DQN_NAV_NO_BOOTSTRAP:-}" ]; then  # (set by a caller that runs this from a worktree with its own env)
  "$REPO/scripts/bootstrap.sh" >/dev/null
  # shellcheck disable=SC1091
  . "$REPO/scripts/env.sh"
fi
cd "$REPO"
OUT="$1"; POLICIES="$2"; shift 2
JOBS="${JOBS:-1}"
CASES="${CASES:-1000}"
mkdir -p "$OUT"
# One line per evaluation: policy scenario seed model ("-" seed and model for ORCA).
POLICIES="$POLICIES" python - <<'PY' > "$OUT/.todo"
import glob, os, re
from sg_dqn_nav.training.config import variant_label
from sg_dqn_nav.training.sweep import read_seed_result
wanted = os.environ["POLICIES"].split()
files = sorted(glob.glob("results/runs/*/test_metrics.json") + glob.glob("results/runs/*/seed_*/test_metrics.json")
               + glob.glob("results/runs/sweep_*/*/seed_*/test_metrics.json"))
if "orca" in wanted:
    for scenario in ("simple", "complex"):
        print("orca", scenario, "-", "-", "orca")
for f in files:
    if "_shipped" in f:  # not one of the six-seed runs (six_seed_tables.sh leaves it out too)
        continue
    d = read_seed_result(f)  # (also a first-format sweep file, whose folders name policy and seed)
    if d["policy"] not in wanted:
        continue
    robot = d.get("robot_kinematics") or "holonomic"
    if robot != "holonomic":
        print(f"# {f}: a {robot} robot's model (this script evaluates the holonomic ones): left out")
        continue
    # a training variant's seed (e.g. sg_dqn + counterfactual) is its own file and, in the table, its own row
    train_config = d.get("train_config") if isinstance(d.get("train_config"), dict) else None
    tag = re.sub(r"[^A-Za-z0-9]+", "_", variant_label(d["policy"], train_config)).strip("_")
    folder = os.path.dirname(f)
    found = ([os.path.join(folder, d["archived_model"])] if d.get("archived_model") else []) + \
        sorted(glob.glob(folder + "/selected_ckpt_*.pt")) + [d.get("model") or ""]
    model = next((m for m in found if m and os.path.exists(m)), None)
    if model is None:
        print(f"# {f}: its selected checkpoint was not committed ({d.get('model')}): left out")
        continue
    print(d["policy"], d["scenario"], d["seed"], model, tag)
PY
grep '^#' "$OUT/.todo" >&2 || true
evaluate_one() {
  local policy=$1 scenario=$2 seed=$3 model=$4 tag=$5 out
  if [ "$policy" = orca ]; then out="$OUT/orca_${scenario}.json"; else out="$OUT/${tag}_${scenario}_seed${seed}.json"; fi
  [ -f "$out" ] && return 0
  # shellcheck disable=SC2206  # EVALUATE_ARGS: the extra arguments, none with spaces (flags and KEY=VALUE)
  local args=(--policy "$policy" --scenario "$scenario" --cases "$CASES" --first-case 0 --no-progress
              --json "$out.tmp" $EVALUATE_ARGS)
  [ "$policy" = orca ] || args+=(--model "$model" --seed "$seed")
  sg-dqn-nav evaluate "${args[@]}" >/dev/null || { echo "FAILED: sg-dqn-nav evaluate ${args[*]}" >&2; return 1; }
  python scripts/brief_result.py "$out.tmp" "$out"
  rm -f "$out.tmp"
  echo "$out"
}
export -f evaluate_one
export OUT CASES
export EVALUATE_ARGS="$*"
status=0
grep -v '^#' "$OUT/.todo" | xargs -P "$JOBS" -L 1 bash -c 'evaluate_one "$@"' _ || status=$?
rm -f "$OUT/.todo"
sg-dqn-nav table --results "$OUT"/*.json
exit "$status"
