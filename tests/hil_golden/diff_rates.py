#!/usr/bin/python3
"""Compares decoded estimates (RATES.csv text from `gyroless-hil decode`) with the golden .chk.

Raw candump lines cannot be diffed: their timestamps are the kernel's receive times, different
on every run. The decoded rows carry the sensor time of each sample instant instead, so they can.
Tolerances (docs/hil.md, "Golden HIL test"):
  t                   exact to 1 ns (microsecond stamps from the sample frames)
  quality, clusters   exact, except on at most --max-cluster-diff of the rows (a live daemon may
                      fuse an instant whose frame came late with one cluster fewer). The four
                      rows after such a row are not compared either: streaming GLS weights each
                      sample with the previous fused fit, so a degraded instant perturbs the next
                      fits (seen: 4e-2, 2e-3, 1e-5, 5e-7 relative, then bit-identical).
  values and sigmas   |a - b| <= 1e-5 * max(1, |b|): the rate-state frame carries float32,
                      whose step is 6e-8 relative; 1e-5 leaves room for a different summation
                      order in fusion, and is 1e4 times below the estimates' own sigma.
Usage: diff_rates.py GOT.csv EXPECTED.chk [--max-cluster-diff FRACTION]
"""
import math
import sys


def read(path):
    with open(path) as f:
        lines = [l.rstrip("\n") for l in f if l.strip()]
    header = lines[0].split(",")
    rows = []
    for n, l in enumerate(lines[1:], start=2):
        fields = l.split(",")
        if len(fields) != len(header):
            sys.exit(f"{path}:{n}: {len(fields)} fields, header has {len(header)}")
        rows.append((n, dict(zip(header, fields))))
    return header, rows


def main():
    args = sys.argv[1:]
    max_cluster_diff = 0.0
    if "--max-cluster-diff" in args:
        i = args.index("--max-cluster-diff")
        max_cluster_diff = float(args[i + 1])
        del args[i:i + 2]
    got_path, exp_path = args
    gh, got = read(got_path)
    eh, exp = read(exp_path)
    if gh != eh:
        sys.exit(f"header differs: {got_path}: {gh} vs {exp_path}: {eh}")
    if len(got) != len(exp):
        sys.exit(f"{got_path}: {len(got)} estimates, {exp_path}: {len(exp)}")
    bad = 0
    cluster_diff = 0
    exempt = 0
    worst = 0.0
    for (gn, g), (en, e) in zip(got, exp):
        where = f"{got_path}:{gn} vs {exp_path}:{en}"
        if abs(float(g["t"]) - float(e["t"])) > 1e-9:
            sys.exit(f"{where}: t {g['t']} vs {e['t']}")
        if g.get("quality") != e.get("quality") or g.get("clusters") != e.get("clusters"):
            cluster_diff += 1
            exempt = 4
            continue
        if exempt:
            exempt -= 1
            continue
        for k in eh:
            if k in ("t", "quality", "clusters", "flags"):
                continue
            a, b = float(g[k]), float(e[k])
            if math.isnan(a) and math.isnan(b):
                continue
            d = abs(a - b) / max(1.0, abs(b))
            worst = max(worst, d)
            if not d <= 1e-5:
                bad += 1
                if bad <= 10:
                    print(f"{where}: {k} {a} vs {b}")
    share = cluster_diff / max(1, len(exp))
    print(f"diff_rates: {len(exp)} estimates, {bad} values out of tolerance, "
          f"{cluster_diff} rows with other quality/clusters ({100 * share:.2f} %, at most "
          f"{100 * max_cluster_diff:.2f} %), largest relative difference {worst:.3g}")
    if bad or share > max_cluster_diff:
        sys.exit(1)


main()
