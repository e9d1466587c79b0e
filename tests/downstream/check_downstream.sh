#!/usr/bin/env bash
# Installs a built vgyro tree into a temporary prefix, moves the prefix (relocation), and builds and runs
# the downstream project in this folder against it. Fails (exit 1) on the first check that does not hold.
#   check_downstream.sh BUILD_DIR SOURCE_DIR CXX_COMPILER [--with-calib]
# Checks:
#   1. `cmake --install` works; no installed CMake file names the source or build tree.
#   2. The prefix is moved before use, so any absolute path to where it was installed breaks the build.
#   3. The lean consumers (find_package(vgyro COMPONENTS filters) / vgyro::filters, and
#      find_package(vgyro COMPONENTS allan) / vgyro::allan) configure with Ceres hidden
#      (CMAKE_DISABLE_FIND_PACKAGE_Ceres=ON), build, run, and neither their link lines, nor `ldd`, nor `nm`
#      show Ceres; their link lines do not pull zlib either (only vgyro::io needs it).
#   4. With --with-calib: asking for the calib component with Ceres hidden fails (so check 3 means
#      something), and with Ceres visible the calib consumer builds, links Ceres, and runs.
set -euo pipefail
build_dir="$(cd "$1" && pwd)"
source_dir="$(cd "$2" && pwd)"
cxx="$3"
with_calib=0
if [ "${4:-}" = "--with-calib" ]; then with_calib=1; fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

fail() { echo "check_downstream: FAIL: $*" >&2; exit 1; }
step() { echo "check_downstream: $*"; }

tmp="$(mktemp -d "${TMPDIR:-/tmp}/vgyro-downstream.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
gen=()
if command -v ninja >/dev/null 2>&1; then gen=(-G Ninja); fi

step "installing $build_dir into $tmp/stage"
cmake --install "$build_dir" --prefix "$tmp/stage" >"$tmp/install.log" 2>&1 || { cat "$tmp/install.log" >&2; fail "cmake --install"; }
cfg_dir="$tmp/stage/lib/cmake/vgyro"
[ -f "$cfg_dir/vgyroConfig.cmake" ] || fail "no $cfg_dir/vgyroConfig.cmake"

# 1. No absolute paths into the source or build trees (nor the staging prefix) in the package files.
for p in "$source_dir" "$build_dir" "$(readlink -f "$source_dir")" "$(readlink -f "$build_dir")" "$tmp/stage"; do
  if grep -rIl -F -- "$p" "$cfg_dir" >"$tmp/hits" 2>/dev/null; then
    sed 's/^/  /' "$tmp/hits" >&2
    fail "installed CMake files contain the absolute path $p"
  fi
done
step "no source/build/prefix paths in $(ls "$cfg_dir" | wc -l) installed CMake files"

# 2. Relocate: the prefix is used only from its new place.
mv "$tmp/stage" "$tmp/moved"
prefix="$tmp/moved"
[ ! -e "$tmp/stage" ] || fail "staging prefix still exists after the move"
step "moved the prefix to $prefix"

configure() {  # configure BUILD_SUBDIR LOG [cmake args...]
  local bdir="$1" log="$2"
  shift 2
  cmake -S "$here" -B "$bdir" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER="$cxx" \
    -DCMAKE_PREFIX_PATH="$prefix" "$@" >"$log" 2>&1
}
link_line() {  # link_line BUILD_DIR TARGET: the commands that build TARGET (compile + link)
  if [ -f "$1/build.ninja" ]; then ninja -C "$1" -t commands "$2"; else cat "$1/CMakeFiles/$2.dir/link.txt"; fi
}

# 3. The lean consumers, with Ceres hidden.
lean="$tmp/lean"
configure "$lean" "$tmp/lean-configure.log" -DVGYRO_DOWNSTREAM_CALIB=OFF -DCMAKE_DISABLE_FIND_PACKAGE_Ceres=ON ||
  { cat "$tmp/lean-configure.log" >&2; fail "lean consumers do not configure with Ceres hidden"; }
cmake --build "$lean" -j 2 >"$tmp/lean-build.log" 2>&1 || { cat "$tmp/lean-build.log" >&2; fail "lean consumers do not build"; }
check_lean() {  # check_lean EXE LIBRARY: EXE links LIBRARY and nothing of Ceres, then runs
  local exe="$1" lib="$2"
  [ -x "$lean/$exe" ] || fail "no $exe binary"
  link_line "$lean" "$exe" >"$tmp/$exe-link.txt"
  grep -q "$lib" "$tmp/$exe-link.txt" || { cat "$tmp/$exe-link.txt" >&2; fail "$exe link line does not name $lib (cannot check it)"; }
  if grep -qi ceres "$tmp/$exe-link.txt"; then cat "$tmp/$exe-link.txt" >&2; fail "$exe link line mentions Ceres"; fi
  # Nor zlib: the record readers (vgyro::io) are the only part that needs it.
  if grep -q -e 'libz\.so' -e 'libz\.a' -e '[[:space:]]-lz\b' "$tmp/$exe-link.txt"; then
    cat "$tmp/$exe-link.txt" >&2; fail "$exe link line pulls zlib"
  fi
  ldd "$lean/$exe" >"$tmp/$exe-ldd.txt" || fail "ldd $exe"
  grep -q 'libc\.so' "$tmp/$exe-ldd.txt" || { cat "$tmp/$exe-ldd.txt" >&2; fail "ldd output unreadable"; }
  if grep -qi -e ceres -e glog -e gflags "$tmp/$exe-ldd.txt"; then cat "$tmp/$exe-ldd.txt" >&2; fail "$exe loads Ceres (ldd)"; fi
  nm -C "$lean/$exe" >"$tmp/$exe-nm.txt" || fail "nm $exe"
  grep -q 'vgyro::' "$tmp/$exe-nm.txt" || fail "nm shows no vgyro symbol in $exe (cannot check it)"
  if grep -qi 'ceres' "$tmp/$exe-nm.txt"; then grep -i ceres "$tmp/$exe-nm.txt" | head >&2; fail "$exe has Ceres symbols"; fi
  step "$exe: configured with Ceres hidden; link line, ldd and nm free of Ceres"
  "$lean/$exe" || fail "$exe exited with status $?"
}
check_lean nav_fuse libvgyro_filters
check_lean allan_only libvgyro_allan

if [ "$with_calib" -eq 1 ]; then
  # 4a. Control: hiding Ceres must break the calib component, otherwise check 3 proves nothing.
  if configure "$tmp/hidden" "$tmp/hidden.log" -DVGYRO_DOWNSTREAM_CALIB=ON -DCMAKE_DISABLE_FIND_PACKAGE_Ceres=ON; then
    cat "$tmp/hidden.log" >&2
    fail "find_package(vgyro COMPONENTS calib) succeeded with Ceres hidden: the hiding does not work"
  fi
  grep -qi ceres "$tmp/hidden.log" || { cat "$tmp/hidden.log" >&2; fail "calib configure failed, but not because of Ceres"; }
  step "control: the calib component does not configure with Ceres hidden"
  # 4b. The calib consumer with Ceres visible.
  full="$tmp/full"
  configure "$full" "$tmp/full-configure.log" -DVGYRO_DOWNSTREAM_CALIB=ON ||
    { cat "$tmp/full-configure.log" >&2; fail "calib consumer does not configure"; }
  cmake --build "$full" -j 2 >"$tmp/full-build.log" 2>&1 || { cat "$tmp/full-build.log" >&2; fail "calib consumer does not build"; }
  link_line "$full" calib_fit >"$tmp/full-link.txt"
  grep -qi ceres "$tmp/full-link.txt" || { cat "$tmp/full-link.txt" >&2; fail "calib_fit link line has no Ceres: the Ceres check would be blind"; }
  step "control: calib_fit's link line does name Ceres"
  "$full/calib_fit" || fail "calib_fit exited with status $?"
fi
echo "check_downstream: all checks passed"
