#!/usr/bin/python3
"""Plot pi2rh trials in the x-y plane over the obstacle cost (the paper's Figure 1).

usage: /usr/bin/python3 tools/plot_trial.py RUN_DIR [--out PNG] [--trial N] [--layout-only]

RUN_DIR holds task.json, trial_NN.csv (NN = 00, 01, ...) and optionally summary.json. For each
trial (or the one given) this writes RUN_DIR/trial_NN.png (or --out), and, when all trials are
drawn, RUN_DIR/trials.png with every trial overlaid. --layout-only draws only the task layout
from task.json (RUN_DIR may also be the path of a task .json file); default out RUN_DIR/layout.png.
Prints each path written. Errors: one line on stderr, exit status 1.

Cost contour: c(x, y) = w_obstacle * sum_i exp(-obstacle_sharpness * ((x-x_i)^2 + (y-y_i)^2)),
the obstacle term of the state cost (Williams, Rombokas & Daniel 2014, section 5).
"""

import argparse
import csv
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_io import PlotError, is_num, read_json_object  # noqa: E402

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.axes_grid1 import make_axes_locatable  # noqa: E402

PROG = "plot_trial.py"
DPI = 150
GRID_N = 400  # contour grid points per axis; 400^2 evaluations take a few ms
TRIAL_RE = re.compile(r"^trial_(\d+)\.csv$")

# Columns the drawing reads. The writer emits more: t_s, true_{px..r}, est_{px..r}, cmd_{p,q,r},
# cmd_thrust_n, cost, waypoint, lap, contact (one row per 20 ms control step).
REQUIRED_COLUMNS = ("t_s", "true_px", "true_py", "true_vx", "true_vy", "true_vz", "contact")
ESTIMATE_COLUMNS = ("est_px", "est_py")
STRING_COLUMNS = ("contact",)
CONTACT_NONE = "none"


# ----------------------------------------------------------------------------------------------
# Input


def _get(obj, path, kind, where):
    """obj[path[0]][path[1]]... checked to be of `kind` (a type or tuple of types)."""
    cur = obj
    for i, key in enumerate(path):
        if not isinstance(cur, dict) or key not in cur:
            raise PlotError(f"{where}: missing key '{'.'.join(path[: i + 1])}'")
        cur = cur[key]
    if kind is float:
        ok = is_num(cur)
    else:
        ok = isinstance(cur, kind)
    if not ok:
        raise PlotError(f"{where}: '{'.'.join(path)}' has the wrong type ({type(cur).__name__})")
    return float(cur) if kind is float else cur


def load_task(path):
    """Parse and validate task.json into a plain dict of floats and lists."""
    raw = read_json_object(path)

    task = {"name": raw.get("name") if isinstance(raw.get("name"), str) else ""}
    arena = {}
    for key in ("x_min_m", "x_max_m", "y_min_m", "y_max_m"):
        arena[key] = _get(raw, ("arena", key), float, path)
    if arena["x_min_m"] >= arena["x_max_m"] or arena["y_min_m"] >= arena["y_max_m"]:
        raise PlotError(f"{path}: arena bounds are empty (min >= max)")
    vr = raw.get("arena", {}).get("vehicle_radius_m", 0.0)
    arena["vehicle_radius_m"] = float(vr) if isinstance(vr, (int, float)) else 0.0
    task["arena"] = arena

    obstacles = _get(raw, ("obstacles",), list, path)
    task["obstacles"] = []
    for i, ob in enumerate(obstacles):
        where = f"{path}: obstacles[{i}]"
        task["obstacles"].append(
            tuple(_get(ob, (k,), float, where) for k in ("x_m", "y_m", "radius_m")))

    waypoints = _get(raw, ("waypoints",), list, path)
    if not waypoints:
        raise PlotError(f"{path}: 'waypoints' is empty")
    task["waypoints"] = []
    for i, wp in enumerate(waypoints):
        if (not isinstance(wp, list) or len(wp) < 2 or
                not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in wp)):
            raise PlotError(f"{path}: waypoints[{i}] must be a list of numbers [x, y, z]")
        task["waypoints"].append((float(wp[0]), float(wp[1])))

    task["switch_radius_m"] = _get(raw, ("switch_radius_m",), float, path)
    task["laps"] = raw.get("laps") if isinstance(raw.get("laps"), int) else None
    task["w_obstacle"] = _get(raw, ("cost", "w_obstacle"), float, path)
    task["obstacle_sharpness"] = _get(raw, ("cost", "obstacle_sharpness"), float, path)
    return task


def load_trial(path):
    """Read trial_NN.csv into {column: np.ndarray}; strings for STRING_COLUMNS."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise PlotError(f"{path}: cannot read: {e}")
    if not rows:
        raise PlotError(f"{path}: empty file (no header)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise PlotError(f"{path}: missing column(s): {', '.join(missing)}")
    body = [r for r in rows[1:] if r and any(cell.strip() for cell in r)]
    if not body:
        raise PlotError(f"{path}: no data rows")
    wanted = list(REQUIRED_COLUMNS) + [c for c in ESTIMATE_COLUMNS if c in header]
    index = {c: header.index(c) for c in wanted}
    data = {}
    for col in wanted:
        j = index[col]
        cells = []
        for n, r in enumerate(body):
            if j >= len(r):
                raise PlotError(f"{path}: line {n + 2}: too few fields ({len(r)})")
            cells.append(r[j].strip())
        if col in STRING_COLUMNS:
            data[col] = cells
            continue
        try:
            data[col] = np.array(cells, dtype=float)
        except ValueError:
            bad = next(n for n, c in enumerate(cells) if not _is_number(c))
            raise PlotError(f"{path}: line {bad + 2}: column '{col}' is not a number: "
                            f"'{cells[bad]}'")
    if ESTIMATE_COLUMNS[0] not in data or ESTIMATE_COLUMNS[1] not in data:
        data.pop(ESTIMATE_COLUMNS[0], None)
        data.pop(ESTIMATE_COLUMNS[1], None)
    return data


def _is_number(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def load_summary(run_dir):
    """{trial number: entry} from RUN_DIR/summary.json; {} when absent or unreadable."""
    path = os.path.join(run_dir, "summary.json")
    if not os.path.isfile(path):
        return {}
    try:
        with open(path, encoding="utf-8") as f:
            raw = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        print(f"{PROG}: warning: {path}: ignored ({e})", file=sys.stderr)
        return {}
    trials = raw.get("trials") if isinstance(raw, dict) else None
    if not isinstance(trials, list):
        print(f"{PROG}: warning: {path}: no 'trials' list; ignored", file=sys.stderr)
        return {}
    out = {}
    for i, entry in enumerate(trials):
        if isinstance(entry, dict):
            n = entry.get("trial", i)
            out[n if isinstance(n, int) else i] = entry
    return out


def find_trials(run_dir):
    """Sorted [(trial number, csv path)]."""
    found = []
    for name in os.listdir(run_dir):
        m = TRIAL_RE.match(name)
        if m:
            found.append((int(m.group(1)), os.path.join(run_dir, name)))
    return sorted(found)


# ----------------------------------------------------------------------------------------------
# Drawing


def obstacle_cost(task, x, y):
    c = np.zeros_like(x)
    for ox, oy, _ in task["obstacles"]:
        c += np.exp(-task["obstacle_sharpness"] * ((x - ox) ** 2 + (y - oy) ** 2))
    return task["w_obstacle"] * c


def new_axes():
    fig, ax = plt.subplots(figsize=(7.6, 7.2), dpi=DPI)
    fig.pi2rh_cbars = 0
    ax.pi2rh_divider = make_axes_locatable(ax)  # colorbars are stacked to the right
    return fig, ax


def add_colorbar(fig, ax, mappable, label):
    cax = ax.pi2rh_divider.append_axes("right", size="3.5%", pad=0.12 if not fig.pi2rh_cbars
                                       else 0.55)
    fig.pi2rh_cbars = fig.pi2rh_cbars + 1
    cb = fig.colorbar(mappable, cax=cax)
    cb.set_label(label)
    return cb


def draw_layout(fig, ax, task, grid, mappable=None, label=None):
    """Cost contour, arena box, poles, waypoints; colorbars for `mappable` (if given) and the
    cost. Returns legend handles."""
    a = task["arena"]
    xs, ys, cost = grid
    vmax = max(float(cost.max()), 1e-9)
    levels = MaxNLocator(nbins=20).tick_values(0.0, vmax)
    cf = ax.contourf(xs, ys, cost, levels=levels, cmap="Blues", vmin=0.0,
                     vmax=levels[-1] * 1.15, zorder=0)
    ax.contour(xs, ys, cost, levels=levels[2::4], colors="#3b5b7a", linewidths=0.4, alpha=0.5,
               zorder=1)
    if mappable is not None:
        add_colorbar(fig, ax, mappable, label)
    cb = add_colorbar(fig, ax, cf, "obstacle cost")
    cb.locator = MaxNLocator(nbins=6)
    cb.update_ticks()

    ax.add_patch(Rectangle((a["x_min_m"], a["y_min_m"]), a["x_max_m"] - a["x_min_m"],
                           a["y_max_m"] - a["y_min_m"], fill=False, edgecolor="0.25",
                           linewidth=1.0, zorder=2))
    for ox, oy, r in task["obstacles"]:
        ax.add_patch(Circle((ox, oy), r, facecolor="0.15", edgecolor="black", linewidth=0.8,
                            zorder=5))
    sr = task["switch_radius_m"]
    for i, (wx, wy) in enumerate(task["waypoints"]):
        ax.add_patch(Circle((wx, wy), sr, fill=False, edgecolor="#d62728", linestyle="--",
                            linewidth=1.0, zorder=4))
        ax.plot(wx, wy, marker="o", markersize=12, markerfacecolor="white",
                markeredgecolor="#d62728", markeredgewidth=1.5, linestyle="none", zorder=14)
        ax.text(wx, wy, str(i + 1), ha="center", va="center", fontsize=7.5, fontweight="bold",
                color="#d62728", zorder=15)

    pad = 0.05 * max(a["x_max_m"] - a["x_min_m"], a["y_max_m"] - a["y_min_m"])
    ax.set_xlim(a["x_min_m"] - pad, a["x_max_m"] + pad)
    ax.set_ylim(a["y_min_m"] - pad, a["y_max_m"] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="0.6", linewidth=0.3, alpha=0.5)
    ax.set_axisbelow(True)

    return [
        Patch(facecolor="0.15", edgecolor="black", label="obstacle pole"),
        Line2D([], [], marker="o", markersize=9, markerfacecolor="white",
               markeredgecolor="#d62728", linestyle="none", label="waypoint (1-3)"),
        Line2D([], [], color="#d62728", linestyle="--", linewidth=1.0,
               label=f"switch radius {sr:g} m"),
    ]


def make_grid(task):
    a = task["arena"]
    xs = np.linspace(a["x_min_m"], a["x_max_m"], GRID_N)
    ys = np.linspace(a["y_min_m"], a["y_max_m"], GRID_N)
    gx, gy = np.meshgrid(xs, ys)
    return xs, ys, obstacle_cost(task, gx, gy)


def outcome_text(trial, data, summary):
    """(title fragment, crashed?, contact string)."""
    contact = data["contact"][-1] if data is not None else CONTACT_NONE
    entry = summary.get(trial)
    parts = []
    t = entry.get("time_s") if entry else None
    if not isinstance(t, (int, float)) and data is not None:
        t = float(data["t_s"][-1])
    if isinstance(t, (int, float)):
        parts.append(f"{t:.2f} s")
    if entry and isinstance(entry.get("total_cost"), (int, float)):
        parts.append(f"total cost {entry['total_cost']:.0f}")
    if entry and isinstance(entry.get("closest_passes_mean_m"), (int, float)):
        parts.append(f"closest passes {entry['closest_passes_mean_m']:.2f} m")
    if entry and isinstance(entry.get("contact"), str):
        contact = entry["contact"]
    crashed = contact != CONTACT_NONE
    if entry and isinstance(entry.get("completed"), bool):
        outcome = "completed" if entry["completed"] else "not completed"
        if crashed:
            outcome += f" ({contact.replace('_', ' ')})"
    else:
        outcome = f"crash: {contact.replace('_', ' ')}" if crashed else "no contact"
    parts.append(outcome)
    return parts, crashed, contact


def draw_trial(task, grid, trial, data, summary, out_path, color_by):
    fig, ax = new_axes()
    px, py = data["true_px"], data["true_py"]
    if color_by == "speed":
        value = np.sqrt(data["true_vx"] ** 2 + data["true_vy"] ** 2 + data["true_vz"] ** 2)
        label, cmap = "speed [m/s]", "plasma"
    else:
        value = data["t_s"]
        label, cmap = "time [s]", "viridis"
    pts = np.column_stack([px, py]).reshape(-1, 1, 2)
    segs = np.concatenate([pts[:-1], pts[1:]], axis=1)
    lc = LineCollection(segs, cmap=cmap, linewidths=1.8, zorder=10, capstyle="round")
    lc.set_array(0.5 * (value[:-1] + value[1:]) if len(value) >= 2 else value)
    lc.set_clim(float(value.min()), max(float(value.max()), float(value.min()) + 1e-9))
    handles = draw_layout(fig, ax, task, grid, lc, label)
    ax.add_collection(lc)

    if "est_px" in data:
        ax.plot(data["est_px"], data["est_py"], color="0.1", linestyle=(0, (3, 2)),
                linewidth=0.6, alpha=0.7, zorder=9)
        handles.append(Line2D([], [], color="0.1", linestyle=(0, (3, 2)), linewidth=0.8,
                              label="estimated trajectory"))
    handles.append(Line2D([], [], color=plt.get_cmap(cmap)(0.55), linewidth=1.8,
                          label=f"true trajectory (colour: {label.split(' ')[0]})"))

    handles += draw_endpoints(ax, px, py, data["contact"][-1], "black")
    parts, _, _ = outcome_text(trial, data, summary)
    prefix = f"{task['name']}: " if task["name"] else ""
    ax.set_title(f"{prefix}trial {trial}, {parts[-1]}\n" + "  ·  ".join(parts[:-1]),
                 fontsize=10)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3,
              fontsize=8, frameon=False)
    save(fig, out_path)


def draw_endpoints(ax, px, py, last_contact, edge):
    ax.plot(px[0], py[0], marker="o", markersize=8, markerfacecolor="#2ca02c",
            markeredgecolor=edge, linestyle="none", zorder=12)
    handles = [Line2D([], [], marker="o", markersize=7, markerfacecolor="#2ca02c",
                      markeredgecolor="black", linestyle="none", label="start")]
    if last_contact != CONTACT_NONE:
        ax.plot(px[-1], py[-1], marker="X", markersize=14, markerfacecolor="red",
                markeredgecolor="white", markeredgewidth=1.0, linestyle="none", zorder=13)
        handles.append(Line2D([], [], marker="X", markersize=10, markerfacecolor="red",
                              markeredgecolor="white", linestyle="none",
                              label="crash (" + last_contact.replace("_", " ") + ")"))
    else:
        ax.plot(px[-1], py[-1], marker="s", markersize=7, markerfacecolor="white",
                markeredgecolor=edge, markeredgewidth=1.2, linestyle="none", zorder=12)
        handles.append(Line2D([], [], marker="s", markersize=6, markerfacecolor="white",
                              markeredgecolor="black", linestyle="none", label="end"))
    return handles


def draw_overlay(task, grid, trials, summary, out_path):
    fig, ax = new_axes()
    handles = draw_layout(fig, ax, task, grid)
    colors = plt.get_cmap("tab10")
    crashes = []
    for k, (trial, data) in enumerate(trials):
        col = colors(k % 10)
        px, py = data["true_px"], data["true_py"]
        parts, _, _ = outcome_text(trial, data, summary)
        ax.plot(px, py, color=col, linewidth=1.2, alpha=0.9, zorder=10,
                label=f"trial {trial}: " + ", ".join(p for p in parts
                                                      if not p.startswith("closest")))
        ax.plot(px[0], py[0], marker="o", markersize=6, markerfacecolor=col,
                markeredgecolor="black", linestyle="none", zorder=12)
        if data["contact"][-1] != CONTACT_NONE:
            crashes.append((px[-1], py[-1]))
        else:
            ax.plot(px[-1], py[-1], marker="s", markersize=6, markerfacecolor="white",
                    markeredgecolor=col, markeredgewidth=1.2, linestyle="none", zorder=12)
    for cx, cy in crashes:
        ax.plot(cx, cy, marker="X", markersize=13, markerfacecolor="red", markeredgecolor="white",
                markeredgewidth=1.0, linestyle="none", zorder=13)
    handles += [h for h in ax.get_lines() if not h.get_label().startswith("_")]
    handles += [Line2D([], [], marker="o", markersize=6, markerfacecolor="0.6",
                       markeredgecolor="black", linestyle="none", label="start"),
                Line2D([], [], marker="s", markersize=6, markerfacecolor="white",
                       markeredgecolor="0.3", linestyle="none", label="end")]
    if crashes:
        handles.append(Line2D([], [], marker="X", markersize=10, markerfacecolor="red",
                              markeredgecolor="white", linestyle="none", label="crash"))
    n_done = sum(1 for t, d in trials
                 if summary.get(t, {}).get("completed") is True)
    prefix = f"{task['name']}: " if task["name"] else ""
    title = f"{prefix}{len(trials)} trial{'s' if len(trials) != 1 else ''}"
    if summary:
        title += f", {n_done} completed"
    ax.set_title(title, fontsize=10)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2,
              fontsize=8, frameon=False)
    save(fig, out_path)


def draw_layout_only(task, grid, out_path):
    fig, ax = new_axes()
    handles = draw_layout(fig, ax, task, grid)
    name = task["name"] or "task"
    laps = f", {task['laps']} laps" if task["laps"] else ""
    ax.set_title(f"{name}: {len(task['waypoints'])} waypoints, {len(task['obstacles'])} "
                 f"obstacles{laps}", fontsize=10)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3,
              fontsize=8, frameon=False)
    save(fig, out_path)


def save(fig, out_path):
    d = os.path.dirname(os.path.abspath(out_path))
    if not os.path.isdir(d):
        raise PlotError(f"{out_path}: output folder does not exist")
    try:
        fig.savefig(out_path, dpi=DPI, bbox_inches="tight")
    except OSError as e:
        raise PlotError(f"{out_path}: cannot write: {e}")
    finally:
        plt.close(fig)
    print(out_path)


# ----------------------------------------------------------------------------------------------


def main(argv):
    p = argparse.ArgumentParser(
        prog=PROG, description="Plot pi2rh trials over the obstacle-cost contour (paper Fig. 1).")
    p.add_argument("run_dir", metavar="RUN_DIR",
                   help="folder with task.json and trial_NN.csv (and optionally summary.json)")
    p.add_argument("--out", metavar="PNG", help="output file (one trial, or --layout-only)")
    p.add_argument("--trial", type=int, metavar="N", help="draw only trial N")
    p.add_argument("--layout-only", action="store_true",
                   help="draw just the task layout from task.json (no CSV needed)")
    p.add_argument("--color-by", choices=("time", "speed"), default="time",
                   help="colour of the true trajectory (default: time)")
    p.add_argument("--no-estimate", action="store_true", help="do not draw the estimated path")
    args = p.parse_args(argv)

    run_dir = args.run_dir
    if args.layout_only and os.path.isfile(run_dir) and run_dir.endswith(".json"):
        task_path = run_dir
        run_dir = os.path.dirname(run_dir) or "."
    else:
        if not os.path.isdir(run_dir):
            raise PlotError(f"{run_dir}: no such run folder")
        task_path = os.path.join(run_dir, "task.json")
    task = load_task(task_path)
    grid = make_grid(task)

    if args.layout_only:
        draw_layout_only(task, grid, args.out or os.path.join(run_dir, "layout.png"))
        return 0

    trials = find_trials(run_dir)
    if not trials:
        raise PlotError(f"{run_dir}: no trial_NN.csv files")
    if args.trial is not None:
        trials = [t for t in trials if t[0] == args.trial]
        if not trials:
            raise PlotError(f"{run_dir}: no trial_{args.trial:02d}.csv")
    elif args.out and len(trials) > 1:
        raise PlotError(f"--out needs --trial N: {run_dir} holds {len(trials)} trials")

    summary = load_summary(run_dir)
    loaded = []
    for n, path in trials:
        data = load_trial(path)
        if args.no_estimate:
            data.pop("est_px", None)
            data.pop("est_py", None)
        loaded.append((n, data))
        out = args.out or os.path.join(run_dir, f"trial_{n:02d}.png")
        draw_trial(task, grid, n, data, summary, out, args.color_by)
    if args.trial is None and not args.out:
        draw_overlay(task, grid, loaded, summary, os.path.join(run_dir, "trials.png"))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except PlotError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        sys.exit(1)
