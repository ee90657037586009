#!/usr/bin/python3
"""Plot an LWPR learning curve: nMSE (log scale) and receptive-field count against samples.

usage: /usr/bin/python3 tools/plot_learning_curve.py RUN.json [--out PNG] [--no-paper]

RUN.json: {"outputs": ["xdd", "ydd", "zdd"],
           "curve": [{"samples": N, "nmse": [a, b, c], "rfs": [i, j, k]}, ...]}
One line per output in each panel. Where the outputs are xdd/ydd/zdd, the paper's final
receptive-field counts (15, 15, 24; Williams, Rombokas & Daniel 2014, section 4) are drawn as
dotted reference lines unless --no-paper. Default out: RUN.json with the suffix .png. Prints the
path written. Errors: one line on stderr, exit status 1.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_io import PlotError, is_num, read_json_object  # noqa: E402

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PROG = "plot_learning_curve.py"
DPI = 150
PAPER_RFS = {"xdd": 15, "ydd": 15, "zdd": 24}
LABELS = {"xdd": "ẍ", "ydd": "ÿ", "zdd": "z̈"}


def load_run(path):
    raw = read_json_object(path)
    outputs = raw.get("outputs")
    if "outputs" not in raw:
        raise PlotError(f"{path}: missing key 'outputs'")
    if (not isinstance(outputs, list) or not outputs or
            not all(isinstance(o, str) for o in outputs)):
        raise PlotError(f"{path}: 'outputs' must be a non-empty list of names")
    if "curve" not in raw:
        raise PlotError(f"{path}: missing key 'curve'")
    curve = raw["curve"]
    if not isinstance(curve, list) or not curve:
        raise PlotError(f"{path}: 'curve' must be a non-empty list")
    n = len(outputs)
    rows = []
    for i, pt in enumerate(curve):
        where = f"{path}: curve[{i}]"
        if not isinstance(pt, dict):
            raise PlotError(f"{where}: must be an object")
        for key in ("samples", "nmse", "rfs"):
            if key not in pt:
                raise PlotError(f"{where}: missing key '{key}'")
        if not is_num(pt["samples"]) or pt["samples"] < 0:
            raise PlotError(f"{where}: 'samples' must be a non-negative number")
        for key in ("nmse", "rfs"):
            v = pt[key]
            if not isinstance(v, list) or len(v) != n or not all(is_num(x) for x in v):
                raise PlotError(f"{where}: '{key}' must be a list of {n} numbers (one per output)")
        rows.append((float(pt["samples"]), [float(x) for x in pt["nmse"]],
                     [float(x) for x in pt["rfs"]]))
    rows.sort(key=lambda r: r[0])
    samples = np.array([r[0] for r in rows])
    nmse = np.array([r[1] for r in rows])  # [points, outputs]
    rfs = np.array([r[2] for r in rows])
    return outputs, samples, nmse, rfs


def plot(path, outputs, samples, nmse, rfs, out, paper):
    fig, (ax_e, ax_r) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 6.4), dpi=DPI)
    colors = plt.get_cmap("tab10")
    dropped = 0
    for j, name in enumerate(outputs):
        col = colors(j % 10)
        label = LABELS.get(name, name)
        e = nmse[:, j]
        ok = e > 0.0
        dropped += int((~ok).sum())
        ax_e.plot(samples[ok], e[ok], color=col, marker="o", markersize=3, linewidth=1.5,
                  label=label)
        ax_r.plot(samples, rfs[:, j], color=col, marker="o", markersize=3, linewidth=1.5,
                  drawstyle="steps-post")
        if paper and name in PAPER_RFS:
            ax_r.axhline(PAPER_RFS[name], color=col, linestyle=":", linewidth=1.2)
    if dropped:
        print(f"{PROG}: warning: {dropped} non-positive nMSE value(s) left off the log axis",
              file=sys.stderr)

    ax_e.set_yscale("log")
    ax_e.set_ylabel("nMSE")
    ax_e.grid(True, which="both", linewidth=0.3, alpha=0.6)
    ax_e.legend(title="output", fontsize=8, title_fontsize=8, frameon=False)
    ax_r.set_ylabel("receptive fields")
    ax_r.set_xlabel("training samples")
    ax_r.grid(True, linewidth=0.3, alpha=0.6)
    ax_r.set_ylim(bottom=0)
    if paper and any(o in PAPER_RFS for o in outputs):
        ax_r.plot([], [], color="0.3", linestyle=":", linewidth=1.2,
                  label="paper's final count (Williams et al. 2014)")
        ax_r.legend(fontsize=8, frameon=False, loc="lower right")
    positive = samples[samples > 0]
    if len(positive) >= 2 and positive.max() / positive.min() >= 50.0 and len(positive) == len(
            samples):
        ax_r.set_xscale("log")
    ax_e.set_title(f"LWPR learning curve: {os.path.basename(path)}", fontsize=10)
    fig.tight_layout()
    d = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(d):
        plt.close(fig)
        raise PlotError(f"{out}: output folder does not exist")
    try:
        fig.savefig(out, dpi=DPI, bbox_inches="tight")
    except OSError as e:
        raise PlotError(f"{out}: cannot write: {e}")
    finally:
        plt.close(fig)
    print(out)


def main(argv):
    p = argparse.ArgumentParser(prog=PROG,
                                description="Plot LWPR nMSE and receptive fields vs samples.")
    p.add_argument("run", metavar="RUN.json", help="learning-curve JSON")
    p.add_argument("--out", metavar="PNG", help="output file (default: RUN.png)")
    p.add_argument("--no-paper", action="store_true",
                   help="omit the paper's receptive-field counts")
    args = p.parse_args(argv)
    outputs, samples, nmse, rfs = load_run(args.run)
    out = args.out or os.path.splitext(args.run)[0] + ".png"
    plot(args.run, outputs, samples, nmse, rfs, out, not args.no_paper)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except PlotError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        sys.exit(1)
