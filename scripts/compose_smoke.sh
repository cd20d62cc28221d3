#!/usr/bin/env bash
# Compose smoke test, for real: generate the compose file for N = 4 agents on 2 hosts (`vgai
# compose`: one service, uid and credentials per agent host), build the image, run 30 steps with
# `docker compose up --exit-code-from world`, decode the MCAP with vgai's reader, check every
# container's exit status; then a run whose world fails (no agent, VGAI_START_WAIT=5) must end
# by itself with the world's status 3 and its error; tear down, and print the timings. Needs a
# Docker engine and Compose v2.
#   bash scripts/compose_smoke.sh     # VGAI_N / VGAI_HOSTS / VGAI_STEPS / VGAI_RUN override the run
# Machine-specific settings (mirrors, a local base image) belong in docker-compose.override.yml,
# which compose picks up by itself. PYTHON: the interpreter that decodes the MCAP (default .venv).
set -euo pipefail
cd "$(dirname "$0")/.."

VGAI_N=${VGAI_N:-4} VGAI_HOSTS=${VGAI_HOSTS:-2}  # this script's, for `vgai compose`
export VGAI_STEPS=${VGAI_STEPS:-30} VGAI_RUN=${VGAI_RUN:-smoke}
export VGAI_UID=${VGAI_UID:-$(id -u)} VGAI_GID=${VGAI_GID:-$(id -g)}
export COMPOSE_PROJECT_NAME=${COMPOSE_PROJECT_NAME:-vgai-smoke}
PY=${PYTHON:-.venv/bin/python}
MCAP=recordings/$VGAI_RUN/run.mcap
LOG=$(mktemp -t vgai-compose-smoke.XXXXXX.log)
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
fail() { echo "compose smoke: FAILED: $*" >&2; echo "(compose log: $LOG)" >&2; exit 1; }

docker compose version >/dev/null 2>&1 || fail "needs Compose v2 (docker compose)"
FAILP=$COMPOSE_PROJECT_NAME-fail  # the failing run's own project, so it starts from nothing
# N lives in the file: this run's, beside docker-compose.yml (relative paths resolve there),
# with the machine's own override if there is one
GEN=docker-compose.smoke-$$.yml
"$PY" -m vgai compose --n "$VGAI_N" --hosts "$VGAI_HOSTS" --out "$GEN" >>"$LOG" 2>&1 \
  || fail "vgai compose --n $VGAI_N --hosts $VGAI_HOSTS"
export COMPOSE_FILE=$GEN
[ -f docker-compose.override.yml ] && COMPOSE_FILE=$COMPOSE_FILE:docker-compose.override.yml
down() {
  docker compose down --remove-orphans --volumes --timeout 10 >/dev/null 2>&1 || true
  docker compose -p "$FAILP" down --remove-orphans --volumes --timeout 10 >/dev/null 2>&1 || true
}
finish() { down; rm -f "$GEN"; }
trap finish EXIT
down
rm -rf "recordings/$VGAI_RUN" "recordings/$VGAI_RUN-fail"
mkdir -p recordings checkpoints

t0=$(now)
docker compose build >>"$LOG" 2>&1 || fail "build"
t1=$(now)
# Containers first, then the run: creating many is slow on some storage drivers, and the run's
# own timing should not include it.
docker compose create >>"$LOG" 2>&1 || fail "create"
t2=$(now)
set +e
docker compose up --exit-code-from world >>"$LOG" 2>&1
rc=$?
set -e
t3=$(now)
[ "$rc" -eq 0 ] || { tail -40 "$LOG" >&2; fail "docker compose up exited $rc (the world's status)"; }
grep -q "Aborting on container exit" "$LOG" || fail "compose did not end the run on the world's exit"

# Every container's exit status: the world's decides the run, but none may have failed.
bad=0
for id in $(docker compose ps -a -q); do
  read -r name code < <(docker inspect -f '{{.Name}} {{.State.ExitCode}}' "$id")
  echo "  ${name#/}: exit $code"
  [ "$code" -eq 0 ] || bad=1
done
[ "$bad" -eq 0 ] || fail "a container exited non-zero"

# The recording, decoded with vgai's reader: N agents, every step, the end message, all actions.
[ -s "$MCAP" ] || fail "no recording at $MCAP"
[ "$(stat -c %u "$MCAP")" = "$VGAI_UID" ] || fail "$MCAP is not owned by uid $VGAI_UID"
"$PY" - "$MCAP" "$VGAI_N" "$VGAI_STEPS" <<'EOF' || fail "recording check"
import sys
from vgai_world.recording import load_run

path, n, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
run = load_run(path)
assert not run.recording.truncated, run.recording.problem
assert run.n == n and len(run.steps) == steps and run.end is not None, (run.n, len(run.steps))
assert all(len(run.actions[t]) == n for t in range(steps)), "missing actions"
print(f"  {path}: N={run.n}, {len(run.steps)} steps, end message present")
EOF

# A failing world ends the run too: no agent comes, the world gives up after VGAI_START_WAIT
# with exit 3 and says why; compose stops router and recorder and returns the world's status.
t4=$(now)
set +e
VGAI_RUN=$VGAI_RUN-fail VGAI_START_WAIT=5 \
  docker compose -p "$FAILP" up --exit-code-from world world >"$LOG.fail" 2>&1  # no agent host
frc=$?
set -e
t5=$(now)
cat "$LOG.fail" >>"$LOG"
[ "$frc" -eq 3 ] || { tail -40 "$LOG.fail" >&2; fail "a failing world: up exited $frc, not 3"; }
grep -q "did not appear" "$LOG.fail" || fail "a failing world: its error is not in the log"
echo "  a failing world (no agent, VGAI_START_WAIT=5): up exited 3 with the world's error"
for id in $(docker compose -p "$FAILP" ps -q); do  # -q without -a: running ones
  fail "a failing world left $(docker inspect -f '{{.Name}}' "$id") running"
done

t6=$(now)
finish
trap - EXIT
t7=$(now)
size=$(docker image inspect -f '{{.Size}}' vgai:latest | awk '{ printf "%.2f GB", $1 / 1e9 }')
echo "compose smoke: ok (N=$VGAI_N, $VGAI_STEPS steps)"
echo "  build $(secs "$t0" "$t1") s, create $(secs "$t1" "$t2") s, up to the world's exit" \
     "$(secs "$t2" "$t3") s, failing run $(secs "$t4" "$t5") s, down $(secs "$t6" "$t7") s;" \
     "image vgai:latest $size"
rm -f "$LOG" "$LOG.fail"
