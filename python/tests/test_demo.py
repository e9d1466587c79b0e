# The 6-gyro demo pipeline in Python reproduces `vgyro demo` (tools/cmd_demo.cc): the same simulated
# record (bit for bit), the same paper and joint models, the same standard errors, the same fuser
# predictions and weights, and the same Kalibr file. The C++ and Python routes run the same library
# code on the same numbers, so they must agree to rounding; 1e-12 relative (the tolerance)
# allows for the 17-digit JSON round trip (exact) and nothing else.
import json
import subprocess

import numpy as np
import pytest

import vgyro

RTOL = 1e-12


def close(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.max(np.abs(b)) if b.size else 0.0
    np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale)


@pytest.fixture(scope="module")
def demo(tmp_path_factory, vgyro_exe):
    out = tmp_path_factory.mktemp("demo")
    # The 6-gyro part only: the 28-gyro section (--large-array-samples) has its own test (tests/tools/demo_test.cc).
    subprocess.run([vgyro_exe, "demo", "--out-dir", str(out), "--quiet", "--write-record",
                    "--large-array-samples", "0"], check=True,
                   stdout=subprocess.DEVNULL)
    return out


@pytest.fixture(scope="module")
def pipeline():
    truth = vgyro.Model.reference_six_gyro()
    rates = vgyro.simulate(truth, 1 << 20, seed=1)
    return {
        "truth": truth,
        "rates": rates,
        "paper": vgyro.calibrate(rates, truth.sample_period_s, method="paper"),
        "joint": vgyro.calibrate(rates, truth.sample_period_s, method="joint"),
    }


def test_same_record(demo, pipeline):
    rec = vgyro.read_record(demo / "record.bin")
    np.testing.assert_array_equal(rec.rates_rad_s, pipeline["rates"])


@pytest.mark.parametrize("method", ["paper", "joint"])
def test_same_models(demo, pipeline, method):
    ref = json.loads((demo / f"model_{method}.json").read_text())
    cal = pipeline[method]
    close(cal.R_rad2_per_s, ref["R_rad2_per_s"])
    close(cal.Q_rad2_per_s3, ref["Q_rad2_per_s3"])
    fit = cal.model.fit
    assert fit["method"] == ref["fit"]["method"] == method
    assert fit["estimator"] == ref["fit"]["estimator"]
    assert fit["scales_m"] == ref["fit"]["scales_m"]
    assert fit["termination"] == ref["fit"]["termination"]
    assert fit["notes"] == ref["fit"]["notes"]
    close(fit["chi2_per_dof"], ref["fit"]["chi2_per_dof"])
    se_ref = ref["fit"].get("stderr", {})
    assert sorted(fit["stderr_by_param"]) == sorted(se_ref)
    for k, v in se_ref.items():
        close(fit["stderr_by_param"][k], v)
    loaded = vgyro.Model.load(str(demo / f"model_{method}.json"), allow_non_psd=True)
    np.testing.assert_array_equal(loaded.Q_rad2_per_s3, cal.Q_rad2_per_s3)  # 17 digits: exact


def test_same_fusers(demo, pipeline):
    cmp = json.loads((demo / "comparison.json").read_text())
    model = pipeline["joint"].model
    assert len(cmp["fusers"]) >= 4
    for f in cmp["fusers"]:
        fuser = vgyro.Fuser(model, kind=f["name"])
        p = fuser.predicted()
        close(p["arw_psd_rad2_per_s"], f["predicted"]["R_rad2_per_s"])
        close(p["rrw_psd_rad2_per_s3"], f["predicted"]["Q_rad2_per_s3"])
        if "weights" in f and len(f["weights"]):
            close(fuser.weights, f["weights"])
    close(model.arw_bound_rad2_per_s(), cmp["bounds"]["R_rad2_per_s"])
    close(model.drift_bound_rad2_per_s3(), cmp["bounds"]["Q_rad2_per_s3"])


def test_same_kalibr_file(demo, pipeline):
    ref = (demo / "imu_olc.yaml").read_text()
    source = next(line for line in ref.splitlines() if line.startswith("# from: "))[len("# from: "):]
    assert vgyro.to_kalibr(pipeline["joint"].model, fuser="olc", source=source) == ref
