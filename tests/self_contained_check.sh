#!/usr/bin/env bash
# The repository is self-contained (issue 15 item 6): a clone alone builds, tests and documents itself.
#   tests/self_contained_check.sh SOURCE_DIR
# Fails (exit 1), naming the file and line, when
#   1. a file of the repository refers to the old shared folder (`../shared`, `VGYRO_SHARED_DIR`) or to an
#      absolute path of a development machine (/work/, /home/, /Users/, C:\);
#   2. a test names a reference file (TestDataPath("...") / SharedPath("data/...")) that is not in tests/data/,
#      or a folder of tests/data/ has no README (provenance) or is missing from tests/data/README.md (licence).
# Nothing in the build reads a path outside the source tree for test data: tests/CMakeLists.txt defines only
# VGYRO_SOURCE_DIR, and check 1 keeps it so.
set -euo pipefail
src="$(cd "${1:?usage: self_contained_check.sh SOURCE_DIR}" && pwd)"
self="tests/self_contained_check.sh"
fail=0
bad() { echo "self_contained: FAIL: $*" >&2; fail=1; }

cd "$src"
if git -C "$src" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  # tracked files plus new ones not ignored (so that an uncommitted change is checked too)
  mapfile -t files < <(git ls-files --cached --others --exclude-standard | sort -u)
else
  mapfile -t files < <(find . -path ./build -prune -o -path ./.git -prune -o -type f -print | sed 's#^\./##' | sort)
fi
checked=0
for f in "${files[@]}"; do
  [ -f "$f" ] || continue                                   # deleted in the work tree
  case "$f" in
    "$self" | tests/data/*/*) continue ;;                   # this script; the third-party data and its notes
  esac
  grep -Iq . "$f" 2>/dev/null || continue                   # binary or empty
  checked=$((checked + 1))
  if hits=$(grep -nI -e '\.\./shared' -e 'VGYRO_SHARED_DIR' -e '/work/' -e '/home/' -e '/Users/' -e 'C:\\' "$f"); then
    while IFS= read -r h; do bad "$f:$h"; done <<<"$hits"
  fi
done
echo "self_contained: $checked text files checked for ../shared, VGYRO_SHARED_DIR and absolute machine paths"

# 2. Every reference file a test names is in tests/data.
named=0
while IFS= read -r hit; do
  file="${hit%%:*}"
  rel="$(sed -E 's/.*(TestDataPath|SharedPath)\("([^"]*)".*/\2/' <<<"${hit#*:}")"
  rel="${rel#data/}"
  named=$((named + 1))
  if [[ "$hit" =~ (TestDataPath|SharedPath)\(\"[^\"]*\"\) ]]; then
    [ -e "tests/data/$rel" ] || bad "$file names tests/data/$rel, which does not exist"
  else
    # the name is completed at run time ("dir/prefix_" + x): its folder must exist
    [ -d "tests/data/$(dirname "$rel")" ] || bad "$file names a file under tests/data/$(dirname "$rel")/, which does not exist"
  fi
done < <(grep -rnoE '(TestDataPath|SharedPath)\("[^"]*"\)?' tests --include='*.cc' --include='*.h' | grep -v '^tests/test_util.h:')
[ "$named" -gt 0 ] || bad "no test names a reference file: the check of names is blind"
for d in tests/data/*/; do
  d="${d%/}"
  [ -f "$d/README.md" ] || bad "$d has no README.md (provenance)"
  grep -q "\`$(basename "$d")/\`" tests/data/README.md || bad "$d is not described in tests/data/README.md (provenance, licence)"
done
echo "self_contained: $named reference-file names in the tests, $(ls -d tests/data/*/ | wc -l) data folders with provenance"
if [ "$fail" -ne 0 ]; then exit 1; fi
echo "self_contained: OK"
