"""Helpers shared by the subcommands: JSON output and atomic file writing."""
from __future__ import annotations

import json
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def dumps(obj) -> str:
    """JSON text with numpy scalars/arrays converted and NaN/inf written as null."""
    return json.dumps(_jsonable(obj), indent=2)


@contextmanager
def atomic_output_dir(out: str | Path):
    """Write into a temporary sibling directory, then move each file into ``out``.

    Nothing half-written is left behind if the block raises.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield tmp
        out.mkdir(parents=True, exist_ok=True)
        for item in tmp.iterdir():
            os.replace(item, out / item.name)
    finally:
        for item in tmp.iterdir() if tmp.exists() else []:
            item.unlink()
        if tmp.exists():
            tmp.rmdir()
