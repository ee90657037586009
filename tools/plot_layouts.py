#!/usr/bin/python3
"""One sheet of small plots: every generated layout of a `pi2rh experiment --layouts` run with
the path flown on it.

usage: /usr/bin/python3 tools/plot_layouts.py RUN_DIR [--out PNG] [--cols N] [--dpi D]

RUN_DIR holds layouts.json (rows with layout, pattern, outcome, time_s, closest_passes_mean_m),
layout_NN.json (the task, task_to_json's form) and layout_NN.csv (the flight log). Writes
RUN_DIR/layouts.png (or --out): per layout the arena, the poles (to scale), the waypoints with their
switching radius, and the true path, coloured by outcome (green completed, orange trapped or timed
out, red crashed, with an X where it ended). Prints the path written. Errors: one line on stderr,
exit status 1.
"""

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_io import PlotError, read_json_object  # noqa: E402
from plot_trial import load_task, load_trial  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

PROG = "plot_layouts.py"
COLOURS = {"completed": "#2ca02c", "trapped": "#ff7f0e", "timed_out": "#ff7f0e",
           "landed": "#1f77b4", "stopped": "#7f7f7f", "motors_stopped": "#7f7f7f"}
CRASH_COLOUR = "#d62728"


def load_rows(run_dir):
    raw = read_json_object(os.path.join(run_dir, "layouts.json"))
    rows = raw.get("layouts")
    if not isinstance(rows, list) or not rows:
        raise PlotError(f"{run_dir}/layouts.json: no 'layouts' list")
    for i, r in enumerate(rows):
        if not isinstance(r, dict) or not isinstance(r.get("layout"), int):
            raise PlotError(f"{run_dir}/layouts.json: layouts[{i}] has no integer 'layout'")
    return raw.get("label", ""), raw.get("summary", {}), rows


def draw_one(ax, task, data, row):
    a = task["arena"]
    ax.add_patch(Rectangle((a["x_min_m"], a["y_min_m"]), a["x_max_m"] - a["x_min_m"],
                           a["y_max_m"] - a["y_min_m"], fill=False, edgecolor="0.3",
                           linewidth=0.6))
    for ox, oy, r in task["obstacles"]:
        ax.add_patch(Circle((ox, oy), r, facecolor="0.15", edgecolor="black", linewidth=0.4,
                            zorder=5))
    sr = task["switch_radius_m"]
    for i, (wx, wy) in enumerate(task["waypoints"]):
        ax.add_patch(Circle((wx, wy), sr, fill=False, edgecolor="#1f77b4", linestyle="--",
                            linewidth=0.6, zorder=4))
        ax.text(wx, wy, str(i + 1), ha="center", va="center", fontsize=6, color="#1f77b4",
                zorder=6)
    outcome = row.get("outcome", "")
    colour = COLOURS.get(outcome, CRASH_COLOUR)
    if data is not None:
        ax.plot(data["true_px"], data["true_py"], color=colour, linewidth=0.6, alpha=0.9,
                zorder=3)
        if outcome != "completed":
            ax.plot(data["true_px"][-1], data["true_py"][-1], marker="X", markersize=6,
                    color=colour, markeredgecolor="white", markeredgewidth=0.5, zorder=7)
    pad = 0.05 * max(a["x_max_m"] - a["x_min_m"], a["y_max_m"] - a["y_min_m"])
    ax.set_xlim(a["x_min_m"] - pad, a["x_max_m"] + pad)
    ax.set_ylim(a["y_min_m"] - pad, a["y_max_m"] + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    t = row.get("time_s")
    cp = row.get("closest_passes_mean_m")
    detail = outcome.replace("_", " ")
    if outcome == "completed" and isinstance(t, (int, float)):
        detail = f"{t:.1f} s, {cp:.2f} m" if isinstance(cp, (int, float)) else f"{t:.1f} s"
    gap = row.get("min_gate_gap_m")
    gap_s = f", gate {gap:.2f}" if isinstance(gap, (int, float)) and gap > 0 else ""
    ax.set_title(f"{row['layout']}: {row.get('legs', '')}{gap_s}\n{detail}", fontsize=6,
                 color=colour if outcome != "completed" else "black", pad=2)


def main(argv):
    p = argparse.ArgumentParser(prog=PROG, description="Sheet of layouts with flown paths.")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", metavar="PNG")
    p.add_argument("--cols", type=int, default=10, help="plots per row (default 10)")
    p.add_argument("--dpi", type=int, default=150, help="resolution (default 150)")
    args = p.parse_args(argv)
    if not os.path.isdir(args.run_dir):
        raise PlotError(f"{args.run_dir}: no such run folder")
    if args.cols < 1:
        raise PlotError("--cols must be at least 1")
    if not 30 <= args.dpi <= 600:
        raise PlotError("--dpi must be in [30, 600]")
    label, summary, rows = load_rows(args.run_dir)
    cols = min(args.cols, len(rows))
    nrows = math.ceil(len(rows) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(1.55 * cols, 1.75 * nrows + 0.5),
                             dpi=args.dpi, squeeze=False)
    for k, row in enumerate(rows):
        ax = axes[k // cols][k % cols]
        base = os.path.join(args.run_dir, f"layout_{row['layout']:02d}")
        task = load_task(base + ".json")
        data = load_trial(base + ".csv") if os.path.isfile(base + ".csv") else None
        draw_one(ax, task, data, row)
    for k in range(len(rows), nrows * cols):
        axes[k // cols][k % cols].axis("off")
    if isinstance(summary, dict) and "completed" in summary:
        crashed = sum(summary.get(k, 0) for k in ("crashed_obstacle", "crashed_floor",
                                                  "left_arena"))
        head = (f"{label}: completed {summary['completed']}/{summary.get('layouts', len(rows))}, "
                f"trapped {summary.get('trapped', 0)}, timed out {summary.get('timed_out', 0)}, "
                f"crashed {crashed}  (legs: g gate, b blocker, - free)")
    else:
        head = label
    fig.suptitle(head, fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97), pad=0.3, h_pad=0.4, w_pad=0.2)
    out = args.out or os.path.join(args.run_dir, "layouts.png")
    try:
        fig.savefig(out, dpi=args.dpi)
    except OSError as e:
        raise PlotError(f"{out}: cannot write: {e}")
    finally:
        plt.close(fig)
    print(out)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except PlotError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        sys.exit(1)
