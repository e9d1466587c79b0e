#!/usr/bin/env bash
# The installed Python package (ctest python_install, label package):
#   1. `cmake --install --component python` into a fresh prefix, moved before use (relocation), imports
#      from <prefix>/INSTALL_DIR in a clean directory and works; the install dir is one the interpreter
#      searches when the prefix is its own or its /local (Debian: /usr/local/lib/python3.X/dist-packages);
#   2. `pip install --no-build-isolation --no-deps --target DIR` of a copy of python/ (setup.py, reusing this
#      build tree through VGYRO_CMAKE_BUILD_DIR so no second build is made) imports and works the same.
#   check_install.sh BUILD_DIR PYTHON INSTALL_DIR SOURCE_DIR
set -euo pipefail
build_dir="$(cd "$1" && pwd)"
py="$2"
inst="$3"
src="$(cd "$4" && pwd)"
fail() { echo "check_install: FAIL: $*" >&2; exit 1; }
step() { echo "check_install: $*"; }
tmp="$(mktemp -d "${TMPDIR:-/tmp}/vgyro-pyinstall.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT

smoke='
import sys, numpy as np, vgyro
where = sys.argv[1]
assert vgyro.__file__.startswith(where), (vgyro.__file__, where)
m = vgyro.Model.reference_six_gyro()
y = vgyro.simulate(m, 4096, seed=2)
a = vgyro.allan(y, 1.0)
assert a.adev_rad_s.shape == (len(a.m), 6)
b = vgyro.Fuser(m).update_batch(y)
assert len(b) == 4096 and np.all(b.status == 0)
try:
    vgyro.allan(np.full((10, 2), np.nan), 1.0)
    raise SystemExit("no error for NaN input")
except vgyro.InvalidArgumentError:
    pass
print("ok", vgyro.__file__)
'

step "cmake --install --component python into $tmp/stage"
cmake --install "$build_dir" --prefix "$tmp/stage" --component python >"$tmp/install.log" 2>&1 ||
  { cat "$tmp/install.log" >&2; fail "cmake --install"; }
[ -f "$tmp/stage/$inst/vgyro/__init__.py" ] || fail "no $inst/vgyro/__init__.py in the prefix"
mv "$tmp/stage" "$tmp/moved"
mkdir "$tmp/cwd"
(cd "$tmp/cwd" && PYTHONPATH="$tmp/moved/$inst" PYTHONDONTWRITEBYTECODE=1 "$py" -c "$smoke" "$tmp/moved/$inst") ||
  fail "import from the installed (and moved) prefix"
"$py" - "$inst" <<'PY' || fail "$inst is not searched by $py under its prefix or prefix/local"
import os, site, sys
inst = sys.argv[1]
dirs = [os.path.normpath(d) for d in site.getsitepackages()]
cands = [os.path.normpath(os.path.join(p, inst)) for p in (sys.prefix, os.path.join(sys.prefix, "local"))]
sys.exit(0 if any(c in dirs for c in cands) else 1)
PY
step "installed prefix imports; $inst is on the interpreter's search path for its prefix"

if "$py" -m pip --version >/dev/null 2>&1; then
  mkdir "$tmp/pysrc"
  cp -r "$src/python/setup.py" "$src/python/pyproject.toml" "$src/python/vgyro" "$tmp/pysrc/"
  (cd "$tmp/pysrc" && VGYRO_CMAKE_BUILD_DIR="$build_dir" VGYRO_SOURCE_DIR="$src" PIP_NO_INDEX=1 \
     "$py" -m pip install --no-build-isolation --no-deps --no-index --target "$tmp/pip" . >"$tmp/pip.log" 2>&1) ||
    { cat "$tmp/pip.log" >&2; fail "pip install --no-build-isolation"; }
  (cd "$tmp/cwd" && PYTHONPATH="$tmp/pip" PYTHONDONTWRITEBYTECODE=1 "$py" -c "$smoke" "$tmp/pip") ||
    fail "import of the pip-installed package"
  step "pip install --no-build-isolation: imports and works"
else
  fail "$py has no pip (Debian python3-pip): cannot check the pip install"
fi
