#!/usr/bin/env python3
"""Compare two outputs of benchmarks/controller_fingerprint: lines whose hash differs, and the
largest relative change of a thrust (|T_b - T_a| / |T_a|) over all steps."""
import sys


def main(a_path: str, b_path: str) -> int:
    a = open(a_path).read().split("\n")
    b = open(b_path).read().split("\n")
    if len(a) != len(b):
        print(f"different lengths: {len(a)} vs {len(b)} lines")
        return 1
    differ, worst, where, status_differ = 0, 0.0, None, 0
    for la, lb in zip(a, b):
        if not la:
            continue
        fa, fb = la.split(), lb.split()
        if fa[4] != fb[4]:
            differ += 1
        if fa[2:4] != fb[2:4]:
            status_differ += 1
        for x, y in zip(fa[5:], fb[5:]):
            ta, tb = float.fromhex(x), float.fromhex(y)
            rel = abs(tb - ta) / max(abs(ta), 1e-300)
            if rel > worst:
                worst, where = rel, fa[:2]
    n = sum(1 for la in a if la)
    print(f"{n} steps, {differ} with a different hash, {status_differ} with a different status/iterations; "
          f"max relative thrust change {worst:.3e}" + (f" (seed {where[0]} step {where[1]})" if where else ""))
    return 0 if differ == 0 else 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
