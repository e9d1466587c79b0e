# pytest configuration of the vgyro Python tests (run by ctest: python/tests/CMakeLists.txt sets PYTHONPATH to
# the package assembled in the build tree and VGYRO_EXE to the `vgyro` command-line tool).
import os

import numpy as np
import pytest

import vgyro


@pytest.fixture(scope="session")
def six_gyro_model():
    return vgyro.Model.reference_six_gyro()


@pytest.fixture(scope="session")
def six_gyro_record(six_gyro_model):
    """2^16 epochs of the reference array at T = 1 s, seed 7 (rad/s, N x 6)."""
    return vgyro.simulate(six_gyro_model, 1 << 16, seed=7)


@pytest.fixture(scope="session")
def vgyro_exe():
    exe = os.environ.get("VGYRO_EXE", "")
    if not exe or not os.path.exists(exe):
        pytest.skip("VGYRO_EXE (the vgyro command-line tool) is not available: built with VGYRO_BUILD_TOOLS=OFF")
    return exe


def rng(seed):
    return np.random.default_rng(seed)
