"""pip / setuptools entry of the vgyro Python package (docs/python.md).

    pip install --no-build-isolation .          # in python/, with Debian's python3-setuptools (no registry needed)

The extension is built by the project's own CMake build (target vgyro_python), so the module is the same
whichever way it is installed. build_ext configures a build directory (CMake + Ninja or Make; Release; no
tests, benchmarks or command-line tool) with this interpreter as Python3_EXECUTABLE, builds the module and
copies it into the package.
Environment:
  VGYRO_CMAKE_BUILD_DIR  reuse an already configured vgyro build tree instead (only the module target is built)
  VGYRO_SOURCE_DIR       the vgyro source tree (default: the parent of this folder)
  VGYRO_CMAKE_ARGS       extra arguments for the CMake configure step (space separated)
"""

import glob
import os
import re
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = os.path.dirname(os.path.abspath(__file__))


def source_dir():
    return os.path.abspath(os.environ.get("VGYRO_SOURCE_DIR", os.path.join(HERE, "..")))


def project_version():
    try:
        with open(os.path.join(source_dir(), "CMakeLists.txt"), encoding="utf-8") as f:
            m = re.search(r"project\(vgyro\s+VERSION\s+([0-9.]+)", f.read())
        return m.group(1) if m else "0.0.0"
    except OSError:
        return "0.0.0"


class CMakeBuildExt(build_ext):
    """Builds vgyro._vgyro with CMake (target vgyro_python) and copies it where setuptools expects it."""

    def run(self):
        for ext in self.extensions:
            self.build_cmake(ext)

    def build_cmake(self, ext):
        build_dir = os.environ.get("VGYRO_CMAKE_BUILD_DIR")
        if build_dir:
            build_dir = os.path.abspath(build_dir)
            if not os.path.exists(os.path.join(build_dir, "CMakeCache.txt")):
                raise RuntimeError(f"VGYRO_CMAKE_BUILD_DIR={build_dir} is not a configured CMake build tree")
        else:
            build_dir = os.path.abspath(os.path.join(self.build_temp, "cmake"))
            os.makedirs(build_dir, exist_ok=True)
            args = ["cmake", "-S", source_dir(), "-B", build_dir, "-DCMAKE_BUILD_TYPE=Release",
                    "-DVGYRO_BUILD_TESTS=OFF", "-DVGYRO_BUILD_BENCHMARKS=OFF", "-DVGYRO_BUILD_TOOLS=OFF",
                    "-DVGYRO_BUILD_PYTHON=ON", f"-DPython3_EXECUTABLE={sys.executable}"]
            if shutil.which("ninja"):
                args += ["-G", "Ninja"]
            args += os.environ.get("VGYRO_CMAKE_ARGS", "").split()
            subprocess.run(args, check=True)
        jobs = os.environ.get("CMAKE_BUILD_PARALLEL_LEVEL", str(os.cpu_count() or 2))
        subprocess.run(["cmake", "--build", build_dir, "--target", "vgyro_python", "-j", jobs], check=True)
        built = glob.glob(os.path.join(build_dir, "python", "vgyro", "_vgyro*.so"))
        if len(built) != 1:
            raise RuntimeError(f"expected one built module in {build_dir}/python/vgyro, found {built}")
        dest = self.get_ext_fullpath(ext.name)
        os.makedirs(os.path.dirname(dest), exist_ok=True)
        shutil.copyfile(built[0], dest)


setup(
    name="vgyro",
    version=project_version(),
    description="Reduced-drift virtual gyro from an array of gyros: Allan covariances, noise-model fits, fusers",
    packages=["vgyro"],
    ext_modules=[Extension("vgyro._vgyro", sources=[])],
    cmdclass={"build_ext": CMakeBuildExt},
    python_requires=">=3.7",
    install_requires=["numpy"],
    zip_safe=False,
)
