#!/usr/bin/env bash
# docs/examples/mimu4444.sh fails early and says why when its input is missing (issue 13 item 5):
#   tests/example_script_check.sh SOURCE_DIR SCRATCH_DIR
# (the successful run on the real record is RealData.ExampleScriptRunsAllanAndCalibrate).
set -uo pipefail
src="$1"
scratch="$2"
script="$src/docs/examples/mimu4444.sh"
mkdir -p "$scratch"
fail=0
expect() {  # expect WHAT STATUS PATTERN -- ARGS...: the script exits STATUS, stderr matches PATTERN
  local what="$1" want="$2" pattern="$3"
  shift 4
  local err rc
  err="$(bash "$script" "$@" 2>&1 >/dev/null)"
  rc=$?
  if [ "$rc" -ne "$want" ] || ! grep -q -- "$pattern" <<<"$err"; then
    echo "example_script: FAIL: $what: exit $rc (want $want), stderr: $err" >&2
    fail=1
  else
    echo "example_script: $what: exit $rc, \"$err\""
  fi
}
expect "no argument" 2 "usage: mimu4444.sh" --
expect "missing file" 2 "cannot read the packet file $scratch/none.csv.gz" -- "$scratch/none.csv.gz" "$scratch/out"
expect "a folder" 2 "is a folder" -- "$scratch" "$scratch/out"
touch "$scratch/empty.csv"
expect "no vgyro" 2 "no vgyro executable" -- "$scratch/empty.csv" "$scratch/out" "$scratch/no-such-vgyro"
[ ! -e "$scratch/out" ] || { echo "example_script: FAIL: an output folder was created before the checks" >&2; fail=1; }
exit "$fail"
