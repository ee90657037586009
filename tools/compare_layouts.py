#!/usr/bin/python3
"""Compare `pi2rh experiment --layouts` runs of the same layouts: one row per run.

usage: /usr/bin/python3 tools/compare_layouts.py RUN_DIR... [--names A,B,...] [--markdown]

Each RUN_DIR holds the layouts.json of a run (same --layouts and --layout-seed). Prints per run:
completed, trapped, timed out, crashed (obstacle / floor / left arena), mean time and mean of the
8 closest passes over its completed layouts, and, against the first run, the mean time of both on
the layouts both completed. Errors: one line on stderr, exit status 1.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_io import PlotError, is_num, read_json_object  # noqa: E402

PROG = "compare_layouts.py"


def load(run_dir):
    raw = read_json_object(os.path.join(run_dir, "layouts.json"))
    rows = raw.get("layouts")
    if not isinstance(rows, list):
        raise PlotError(f"{run_dir}/layouts.json: no 'layouts' list")
    out = {}
    for i, r in enumerate(rows):
        if not isinstance(r, dict) or not isinstance(r.get("layout"), int):
            raise PlotError(f"{run_dir}/layouts.json: layouts[{i}] has no integer 'layout'")
        for key in ("time_s", "closest_passes_mean_m"):
            if not is_num(r.get(key)):
                raise PlotError(f"{run_dir}/layouts.json: layouts[{i}].{key} is not a number")
        out[r["layout"]] = r
    return out


def mean(xs):
    return sum(xs) / len(xs) if xs else float("nan")


def main(argv):
    p = argparse.ArgumentParser(prog=PROG, description="Compare layout runs.")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--names", help="comma-separated names for the runs (default: folder names)")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = p.parse_args(argv)
    names = args.names.split(",") if args.names else [os.path.basename(os.path.normpath(r))
                                                        for r in args.runs]
    if len(names) != len(args.runs):
        raise PlotError("--names needs one name per run")
    runs = [load(r) for r in args.runs]
    if any(set(r) != set(runs[0]) for r in runs):
        raise PlotError("the runs do not cover the same layouts")
    ref = runs[0]
    header = ["run", "completed", "trapped", "timed out", "crashed (obst./floor/arena)",
              "mean time s", "mean of 8 closest passes m",
              f"on layouts both complete: time s (vs {names[0]})"]
    lines = []
    for name, run in zip(names, runs):
        rows = list(run.values())
        done = [r for r in rows if r.get("completed") is True]
        kinds = [sum(1 for r in rows if r.get("outcome") == k)
                 for k in ("obstacle", "floor", "left_arena")]
        both = [k for k in run if run[k].get("completed") is True and
                ref[k].get("completed") is True]
        t_both = mean([run[k]["time_s"] for k in both])
        t_ref = mean([ref[k]["time_s"] for k in both])
        lines.append([name, f"{len(done)}/{len(rows)}",
                      str(sum(1 for r in rows if r.get("outcome") == "trapped")),
                      str(sum(1 for r in rows if r.get("outcome") == "timed_out")),
                      f"{sum(kinds)} ({kinds[0]}/{kinds[1]}/{kinds[2]})",
                      f"{mean([r['time_s'] for r in done]):.2f}",
                      f"{mean([r['closest_passes_mean_m'] for r in done]):.3f}",
                      f"{t_both:.2f} vs {t_ref:.2f} ({len(both)} layouts)"])
    if args.markdown:
        print("| " + " | ".join(header) + " |")
        print("|" + "---|" * len(header))
        for ln in lines:
            print("| " + " | ".join(ln) + " |")
    else:
        widths = [max(len(h), *(len(ln[i]) for ln in lines)) for i, h in enumerate(header)]
        print("  ".join(h.ljust(w) for h, w in zip(header, widths)))
        for ln in lines:
            print("  ".join(c.ljust(w) for c, w in zip(ln, widths)))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except PlotError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        sys.exit(1)
