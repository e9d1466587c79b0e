# mimu4444_static.awk: OpenShoe MIMU4444 raw packets -> board-frame gyro rates (rad/s) of the static segments.
# Input: the decoded packet CSV of tests/data/mimu4444_exp1 (header, then packet_counter,
# timestamp_ticks_64MHz, and per IMU k = 1..8: acc x y z, gyro x y z, all raw int16 counts).
# Output (stdout): CSV with header t_s,imu1_x,imu1_y,imu1_z,...,imu8_z; segment list on stderr.
#
# 1. Scale: MPU-9150 at +-2000 deg/s full scale: rate [deg/s] = counts / 16.4, so
#    rad/s = counts * pi / (180 * 16.4) = counts * 1.0642251e-3 (quantum 0.061 deg/s).
# 2. Mounting: IMUs 1, 3, 5, 7 sit on the top of the board with their axes along the board's; IMUs 2, 4,
#    6, 8 sit underneath, turned over: board (x, y, z) = (-y, -x, -z) of the chip. Found from the data, not
#    assumed: during the rotations the correlation of IMU k's axes with IMU 1's is +1.000 on the diagonal
#    for odd k, and -1.000 for (x1, y_k), (y1, x_k), (z1, z_k) for even k (|corr| < 0.17 elsewhere).
# 3. Static segments: the board-frame mean of the 8 IMUs per axis, minus its most frequent value (the static
#    bias of the mean), must stay below STATIC_DPS (default 1 deg/s) on all axes; 1 s next to any motion
#    is dropped, and runs shorter than MIN_S (default 10 s) are ignored.
# 4. Each segment is de-meaned per gyro (removing the turn-on bias and the orientation's g-sensitivity and
#    Earth-rate projection) and the segments are concatenated on a uniform grid t_s = k T, T = 16 ms
#    (62.5 Hz; the 64 MHz time stamps confirm it: mean step 1,024,000 ticks, 32-bit wrap handled by
#    ignoring them). The de-meaning removes every variation slower than a segment (20-33 s), so this
#    record can show white noise (ARW), quantization and cross-correlation, and it cannot identify rate
#    random walk.
BEGIN {
  FS = ",";
  if (STATIC_DPS == "") STATIC_DPS = 1.0;
  if (MIN_S == "") MIN_S = 10;
  T = 0.016;
  SCALE = 3.14159265358979323846 / (180.0 * 16.4);
  GUARD = int(1.0 / T + 0.5);
}
FNR == 1 { next }  # header
{
  n++;
  for (a = 0; a < 3; a++) sum[a] = 0;
  for (k = 1; k <= 8; k++) {
    gx = $(6 + 6 * (k - 1)); gy = $(7 + 6 * (k - 1)); gz = $(8 + 6 * (k - 1));
    if (k % 2 == 0) { bx = -gy; by = -gx; bz = -gz } else { bx = gx; by = gy; bz = gz }
    v[n, k, 0] = bx; v[n, k, 1] = by; v[n, k, 2] = bz;
    sum[0] += bx; sum[1] += by; sum[2] += bz;
  }
  for (a = 0; a < 3; a++) { mean[n, a] = sum[a] / 8; hist[a, int(sum[a] / 8 + (sum[a] >= 0 ? 0.5 : -0.5))]++ }
}
END {
  for (a = 0; a < 3; a++) {  # mode of the board mean per axis
    best = -1;
    for (key in hist) { split(key, p, SUBSEP); if (p[1] == a && hist[key] > best) { best = hist[key]; mode[a] = p[2] } }
  }
  lim = STATIC_DPS * 16.4;
  for (i = 1; i <= n; i++) {
    moving[i] = 0;
    for (a = 0; a < 3; a++) { d = mean[i, a] - mode[a]; if (d > lim || d < -lim) moving[i] = 1 }
  }
  for (i = 1; i <= n; i++) keep[i] = 1;
  for (i = 1; i <= n; i++) if (moving[i]) for (j = i - GUARD; j <= i + GUARD; j++) if (j >= 1 && j <= n) keep[j] = 0;
  printf "t_s";
  for (k = 1; k <= 8; k++) printf ",imu%d_x,imu%d_y,imu%d_z", k, k, k;
  printf "\n";
  out = 0; segs = 0; i = 1;
  while (i <= n) {
    if (!keep[i]) { i++; continue }
    j = i; while (j + 1 <= n && keep[j + 1]) j++;
    len = j - i + 1;
    if (len * T >= MIN_S) {
      segs++;
      for (k = 1; k <= 8; k++) for (a = 0; a < 3; a++) {
        s = 0; for (e = i; e <= j; e++) s += v[e, k, a];
        mu[k, a] = s / len;
      }
      for (e = i; e <= j; e++) {
        printf "%.3f", out * T;
        for (k = 1; k <= 8; k++) for (a = 0; a < 3; a++) printf ",%.9g", (v[e, k, a] - mu[k, a]) * SCALE;
        printf "\n";
        out++;
      }
      printf "segment %d: packets %d..%d (%.1f s)\n", segs, i, j, len * T > "/dev/stderr";
    }
    i = j + 1;
  }
  printf "%d static segments, %d epochs (%.1f s) of %d (%.1f s)\n", segs, out, out * T, n, n * T > "/dev/stderr";
}
