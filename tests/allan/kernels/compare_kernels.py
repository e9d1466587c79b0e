#!/usr/bin/env python3
"""Runs the Allan kernel dump built with the run-time AVX2 dispatch and the one built portable-only, and
compares every number (issue 15 item 2: the portable path never ran on an AVX2 machine).
  compare_kernels.py DISPATCH_EXE PORTABLE_EXE
Exit 0: same labels, and every value bit-equal; or, where the AVX2 kernels (FMA) round differently, within
the rounding bound below. Exit 1 otherwise. Exit 77 (ctest SKIP) when the machine has no AVX2: then the two
builds run the same code and the comparison would prove nothing. Prints how many values are bit-equal.

Rounding bound: each estimate is a sum of at most n = 5e4 products accumulated in blocks; a recursive sum of
n terms is within n u sum|terms| of the exact one (u = 2^-53 = 1.1e-16), and by Cauchy-Schwarz
sum|d_i d_j| <= sqrt(sum d_i^2 sum d_j^2), so |AC_ij(avx2) - AC_ij(portable)| <= 2 n u sqrt(AV_i AV_j)
= 1.1e-11 sqrt(AV_i AV_j). The bound is not loosened to pass: it is the worst case for both implementations.
"""
import subprocess
import sys


def run(exe):
    out = subprocess.run([exe], check=True, capture_output=True, text=True).stdout.splitlines()
    return out[0], [l.rsplit(' ', 1) for l in out[1:]]


def main():
    head_d, dispatch = run(sys.argv[1])
    head_p, portable = run(sys.argv[2])
    print(head_d, '|', head_p)
    if 'avx2' not in head_d:
        print('SKIPPED: this machine has no AVX2 + FMA; both builds ran the portable kernels')
        return 77
    if len(dispatch) != len(portable):
        print('FAIL: %d values against %d' % (len(dispatch), len(portable)))
        return 1
    # diagonal values per label prefix and scale, for the bound
    diag = {}
    for label, v in portable:
        key, ij = label.rsplit(' ', 1)
        i, j = ij.strip('()').split(',')
        if i == j:
            diag[(key, i)] = abs(float.fromhex(v))
    equal = 0
    worst = 0.0
    bad = 0
    for (ld, vd), (lp, vp) in zip(dispatch, portable):
        if ld != lp:
            print('FAIL: label %r against %r' % (ld, lp))
            return 1
        a, b = float.fromhex(vd), float.fromhex(vp)
        if vd == vp or a == b:
            equal += 1
            continue
        key, ij = ld.rsplit(' ', 1)
        i, j = ij.strip('()').split(',')
        scale = (diag[(key, i)] * diag[(key, j)]) ** 0.5
        rel = abs(a - b) / scale if scale > 0 else float('inf')
        worst = max(worst, rel)
        if not rel <= 1.1e-11:
            bad += 1
            if bad <= 10:
                print('FAIL: %s: %s against %s (%.3g of sqrt(AV_i AV_j))' % (ld, vd, vp, rel))
    print('%d of %d values bit-equal; largest difference %.3g of sqrt(AV_i AV_j) (bound 1.1e-11)'
          % (equal, len(dispatch), worst))
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
