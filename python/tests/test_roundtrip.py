# Round trips (records, models, JSON, Kalibr) and agreement between the bound API's parts.
import math

import numpy as np
import pytest

import vgyro


@pytest.mark.parametrize("name", ["rec.csv", "rec.csv.gz", "rec.bin", "rec.bin.gz"])
def test_record_round_trip(tmp_path, name, six_gyro_record):
    y = six_gyro_record[:1000]
    path = tmp_path / name
    vgyro.write_record(path, y, 0.01, names=[f"gyro{i}" for i in range(6)])
    rec = vgyro.read_record(path)
    np.testing.assert_array_equal(rec.rates_rad_s, y)  # 17 digits / float64: exact
    assert rec.names == [f"gyro{i}" for i in range(6)]
    assert rec.sample_period_s == pytest.approx(0.01, rel=1e-12)
    assert rec.rates_rad_s.shape == (1000, 6) and rec.rates_rad_s.flags["C_CONTIGUOUS"]
    if name.startswith("rec.csv"):
        np.testing.assert_allclose(rec.t_s, np.arange(1000) * 0.01, rtol=0, atol=1e-12)
    assert rec.timing["epochs"] == 1000 and rec.timing["gaps"] == 0
    assert rec.timing["compressed"] == name.endswith(".gz")


def test_read_record_units_and_columns(tmp_path):
    p = tmp_path / "deg.csv"
    p.write_text("t_s,a,b\n0,1.0,2.0\n0.5,3.0,4.0\n1.0,5.0,6.0\n1.5,7.0,8.0\n")
    rec = vgyro.read_record(p, rate_unit="deg/s", columns=["b"])
    assert rec.names == ["b"] and rec.sample_period_s == 0.5
    np.testing.assert_allclose(rec.rates_rad_s[:, 0], np.radians([2.0, 4.0, 6.0, 8.0]), rtol=1e-15)
    p2 = tmp_path / "missing.csv"
    p2.write_text("t_s,a,b\n0,1.0,2.0\n1,nan,4.0\n2,5.0,6.0\n")
    with pytest.raises(vgyro.InvalidArgumentError, match="allow.missing"):
        vgyro.read_record(p2)
    rec2 = vgyro.read_record(p2, allow_missing=True)
    assert np.isnan(rec2.rates_rad_s[1, 0]) and rec2.timing["missing_samples"] == 1


def test_model_round_trip(tmp_path, six_gyro_model):
    cal = vgyro.calibrate(vgyro.simulate(six_gyro_model, 1 << 15, seed=4), 1.0)
    path = tmp_path / "m.json"
    cal.model.save(str(path))
    back = vgyro.Model.load(str(path))
    np.testing.assert_array_equal(back.R_rad2_per_s, cal.R_rad2_per_s)
    np.testing.assert_array_equal(back.Q_rad2_per_s3, cal.Q_rad2_per_s3)
    assert back.names == cal.model.names and back.sample_period_s == 1.0
    assert back.fit["method"] == "joint" and back.fit["notes"] == cal.model.fit["notes"]
    assert back.fit["stderr_by_param"] == cal.model.fit["stderr_by_param"]
    again = vgyro.Model.from_json(back.to_json())
    np.testing.assert_array_equal(again.Q_rad2_per_s3, back.Q_rad2_per_s3)
    # Created in Python, saved, loaded.
    m = vgyro.Model(0.01, np.diag([1e-7, 2e-7]), np.array([[1e-12, 2e-13], [2e-13, 3e-12]]), names=["x", "y"])
    m.save(str(tmp_path / "p.json"))
    m2 = vgyro.Model.load(str(tmp_path / "p.json"))
    np.testing.assert_array_equal(m2.Q_rad2_per_s3, m.Q_rad2_per_s3)
    assert m2.names == ["x", "y"] and m2.fit["method"] == ""
    np.testing.assert_allclose(m.R_d_rad2_per_s2, m.R_rad2_per_s / 0.01, rtol=1e-15)
    np.testing.assert_allclose(m.Q_d_rad2_per_s2, m.Q_rad2_per_s3 * 0.01, rtol=1e-15)


def test_calibration_fields(six_gyro_model):
    cal = vgyro.calibrate(vgyro.simulate(six_gyro_model, 1 << 16, seed=9), 1.0, method="joint")
    assert cal.summary["usable"] and cal.summary["method"] == "joint"
    se = cal.Q_stderr_rad2_per_s3
    assert se.shape == (6, 6) and np.all(se > 0) and np.allclose(se, se.T)
    assert np.all(np.diag(cal.R_stderr_rad2_per_s) > 0)
    assert len(cal.gyros) == 6 and all(g["arw_stderr_deg_per_sqrt_h"] > 0 for g in cal.gyros)
    assert cal.olc_available and cal.olc_drift_stderr_rad2_per_s3 > 0
    # The drift the weights will have is above the in-sample minimum (by 2 tr(M Cov(dQ c)) > 0).
    assert cal.olc_drift_predicted_rad2_per_s3 > cal.olc_drift_rad2_per_s3
    assert cal.olc_drift_predicted_stderr_rad2_per_s3 >= cal.olc_drift_stderr_rad2_per_s3
    assert cal.fit["stderr_by_param"]["olc_drift_predicted_rad2_per_s3"] == cal.olc_drift_predicted_stderr_rad2_per_s3
    assert abs(cal.olc_weights.sum() - 1.0) < 1e-12
    assert "ARW" in cal.report() or "arw" in cal.report().lower()
    # The true values lie within 5 standard errors (fixed seed; 5 sigma keeps 36 entries from a chance failure).
    z = (cal.Q_rad2_per_s3 - six_gyro_model.Q_rad2_per_s3) / se
    assert np.all(np.abs(z) < 5), z
    paper = vgyro.calibrate(vgyro.simulate(six_gyro_model, 1 << 16, seed=9), 1.0, method="paper")
    assert paper.summary["method"] == "paper" and paper.model.fit["estimator"] == "nonoverlapping"


def test_simulate_is_deterministic_and_follows_the_model(six_gyro_model):
    a = vgyro.simulate(six_gyro_model, 1 << 17, seed=5)
    np.testing.assert_array_equal(a, vgyro.simulate(six_gyro_model, 1 << 17, seed=5))
    assert not np.array_equal(a[:10], vgyro.simulate(six_gyro_model, 10, seed=6))
    al = vgyro.allan(a, 1.0, taus="1,16,256,4096")
    theory = six_gyro_model.adev_rad_s(al.tau_s) ** 2
    # Each AV estimate has model standard deviation avar_sigma; 5 sigma over 24 estimates.
    z = (al.avar - theory) / al.avar_sigma_rad2_per_s2
    assert np.all(np.abs(z) < 5), z
    ac = six_gyro_model.allan_covariance_rad2_per_s2([1.0, 10.0])
    R, Q = six_gyro_model.R_rad2_per_s, six_gyro_model.Q_rad2_per_s3
    np.testing.assert_allclose(ac[1], R / 10.0 + Q * 10.0 / 3.0, rtol=1e-14)
    y, w = vgyro.simulate(six_gyro_model, 100, seed=1, rate="const:0.5", return_true_rate=True)
    assert np.all(w == 0.5) and abs(y.mean() - 0.5) < 0.01


def test_fuser_update_equals_update_batch_and_predicted(six_gyro_model, six_gyro_record):
    y = six_gyro_record[:2000]
    for kind in ["average", "diagonal", "olc", "olc-pinv", "olc-reg", "kalman"]:
        f1 = vgyro.Fuser(six_gyro_model, kind=kind)
        f2 = vgyro.Fuser(six_gyro_model, kind=kind)
        b = f2.update_batch(y[:1000])
        b2 = f2.update_batch(y[1000:])
        one = np.array([f1.update(float(k), y[k])["rate_rad_s"] for k in range(2000)])
        both = np.concatenate([b.rate_rad_s, b2.rate_rad_s])
        np.testing.assert_allclose(both, one, rtol=0, atol=1e-12 * np.abs(one).max())
        assert f2.epochs == 2000 and f2.name == kind
        p = f1.predicted()
        if kind != "kalman":
            c = f1.weights
            assert p["arw_psd_rad2_per_s"] == pytest.approx(c @ six_gyro_model.R_rad2_per_s @ c, rel=1e-12)
            assert p["rrw_psd_rad2_per_s3"] == pytest.approx(c @ six_gyro_model.Q_rad2_per_s3 @ c, rel=1e-12)
    olc = vgyro.Fuser(six_gyro_model, kind="olc")
    assert olc.predicted()["rrw_psd_rad2_per_s3"] == pytest.approx(six_gyro_model.drift_bound_rad2_per_s3(), rel=1e-12)
    sub = olc.predicted_for_subset(0b000111)
    assert sub["rrw_psd_rad2_per_s3"] == pytest.approx(
        six_gyro_model.subset([0, 1, 2]).drift_bound_rad2_per_s3(), rel=1e-12)


def test_to_kalibr(tmp_path, six_gyro_model):
    path = tmp_path / "imu.yaml"
    text = vgyro.to_kalibr(six_gyro_model, fuser="olc", path=str(path), rostopic="/imu7")
    assert path.read_text() == text
    keys = {}
    for line in text.splitlines():
        if line and not line.startswith("#"):
            k, v = line.split(":", 1)
            keys[k.strip()] = v.split("#")[0].strip()
    p = vgyro.Fuser(six_gyro_model, kind="olc").predicted()
    assert keys["rostopic"] == "/imu7"
    assert float(keys["gyroscope_noise_density"]) == pytest.approx(math.sqrt(p["arw_psd_rad2_per_s"]), rel=1e-9)
    assert float(keys["gyroscope_random_walk"]) == pytest.approx(math.sqrt(p["rrw_psd_rad2_per_s3"]), rel=1e-9)
    assert float(keys["update_rate"]) == pytest.approx(1.0, rel=1e-9)


def test_recycled_output_buffers_never_overwrite_live_arrays(six_gyro_model, six_gyro_record):
    # update_batch recycles the buffers of results nobody references; an array taken from a result keeps
    # that result (and its buffer) alive.
    f = vgyro.Fuser(six_gyro_model, kind="olc")
    y = six_gyro_record[:5000]
    kept = f.update_batch(y).rate_rad_s            # the FusedBatch itself is dropped here
    copy = kept.copy()
    for _ in range(4):
        r = f.update_batch(y * 2.0)
        del r
    np.testing.assert_array_equal(kept, copy)
    ref = vgyro.Fuser(six_gyro_model, kind="olc").update_batch(y * 2.0).rate_rad_s
    np.testing.assert_array_equal(f.update_batch(y * 2.0).rate_rad_s, ref)
