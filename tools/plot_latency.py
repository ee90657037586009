#!/usr/bin/python3
"""Plot the flight pipeline's latency histograms (the latency.json of a `pi2rh fly` session or of
`pi2rh bench pipeline`) as complementary CDFs, one curve per stage, p50 / p99 / max marked.

usage: /usr/bin/python3 tools/plot_latency.py LATENCY_JSON [--out PNG]

Default out: latency.png beside the JSON. Prints the path written. Errors: one line on stderr,
exit status 1. A histogram bucket [lowest, highest, count] is drawn at its highest value (the
value the C++ side reports for its percentiles, at most 0.78 % above the true sample).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_io import PlotError, is_num, read_json_object  # noqa: E402

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

PROG = "plot_latency.py"
# The stages of the table, in data-path order, then the overhead.
STAGES = [
    ("mocap_rx", "mocap rx: arrival -> ring"),
    ("mocap_to_estimate", "arrival -> estimate"),
    ("plan_compute", "plan() compute"),
    ("estimate_to_plan", "estimate -> plan"),
    ("plan_to_command", "plan -> command written"),
    ("end_to_end", "arrival -> command written"),
    ("pipeline_overhead", "pipeline overhead"),
]


def histograms(doc, path):
    hs = doc.get("histograms")
    if not isinstance(hs, list):
        raise PlotError(f"{path}: missing 'histograms' list")
    out = {}
    for h in hs:
        if not isinstance(h, dict) or not isinstance(h.get("name"), str):
            raise PlotError(f"{path}: a histogram without a name")
        buckets = h.get("buckets")
        if not isinstance(buckets, list):
            raise PlotError(f"{path}: histogram {h['name']}: missing buckets")
        for b in buckets:
            if not (isinstance(b, list) and len(b) == 3 and all(is_num(x) for x in b)):
                raise PlotError(f"{path}: histogram {h['name']}: bad bucket {b!r}")
        out[h["name"]] = h
    return out


def ccdf(buckets):
    """(values in us, fraction of samples above each value)."""
    total = sum(b[2] for b in buckets)
    xs, ys, seen = [], [], 0
    for _, hi, n in sorted(buckets, key=lambda b: b[1]):
        seen += n
        xs.append(hi / 1e3)
        ys.append(max((total - seen) / total, 0.5 / total))
    return xs, ys


def main():
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("latency_json")
    ap.add_argument("--out")
    a = ap.parse_args()
    try:
        doc = read_json_object(a.latency_json)
        hs = histograms(doc, a.latency_json)
        fig, ax = plt.subplots(figsize=(9, 5.5))
        drawn = 0
        for name, label in STAGES:
            h = hs.get(name)
            if h is None or not h["buckets"]:
                continue
            xs, ys = ccdf(h["buckets"])
            line, = ax.step(xs, ys, where="post",
                            label=f"{label}  (p50 {h['p50'] / 1e3:.0f}, p99 {h['p99'] / 1e3:.0f}, "
                                  f"max {h['max'] / 1e3:.0f} us)")
            ax.plot([h["max"] / 1e3], [ys[-1]], "o", color=line.get_color(), ms=3)
            drawn += 1
        if drawn == 0:
            raise PlotError(f"{a.latency_json}: no samples in any stage histogram")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axhline(0.01, color="0.7", lw=0.8, ls="--")
        ax.axhline(0.001, color="0.7", lw=0.8, ls=":")
        ax.set_xlabel("latency (us)")
        ax.set_ylabel("fraction of samples above")
        ax.set_title("flight pipeline latency per stage (dashed: p99, dotted: p99.9)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
        out = a.out or os.path.join(os.path.dirname(os.path.abspath(a.latency_json)), "latency.png")
        fig.tight_layout()
        fig.savefig(out, dpi=130)
        print(out)
    except PlotError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
