"""Input helpers shared by the plotting scripts: one-line user errors and checked JSON reading."""

import json
import math
import os


class PlotError(Exception):
    """A user-facing error: printed as one line, exit status 1."""


def is_num(v):
    """A finite JSON number (bool excluded)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def read_json_object(path):
    """The top-level object of a JSON file; PlotError naming the file for anything else."""
    if not os.path.isfile(path):
        raise PlotError(f"{path}: not found")
    try:
        with open(path, encoding="utf-8") as f:
            raw = json.load(f)
    except json.JSONDecodeError as e:
        raise PlotError(f"{path}: malformed JSON: {e.msg} at line {e.lineno} column {e.colno}")
    except (OSError, UnicodeDecodeError) as e:
        raise PlotError(f"{path}: cannot read: {e}")
    if not isinstance(raw, dict):
        raise PlotError(f"{path}: top level must be an object")
    return raw
