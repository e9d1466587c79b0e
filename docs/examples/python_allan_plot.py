#!/usr/bin/env python3
# %% [markdown]
# # Allan deviation of a gyro array in Python (vgyro)
#
# A notebook-style script (cells marked `# %%`, as Jupyter / VS Code read them): simulate or read an
# array record, compute every gyro's Allan deviation with its 68 % bounds, fit the array noise model,
# fuse the array into the OLC virtual gyro, and plot everything with matplotlib (Agg backend, no display).
#
#     PYTHONPATH=build/release/python /usr/bin/python3 docs/examples/python_allan_plot.py [--record REC] [-o allan.png]
#
# Units: rates in rad/s, tau in s, ADEV plotted in deg/h (1 rad/s = 180/pi * 3600 deg/h).

# %%
import argparse
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import vgyro  # noqa: E402

ap = argparse.ArgumentParser(description="Allan plot of a gyro array with vgyro")
ap.add_argument("--record", help="record file (CSV or binary, see docs/record_formats.md); default: simulate")
ap.add_argument("--samples", type=int, default=1 << 20, help="epochs to simulate (T = 1 s) without --record")
ap.add_argument("-o", "--output", default="allan_python.png")
args = ap.parse_args()

# %% [markdown]
# ## 1. The record: N x g rates in rad/s
# Without a record, the 6-gyro reference array of MATH.md §8 (the same data as `vgyro demo`).

# %%
if args.record:
    rec = vgyro.read_record(args.record)
    rates, T, names = rec.rates_rad_s, rec.sample_period_s, rec.names
    print(rec.timing["summary"])
else:
    truth = vgyro.Model.reference_six_gyro()
    rates, T, names = vgyro.simulate(truth, args.samples, seed=1), truth.sample_period_s, truth.names
print(f"{rates.shape[0]} epochs x {rates.shape[1]} gyros, T = {T} s")

# %% [markdown]
# ## 2. Allan deviation (overlapping, allantools' oadev) with chi-square bounds

# %%
a = vgyro.allan(rates, T, estimator="overlapping", taus="octave", names=names)
to_deg_h = 180.0 / math.pi * 3600.0

# %% [markdown]
# ## 3. Noise model fit (joint, with standard errors) and the OLC virtual gyro

# %%
cal = vgyro.calibrate(rates, T, method="joint")
print(cal.report())
fuser = vgyro.Fuser(cal.model, kind="olc")
fused = fuser.update_batch(rates).rate_rad_s
av = vgyro.allan(fused, T, estimator="overlapping", taus="octave", names=["olc"])
pred = fuser.predicted()
print(f"OLC predicted: ARW PSD {pred['arw_psd_rad2_per_s']:.3e} rad^2/s, "
      f"RRW PSD {pred['rrw_psd_rad2_per_s3']:.3e} rad^2/s^3")

# %% [markdown]
# ## 4. The plot: measured ADEV with 68 % bounds, fitted model curves, virtual gyro

# %%
fig, ax = plt.subplots(figsize=(8, 5.5))
tau = a.tau_s
model_adev = cal.model.adev_rad_s(tau)
for i, name in enumerate(a.names):
    lo = (a.adev_rad_s[:, i] - a.adev_lo_rad_s[:, i]) * to_deg_h
    hi = (a.adev_hi_rad_s[:, i] - a.adev_rad_s[:, i]) * to_deg_h
    line = ax.errorbar(tau, a.adev_rad_s[:, i] * to_deg_h, yerr=[lo, hi], fmt="o", ms=3, lw=0.8, label=name)
    ax.plot(tau, model_adev[:, i] * to_deg_h, "-", lw=0.8, color=line[0].get_color(), alpha=0.7)
ax.errorbar(av.tau_s, av.adev_rad_s[:, 0] * to_deg_h,
            yerr=[(av.adev_rad_s[:, 0] - av.adev_lo_rad_s[:, 0]) * to_deg_h,
                  (av.adev_hi_rad_s[:, 0] - av.adev_rad_s[:, 0]) * to_deg_h],
            fmt="s", ms=4, color="k", label="OLC virtual gyro")
olc_theory = np.sqrt(pred["arw_psd_rad2_per_s"] / av.tau_s + pred["rrw_psd_rad2_per_s3"] * av.tau_s / 3.0)
ax.plot(av.tau_s, olc_theory * to_deg_h, "k--", lw=1, label="OLC predicted")
ax.set_xscale("log")
ax.set_yscale("log")
ax.set_xlabel("tau [s]")
ax.set_ylabel("Allan deviation [deg/h]")
ax.set_title("Gyro array: Allan deviation (68 % bounds), fitted model, OLC virtual gyro")
ax.grid(True, which="both", alpha=0.3)
ax.legend(fontsize=8, ncol=2)
fig.tight_layout()
fig.savefig(args.output, dpi=120)
print("wrote", args.output)
