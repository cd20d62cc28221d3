#!/usr/bin/env bash
# Issue 14's goal table, every row in one call on one machine (BENCHMARKS.md, "Issue 14's goals
# in one call"). Run from the repository root with the machine otherwise idle:
#   bash bench/perf/scale_goals.sh [BEFORE_TREE]
# BEFORE_TREE (optional): a source tree to time beside this one in the two Zenoh rows, e.g.
#   git worktree add --detach /tmp/before 2794248^    # main before the host batches
set -euo pipefail
cd "$(dirname "$0")/../.."
export PYTHONPATH=$PWD
PY=${PY:-.venv/bin/python}
TREES=${1:+$1,}.
date -u; lscpu | grep -m1 "Model name" || true
"$PY" -m bench scale --sections init rollout scaling --threads 1          # init, expert, DAGNN (1 thread), growth
"$PY" -m bench scale --sections rollout --runs dagnn-disk-disk --threads 2  # DAGNN on both cores
"$PY" -m bench messaging --n 50 --hosts 2 --steps 50,200 --trees "$TREES" --repeats 4
"$PY" -m bench messaging --n 1000 --hosts 4 --steps 5,20 --trees "$TREES" --repeats 2
date -u
