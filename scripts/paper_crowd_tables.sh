#!/usr/bin/env bash
# Table I and II on the paper's own 1000 test crowds: every committed seed's selected model (the files that
# scripts/six_seed_tables.sh reads) evaluated on test cases 0..999 drawn as the reference code draws them
# (`--sim case_seeds=reference`: RandomState(2100 + case), the same crowds and new goals as the paper's test set),
# then the tables. Each seed's result goes to results/paper_crowds/<policy>_<scenario>_seed<N>.json (metrics and,
# per episode, case, outcome and time); a file that exists is not evaluated again (rerun to resume).
# Usage: scripts/paper_crowd_tables.sh [JOBS]   (JOBS evaluations at once, default 1; one per core)
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/bootstrap.sh" >/dev/null
# shellcheck disable=SC1091
. "$REPO/scripts/env.sh"
cd "$REPO"
JOBS="${1:-1}"
OUT="${PAPER_CROWDS_OUT:-results/paper_crowds}"  # (another folder and fewer CASES: a trial run)
CASES="${CASES:-1000}"
mkdir -p "$OUT"
# One line per evaluation: policy scenario seed model ("-" seed and model for ORCA).
python - <<'EOF' > "$OUT/.todo"
import glob, json, os
from pathlib import Path
files = sorted(glob.glob("results/runs/*/test_metrics.json") + glob.glob("results/runs/*/seed_*/test_metrics.json")
               + glob.glob("results/runs/sweep_*/*/seed_*/test_metrics.json"))
for scenario in ("simple", "complex"):
    print("orca", scenario, "-", "-")
for f in files:
    if "_shipped" in f:  # not one of the six-seed runs (six_seed_tables.sh leaves it out too)
        continue
    d = json.loads(Path(f).read_text())
    if "policy" not in d:  # the first sweep format names policy and seed by its folders
        group, seed = Path(f).parent.parent.name, Path(f).parent.name
        d["policy"] = next(p for p in ("sg_dqn", "dueling_dqn", "lm_sarl", "mp_rgl") if group.startswith(p + "_"))
        d["scenario"], d["seed"] = group[len(d["policy"]) + 1:], int(seed[5:])
    folder = os.path.dirname(f)
    found = ([os.path.join(folder, d["archived_model"])] if d.get("archived_model") else []) + \
        sorted(glob.glob(folder + "/selected_ckpt_*.pt")) + [d.get("model") or ""]
    model = next((m for m in found if m and os.path.exists(m)), None)
    if model is None:
        print(f"# {f}: its selected checkpoint was not committed ({d.get('model')}): left out")
        continue
    print(d["policy"], d["scenario"], d["seed"], model)
EOF
grep '^#' "$OUT/.todo" >&2 || true
evaluate_one() {
  local policy=$1 scenario=$2 seed=$3 model=$4 out
  if [ "$policy" = orca ]; then out="$OUT/orca_${scenario}.json"; else out="$OUT/${policy}_${scenario}_seed${seed}.json"; fi
  [ -f "$out" ] && return 0
  local args=(--policy "$policy" --scenario "$scenario" --cases "$CASES" --first-case 0 --sim case_seeds=reference
              --no-progress --json "$out.tmp")
  [ "$policy" = orca ] || args+=(--model "$model" --seed "$seed")
  sg-dqn-nav evaluate "${args[@]}" >/dev/null
  # keep per episode what a paired comparison needs (case, outcome, time), not every step's reward
  python -c 'import json, sys; d = json.load(open(sys.argv[1]))
d["episodes"] = [{k: e[k] for k in ("case_id", "outcome", "time")} for e in d["episodes"]]
json.dump(d, open(sys.argv[2], "w"))' "$out.tmp" "$out"
  rm -f "$out.tmp"
  echo "$out"
}
export -f evaluate_one
export OUT CASES
grep -v '^#' "$OUT/.todo" | xargs -P "$JOBS" -L 1 bash -c 'evaluate_one "$@"' _
rm -f "$OUT/.todo"
sg-dqn-nav table --results "$OUT"/*.json
