"""An `sg-dqn-nav evaluate --json` file with each episode cut to what a paired comparison needs (case, outcome, time):
the per-step rewards would make a committed 1000-case result 2.7 MB. Usage: python scripts/brief_result.py IN OUT"""
import json
import sys

data = json.load(open(sys.argv[1]))
data["episodes"] = [{k: e[k] for k in ("case_id", "outcome", "time")} for e in data["episodes"]]
json.dump(data, open(sys.argv[2], "w"))
