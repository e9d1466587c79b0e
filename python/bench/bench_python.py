#!/usr/bin/env python3
"""Speed of the Python API against the C++ calls it wraps, measured in the same run (issue 19):
  - vgyro.allan on N = 1e7 samples (one gyro, octave scales, bounds included): overhead <= 5 %;
  - vgyro.Fuser.update_batch (OLC, the 6-gyro array): >= 100 M gyro-samples/s.
The C++ side is python/bench/cpp_timing.cc (target vgyro_python_bench_cpp), which makes the same library
calls on the same simulated data (same model, seed, length). Python and C++ blocks of REPS repetitions
alternate ROUNDS times. Reported per side: the minimum and median of the wall time and of the calling
thread's CPU time (time.thread_time / CLOCK_THREAD_CPUTIME_ID: on a shared, overloaded machine the wall time
mostly measures waiting for a core), and the machine load from `uptime` before and after. The overhead and
throughput verdicts use the CPU-time minima.

    PYTHONPATH=build/release/python /usr/bin/python3 python/bench/bench_python.py \
        --cpp build/release/python/bench/vgyro_python_bench_cpp
"""
import argparse
import statistics
import subprocess
import sys
import time

import numpy as np

import vgyro


def uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return "(uptime not available)"


def timed(body, reps):
    t, c = [], []
    check = None
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.thread_time()
        check = body()
        c.append(time.thread_time() - c0)
        t.append(time.perf_counter() - t0)
    return t, c, check


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cpp", required=True, help="path of vgyro_python_bench_cpp")
    ap.add_argument("--n-allan", type=int, default=10_000_000)
    ap.add_argument("--n-fuse", type=int, default=1 << 20)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()

    print("load before:", uptime())
    six = vgyro.Model.reference_six_gyro()
    y1 = vgyro.simulate(six.subset([0]), a.n_allan, seed=1)
    y6 = vgyro.simulate(six, a.n_fuse, seed=1)
    fuser = vgyro.Fuser(six, kind="olc")
    block = 1 << 16
    out = fuser.update_batch(y6[:block])  # the reusable output buffer of one block

    def allan(est):
        r = vgyro.allan(y1, 1.0, estimator=est)
        return float(r.adev_rad_s.sum() + r.edf.sum())

    def olc_whole():
        return float(fuser.update_batch(y6).rate_rad_s.sum())

    def olc_blocks():
        s = 0.0
        for k in range(0, a.n_fuse - block + 1, block):
            fuser.update_batch(y6[k:k + block], out=out)
            s += out.rate_rad_s[0]
        return s

    py_cases = {"allan_overlapping": lambda: allan("overlapping"),
                "allan_nonoverlapping": lambda: allan("nonoverlapping"),
                "olc_batch_whole": olc_whole, "olc_batch_blocks": olc_blocks}
    py = {k: {"wall": [], "cpu": []} for k in py_cases}
    cpp = {k: {"wall": [], "cpu": [], "wall_med": [], "cpu_med": []} for k in py_cases}
    checks = {}
    for _ in range(a.rounds):
        for k, body in py_cases.items():
            t, c, chk = timed(body, a.reps)
            py[k]["wall"] += t
            py[k]["cpu"] += c
            checks.setdefault(k, {})["py"] = chk
        res = subprocess.run([a.cpp, str(a.n_allan), str(a.n_fuse), str(a.reps)], capture_output=True, text=True,
                             check=True)
        for line in res.stdout.splitlines():
            name, wmin, wmed, cmin, cmed, chk = line.split()
            cpp[name]["wall"].append(float(wmin))
            cpp[name]["wall_med"].append(float(wmed))
            cpp[name]["cpu"].append(float(cmin))
            cpp[name]["cpu_med"].append(float(cmed))
            checks[name]["cpp"] = float(chk)
    print("load after: ", uptime())

    print(f"\n{'case':21s} {'CPU min py / C++ [ms]':>24s} {'ratio':>6s} {'CPU median py / C++':>22s}"
          f" {'wall min py / C++':>20s} {'wall median py / C++':>22s}   CPU-time throughput py / C++")
    ok = True
    for k in py_cases:
        pc, cc = min(py[k]["cpu"]), min(cpp[k]["cpu"])
        pcm, ccm = statistics.median(py[k]["cpu"]), statistics.median(cpp[k]["cpu_med"])
        pw, cw = min(py[k]["wall"]), min(cpp[k]["wall"])
        pwm, cwm = statistics.median(py[k]["wall"]), statistics.median(cpp[k]["wall_med"])
        extra = ""
        if k.startswith("olc"):
            samples = 6 * (a.n_fuse if k == "olc_batch_whole" else (a.n_fuse // block) * block)
            extra = f"   {samples / pc / 1e6:.0f} / {samples / cc / 1e6:.0f} M gyro-samples/s"
        print(f"{k:21s} {pc * 1e3:11.2f} / {cc * 1e3:9.2f} {pc / cc:6.3f} {pcm * 1e3:10.2f} / {ccm * 1e3:9.2f}"
              f" {pw * 1e3:9.2f} / {cw * 1e3:8.2f} {pwm * 1e3:10.2f} / {cwm * 1e3:9.2f}{extra}")
        if k.startswith("allan"):
            c = checks[k]
            if abs(c["py"] - c["cpp"]) > 1e-9 * abs(c["cpp"]):
                print(f"  MISMATCH: {k} python checksum {c['py']!r} != C++ {c['cpp']!r}")
                ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
