#!/usr/bin/env bash
# The paper's qualitative results, reproduced offline (gyroless-hil study, through
# gyrolessd --replay):
#  1. the rate error falls as clusters are added (2 -> 10 -> 100, each axis p, q, r), and the
#     angular-acceleration error with 100 clusters is below that with 2;
#  2. the roll-rate error is a small fraction of the roll rate: mean |error| < 2 % of mean |p|
#     with 2 clusters (the paper's Figure 9 shows well under 1 %);
#  3. scale factor and cross-axis dominate the error breakdown: for p, q and r they are the two
#     largest of the paper's sources (scale, cross-axis, bias, noise, ADC) for 2 clusters.
#  4. what the motion-model filter adds on white errors (noise alone, 2 clusters, study
#     --filters off,forward,smoother): forward below 0.6x and the smoother below 0.4x the
#     per-sample mean |error| on every axis (issue #10's acceptance is 0.55x / 0.35x in RMS on
#     the coning flight, checked tightly by the Filter.* unit tests; here the margin covers 5
#     dispersed flights, and the check is that study runs the filter at all).
# 5 trials per configuration (fixed seed 1): enough to order effects that differ by 2x or more.
set -euo pipefail
hil=$1 daemon=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
"$hil" -q study --out "$work" --clusters 2,10,100 --trials 5 \
    --sources scale,cross-axis,bias,noise,quantization --gyrolessd "$daemon" --no-plots > /dev/null
/usr/bin/python3 - "$work/study.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
mc = {c["clusters"]: c for c in s["monte_carlo"]}
bd = {c["key"]: c["mean_abs_error"] for c in s["breakdown"]}
fail = []
for a in ("p", "q", "r"):
    e = [mc[m]["mean_abs_error"][a] for m in (2, 10, 100)]
    print(f"{a}: mean |error| 2/10/100 clusters = {e[0]:.4g} / {e[1]:.4g} / {e[2]:.4g} rad/s")
    if not e[0] > e[1] > e[2]:
        fail.append(f"{a} error does not fall with clusters: {e}")
for a in ("pdot", "qdot", "rdot"):
    e2, e100 = mc[2]["mean_abs_error"][a], mc[100]["mean_abs_error"][a]
    print(f"{a}: 2 clusters {e2:.4g}, 100 clusters {e100:.4g} rad/s^2")
    if not e100 < e2:
        fail.append(f"{a}: 100 clusters ({e100}) not better than 2 ({e2})")
frac = mc[2]["mean_abs_error"]["p"] / mc[2]["mean_abs_truth"]["p"]
print(f"roll-rate error / roll rate (2 clusters) = {100 * frac:.3g} %")
if not frac < 0.02:
    fail.append(f"roll-rate error is {100 * frac:.3g} % of the roll rate (limit 2 %)")
for a in ("p", "q", "r"):
    ranked = sorted(bd, key=lambda k: -bd[k][a])
    print(f"{a}: sources by mean |error|: " + ", ".join(f"{k} {bd[k][a]:.3g}" for k in ranked))
    if set(ranked[:2]) != {"scale", "cross-axis"}:
        fail.append(f"{a}: the two largest sources are {ranked[:2]}, not scale and cross-axis")
if fail:
    sys.exit("FAIL:\n  " + "\n  ".join(fail))
print("ok: the paper's qualitative results hold")
PY
"$hil" -q study --out "$work/filter" --no-monte-carlo --sources noise --trials 5 \
    --filters off,forward,smoother --gyrolessd "$daemon" --no-plots > /dev/null
/usr/bin/python3 - "$work/filter/study.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
by = {c["filter"]: c["mean_abs_error"] for c in s["breakdown"]}
fail = []
for mode, limit in (("forward", 0.6), ("smoother", 0.4)):
    ratios = {a: by[mode][a] / by["off"][a] for a in ("p", "q", "r", "pdot", "qdot", "rdot")}
    print(f"{mode} / per-sample mean |error| (noise alone): " +
          ", ".join(f"{a} {r:.3g}" for a, r in ratios.items()))
    fail += [f"{mode}: {a} ratio {r:.3g} > {limit}" for a, r in ratios.items() if not r < limit]
if fail:
    sys.exit("FAIL:\n  " + "\n  ".join(fail))
print("ok: the filter and the smoother reduce the error on white errors")
PY
