#!/usr/bin/env bash
# Runs every libFuzzer target for a bounded time, seeded with a corpus built from the reference data in
# tests/data, and fails (exit 1) if any target finds a crash, a sanitizer report, a leak or a broken property.
#   tests/fuzz/run_fuzzers.sh FUZZ_BUILD_DIR [SECONDS_PER_TARGET]
# Environment: VGYRO_FUZZ_SECONDS (default 25, overridden by the second argument);
#              VGYRO_FUZZ_SEED (default 1): libFuzzer's -seed, printed, so that a CI run can be repeated;
#              VGYRO_FUZZ_WORK (default FUZZ_BUILD_DIR/fuzz-work): corpora and crash files are kept there,
#              so a later run continues from the corpus of the earlier one.
# Per target it prints the executions, the time and the corpus size; a crash input is left in
# $VGYRO_FUZZ_WORK/<target>-crash-* and its path printed (reproduce: FUZZ_BUILD_DIR/tests/fuzz/<target> FILE).
set -euo pipefail
src="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="$(cd "${1:?usage: run_fuzzers.sh FUZZ_BUILD_DIR [SECONDS]}" && pwd)"
seconds="${2:-${VGYRO_FUZZ_SECONDS:-25}}"
data="$src/tests/data"
work="${VGYRO_FUZZ_WORK:-$build/fuzz-work}"
bin="$build/tests/fuzz"

say() { echo "run_fuzzers: $*" >&2; }
fail() { say "FAIL: $*"; exit 1; }

[ -d "$data" ] || fail "no reference data at $data"
for t in fuzz_csv_reader fuzz_binary_reader fuzz_model_json fuzz_cli make_seed_corpus; do
  [ -x "$bin/$t" ] || fail "missing $bin/$t (build with: cmake --preset fuzz && cmake --build --preset fuzz)"
done

mkdir -p "$work"
rm -rf "$work/seeds"
"$bin/make_seed_corpus" "$data" "$src" "$work/seeds" >&2 || fail "make_seed_corpus"
# Command-line seeds: one argument per line.
mkdir -p "$work/seeds/cli"
printf 'allan\nx.csv\n--taus\n6148914691236517206\n-o\ny.csv' >"$work/seeds/cli/taus"
printf 'fuse\nx.csv\n--model\nm.json\n--chunk\n16777216\n--sample-rate\nnan\n-o\n-' >"$work/seeds/cli/fuse"
printf 'simulate\n--model\nm.json\n--samples\n99999999999999999999\n--rate\nsin:1:2\n-o\nx.bin' >"$work/seeds/cli/sim"
printf 'NOSUCH\n--help' >"$work/seeds/cli/unknown"
printf 'allan\nx\n--taus\n3/decade\n--estimator\nnonoverlapping\n-o\n-' >"$work/seeds/cli/decade"
printf 'validate\nx.csv\n--holdout\n0.999\n--target-tau\ninf\n--segments\nauto\n--json\n-' >"$work/seeds/cli/validate"
seed="${VGYRO_FUZZ_SEED:-1}"
say "libFuzzer -seed=$seed (set VGYRO_FUZZ_SEED to change it; the same seed and corpus repeat a run)"

# Scratch files of the targets: in memory when possible.
scratch_base=/dev/shm
[ -d "$scratch_base" ] && [ -w "$scratch_base" ] || scratch_base="${TMPDIR:-/tmp}"
scratch="$(mktemp -d "$scratch_base/vgyro-fuzz-run.XXXXXX")"
trap 'rm -rf "$scratch"' EXIT

export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
status=0
summary=()
for pair in csv_reader:csv binary_reader:binary model_json:model cli:cli; do
  target="fuzz_${pair%%:*}"
  kind="${pair##*:}"
  corpus="$work/corpus-$kind"
  mkdir -p "$corpus"
  log="$work/$target.log"
  t0=$SECONDS
  set +e
  # -max_len: big enough for the seeds (heads of the reference files, <= ~6 KB); -timeout: a single input
  # that takes longer than 10 s is a hang; -rss_limit_mb and -malloc_limit_mb: a runaway allocation is a
  # finding. (These are the memory limit under ASan: `ulimit -v` cannot be used with ASan, whose shadow
  # memory needs terabytes of address space; the CLI attack tests use ulimit -v in the plain build.)
  TMPDIR="$scratch" "$bin/$target" -seed="$seed" -max_total_time="$seconds" -max_len=8192 -timeout=10 \
    -rss_limit_mb=2048 -malloc_limit_mb=1024 \
    -print_final_stats=1 -artifact_prefix="$work/$target-" "$corpus" "$work/seeds/$kind" >"$log" 2>&1
  rc=$?
  set -e
  dt=$((SECONDS - t0))
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)"
  rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)"
  files="$(find "$corpus" -type f | wc -l)"
  line="$target: ${execs:-?} executions in ${dt} s (${rate:-?}/s), corpus $files inputs, exit $rc"
  summary+=("$line")
  if [ "$rc" -ne 0 ]; then
    status=1
    say "FAIL: $line"
    grep -E "FUZZ PROPERTY|ERROR: |runtime error|SUMMARY|what\(\)|Test unit written" "$log" | head -n 20 >&2 || true
    say "full log: $log"
  fi
done
for l in "${summary[@]}"; do say "$l"; done
[ "$status" -eq 0 ] || fail "a fuzz target found a problem (inputs in $work)"
say "all targets ran ${seconds} s each without a finding"
