#!/usr/bin/env bash
# A train run's seeds -> the six-seed archive layout (what `scripts/six_seed_tables.sh` reads), one seed after the
# other: `sg-dqn-nav select` on validation cases 0..999 (the top K of the run's own validation log, from episode
# MIN on), `evaluate` of the chosen checkpoint on test cases 0..999 with the seed's number, then
# `scripts/archive_train_seed.py`. A seed whose select or test fails is named and skipped; the exit status is 1 then.
#
# Usage: scripts/select_test_archive.sh [--policy P] [--min-episode MIN] [--top K] [--work DIR] \
#            SCENARIO RUN ARCHIVE "TRAINED_WITH" SEED...
#   RUN      the train run's --out folder (seed_<N>/ inside), ARCHIVE the folder that gets seed_<N>/
#   TRAINED_WITH  the training command, recorded in each seed's test_metrics.json
#   defaults: --policy sg_dqn --min-episode 1000 --top 4 --work /tmp/select_test_archive/<run name>
set -uo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
policy=sg_dqn min_episode=1000 top=4 work=
while [[ $# -gt 0 && $1 == --* ]]; do
  case $1 in
    --policy) policy=$2 ;;
    --min-episode) min_episode=$2 ;;
    --top) top=$2 ;;
    --work) work=$2 ;;
    *) echo "unknown option $1 (see the usage at the top of $0)" >&2; exit 2 ;;
  esac
  shift 2
done
if [[ $# -lt 5 ]]; then
  echo "usage: $0 [--policy P] [--min-episode MIN] [--top K] [--work DIR] SCENARIO RUN ARCHIVE TRAINED_WITH SEED..." >&2
  exit 2
fi
scenario=$1 run=$2 archive=$3 trained_with=$4
shift 4
[[ -d $run ]] || { echo "$run: no such train run folder" >&2; exit 2; }
work=${work:-/tmp/select_test_archive/$(basename "$run")_min$min_episode}
mkdir -p "$work" "$archive"
# shellcheck disable=SC1091
. "$REPO/scripts/env.sh"
failed=0
for seed in "$@"; do
  dir=$run/seed_$seed
  if ! sg-dqn-nav select "$dir" --min-episode "$min_episode" --top "$top" --json "$work/seed_${seed}_select.json" \
      > "$work/seed_${seed}_select.log" 2>&1; then
    echo "seed $seed: select failed ($work/seed_${seed}_select.log)" >&2; failed=1; continue
  fi
  chosen=$(python -c "import json, sys; print(json.load(open(sys.argv[1]))['selected'])" "$work/seed_${seed}_select.json")
  if ! sg-dqn-nav evaluate --policy "$policy" --scenario "$scenario" --model "$chosen" --seed "$seed" --cases 1000 \
      --first-case 0 --no-progress --json "$work/seed_${seed}_test.json" > "$work/seed_${seed}_test.log" 2>&1; then
    echo "seed $seed: test failed ($work/seed_${seed}_test.log)" >&2; failed=1; continue
  fi
  python "$REPO/scripts/archive_train_seed.py" "$dir" "$work/seed_${seed}_select.json" "$work/seed_${seed}_test.json" \
    "$archive/seed_$seed" --trained-with "$trained_with" || { failed=1; continue; }
  cp "$work/seed_${seed}_select.log" "$archive/seed_$seed/select.log"
  python - "$archive/seed_$seed/test_metrics.json" "$seed" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
print(f"seed {sys.argv[2]}: episode {m['selected_episode']}, test {m['success']:.3f} / {m['nav_time']:.2f} s, "
      f"archived in {sys.argv[1].rsplit('/', 1)[0]}")
PY
done
exit $failed
