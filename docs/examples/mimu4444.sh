#!/usr/bin/env bash
# The real 8-IMU array (OpenShoe MIMU4444; one experiment is in tests/data/mimu4444_exp1) through vgyro:
# counts -> rad/s with the mounting signs, static segments only, then `vgyro allan` and `vgyro calibrate`.
# See docs/real_data.md.
#   docs/examples/mimu4444.sh COUNTS_CSV[.gz] [OUT_DIR] [VGYRO]
# e.g. docs/examples/mimu4444.sh tests/data/mimu4444_exp1/exp_1_counts.csv.gz mimu4444_out build/release/tools/vgyro
set -euo pipefail
HERE=$(dirname "$0")
usage() { echo "usage: mimu4444.sh COUNTS_CSV[.gz] [OUT_DIR] [VGYRO]" >&2; exit 2; }
[ $# -ge 1 ] || usage
COUNTS=$1
OUT=${2:-mimu4444_out}
VGYRO=${3:-vgyro}
if [ -d "$COUNTS" ]; then
  echo "mimu4444.sh: $COUNTS is a folder; give the decoded packet file (e.g. $COUNTS/exp_1_counts.csv.gz)" >&2
  exit 2
fi
[ -r "$COUNTS" ] || { echo "mimu4444.sh: cannot read the packet file $COUNTS" >&2; exit 2; }
command -v "$VGYRO" >/dev/null 2>&1 || { echo "mimu4444.sh: no vgyro executable at $VGYRO (third argument)" >&2; exit 2; }
case "$COUNTS" in
  *.gz) CAT=(zcat) ;;
  *) CAT=(cat) ;;
esac
mkdir -p "$OUT"

# 1. Raw int16 counts -> board-frame rad/s (counts * pi / (180 * 16.4); IMUs 2, 4, 6, 8 are mounted upside
#    down: board (x, y, z) = (-y, -x, -z) of the chip), static segments only, each de-meaned, concatenated.
"${CAT[@]}" "$COUNTS" | awk -f "$HERE/mimu4444_static.awk" > "$OUT/static_rad_s.csv" 2> "$OUT/segments.txt"
tail -n 1 "$OUT/segments.txt"

# 2. Allan deviation of all 24 gyros (8 IMUs x 3 board axes), with the Allan covariances.
"$VGYRO" allan "$OUT/static_rad_s.csv" --covariance -o "$OUT/allan.csv"

# 3. The board-z array (8 gyros measuring the same axis): joint fit with a full white-noise matrix R.
#    Rate random walk cannot be identified from this record; vgyro refuses the model (exit 4) unless told
#    to accept white-noise-only results, which is what this example does, on purpose, with the refusal shown first.
Z=imu1_z,imu2_z,imu3_z,imu4_z,imu5_z,imu6_z,imu7_z,imu8_z
if "$VGYRO" calibrate "$OUT/static_rad_s.csv" --columns "$Z" --method joint --full-r -q -o "$OUT/z_model.json"; then
  echo "unexpected: rate random walk reported as identified" >&2
else
  echo "vgyro calibrate refused to report rate random walk (exit $?), as it should for this record"
fi
"$VGYRO" calibrate "$OUT/static_rad_s.csv" --columns "$Z" --method joint --full-r --allow-unidentified \
  -o "$OUT/z_model.json" --report "$OUT/report"
