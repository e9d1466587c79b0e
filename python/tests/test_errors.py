# Error paths: every library error is a vgyro.Error subclass carrying the library's message; array
# mistakes (shapes, sizes) are ValueError / TypeError naming the argument; non-contiguous and
# non-float64 arrays are converted, never read with the wrong strides.
import json

import numpy as np
import pytest

import vgyro


def test_nan_and_inf_name_epoch_and_gyro(six_gyro_record):
    y = six_gyro_record[:5000].copy()
    y[123, 4] = np.nan
    with pytest.raises(vgyro.InvalidArgumentError, match=r"epoch 123, gyro 4") as e:
        vgyro.allan(y, 1.0)
    assert isinstance(e.value, ValueError) and isinstance(e.value, vgyro.Error)
    with pytest.raises(vgyro.InvalidArgumentError, match=r"epoch 123, gyro .?g?4"):
        vgyro.calibrate(y, 1.0)
    y[123, 4] = np.inf
    f = vgyro.Fuser(vgyro.Model.reference_six_gyro())
    with pytest.raises(vgyro.InvalidArgumentError, match="infinite"):
        f.update_batch(y)
    assert f.epochs == 0  # an error leaves the fuser unchanged


def test_nan_is_a_missing_gyro_for_the_fuser(six_gyro_model, six_gyro_record):
    y = six_gyro_record[:100].copy()
    y[10, 2] = np.nan
    y[11, :] = np.nan
    b = vgyro.Fuser(six_gyro_model, kind="olc").update_batch(y)
    assert b.status[10] == 1 and b.gyros_used_mask[10] == 0b111011
    assert b.status[11] == 3 and np.isnan(b.rate_rad_s[11])
    assert np.all(b.status[:10] == 0)


def test_wrong_shapes():
    with pytest.raises(ValueError, match=r"rates_rad_s: expected shape \(N, g\) or \(N,\), got \(2, 3, 4\)"):
        vgyro.allan(np.zeros((2, 3, 4)), 1.0)
    with pytest.raises(ValueError, match="no gyro columns"):
        vgyro.allan(np.zeros((100, 0)), 1.0)
    with pytest.raises(TypeError, match="rates_rad_s"):
        vgyro.allan("not an array", 1.0)
    f = vgyro.Fuser(vgyro.Model.reference_six_gyro())
    with pytest.raises(ValueError, match="expected 6 gyro columns"):
        f.update_batch(np.zeros((10, 5)))
    with pytest.raises(ValueError, match="rates_rad_s: expected 6 entries, got 7"):
        f.update(0.0, np.zeros(7))
    with pytest.raises(ValueError, match="t_s: expected 10 entries"):
        f.update_batch(np.zeros((10, 6)), t_s=np.arange(9.0))
    with pytest.raises(ValueError, match="square"):
        vgyro.Model(1.0, np.eye(2), np.eye(3)[:2])
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.Model(1.0, np.eye(2), np.eye(3))  # sizes disagree: the library's check


def test_non_contiguous_and_other_dtypes_give_the_same_numbers(six_gyro_model, six_gyro_record):
    y = six_gyro_record[:20000]
    wide = np.zeros((20000, 12))
    wide[:, ::2] = y
    view = wide[:, ::2]                       # strided columns
    assert not view.flags["C_CONTIGUOUS"]
    fortran = np.asfortranarray(y)            # column-major
    assert not fortran.flags["C_CONTIGUOUS"]
    ref = vgyro.allan(y, 1.0, covariance=True)
    for arr in (view, fortran):
        a = vgyro.allan(arr, 1.0, covariance=True)
        np.testing.assert_array_equal(a.acov_rad2_per_s2, ref.acov_rad2_per_s2)
    ref_b = vgyro.Fuser(six_gyro_model).update_batch(y).rate_rad_s.copy()
    for arr in (view, fortran):
        b = vgyro.Fuser(six_gyro_model).update_batch(arr)
        np.testing.assert_array_equal(b.rate_rad_s, ref_b)
    # every other epoch (strided rows): the same as its contiguous copy
    a1 = vgyro.allan(y[::2], 1.0)
    a2 = vgyro.allan(np.ascontiguousarray(y[::2]), 1.0)
    np.testing.assert_array_equal(a1.avar, a2.avar)
    # float32 input is converted once (float32 values, exactly representable in float64)
    y32 = y.astype(np.float32)
    np.testing.assert_array_equal(vgyro.allan(y32, 1.0).avar, vgyro.allan(y32.astype(np.float64), 1.0).avar)


def test_out_buffer_of_another_length_is_refused(six_gyro_model, six_gyro_record):
    f = vgyro.Fuser(six_gyro_model)
    b = f.update_batch(six_gyro_record[:100])
    first = b.rate_rad_s
    with pytest.raises(ValueError, match="cannot take 50 epochs"):
        f.update_batch(six_gyro_record[100:150], out=b)
    b2 = f.update_batch(six_gyro_record[100:200], out=b)
    assert b2 is b
    # the array taken before views the same buffer: overwritten, as documented (no dangling memory)
    np.testing.assert_array_equal(first, b.rate_rad_s)


def test_record_too_short_says_how_many_samples():
    y = np.random.default_rng(1).normal(size=(3, 2))
    with pytest.raises(vgyro.OutOfRangeError, match="sample"):
        vgyro.allan(y, 1.0, taus="10")
    with pytest.raises(ValueError):  # OutOfRangeError is a ValueError too
        vgyro.calibrate(y, 1.0)


def test_files(tmp_path):
    with pytest.raises(vgyro.NotFoundError) as e:
        vgyro.read_record(tmp_path / "missing.csv")
    assert isinstance(e.value, FileNotFoundError)
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,g0\n0,1\n1,x\n2,3\n")
    with pytest.raises(vgyro.InvalidArgumentError, match=r"bad.csv:3"):
        vgyro.read_record(bad)
    with pytest.raises(vgyro.NotFoundError):
        vgyro.Model.load(str(tmp_path / "none.json"))
    m = json.loads(vgyro.Model.reference_six_gyro().to_json())
    m["R_rad2_per_s"][0][0] = -1.0
    (tmp_path / "neg.json").write_text(json.dumps(m))
    with pytest.raises(vgyro.Error, match="neg.json"):
        vgyro.Model.load(str(tmp_path / "neg.json"))


def test_model_validation_as_in_cpp():
    R = np.diag([1e-7, 2e-7])
    Q = np.array([[1e-14, 3e-14], [3e-14, 1e-14]])  # indefinite
    with pytest.raises(vgyro.FailedPreconditionError):
        vgyro.Model(1.0, R, Q)
    m = vgyro.Model(1.0, R, Q, allow_non_psd=True)
    assert not m.is_psd
    with pytest.raises(vgyro.FailedPreconditionError, match="olc"):
        vgyro.Fuser(m, kind="olc")
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.Model(0.0, R, np.diag([1e-14, 1e-14]))
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.Model(1.0, np.array([[1e-7, 1e-8], [0.0, 1e-7]]), np.diag([1e-14, 1e-14]))  # not symmetric
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.Model(1.0, R, np.diag([1e-14, np.nan]))
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.Model(1.0, R, np.diag([1e-14, 1e-14]), names=["only-one"])


def test_bad_options():
    y = np.zeros((100, 2))
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.allan(y, 1.0, estimator="triple")
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.calibrate(y, 1.0, method="magic")
    with pytest.raises(vgyro.InvalidArgumentError):
        vgyro.Fuser(vgyro.Model.reference_six_gyro(), kind="best")
    with pytest.raises(ValueError):
        vgyro.simulate(vgyro.Model.reference_six_gyro(), 0)


def test_fuser_time_must_increase(six_gyro_model):
    f = vgyro.Fuser(six_gyro_model)
    f.update(1.0, np.zeros(6))
    with pytest.raises(vgyro.InvalidArgumentError):
        f.update(1.0, np.zeros(6))
    assert f.epochs == 1
    with pytest.raises(vgyro.InvalidArgumentError):
        f.update_batch(np.zeros((3, 6)), t0_s=0.5)
    assert f.epochs == 1
    b = f.update_batch(np.zeros((3, 6)))  # default: continues at t = 2, 3, 4
    assert len(b) == 3 and f.next_t_s == 5.0
