"""The allocated time: which nights (or parts of nights) the program may use.

An allocation CSV has one row per allocated night or piece of a night, in either form

- ``date, part``: the local date on which the night begins and ``full``, ``first-half`` or
  ``second-half`` (halves split at the midpoint between the two nautical twilights, the
  night of :func:`skyaware_sched.forecast.night_window`);
- ``start_utc, end_utc`` (aliases ``start``, ``stop``/``end``): the UTC times of the piece
  (ISO, or with an offset; AstroQ's ``start,stop`` files read as they are), with an
  optional ``date`` (the night it belongs to; without it, the local date of the evening).

Several rows on one night add up. Without a file every night of the range is allocated in
full. Pieces are clipped to the night (nautical twilights).
"""
from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta

import numpy as np

from ..errors import InputError
from ..forecast import NightGrid, parse_night
from ..readers import read_table_file
from ..times import parse_time

__all__ = ["Allocation", "read_allocation", "full_allocation", "PARTS"]

PARTS = ("full", "first-half", "second-half")
_PART_ALIASES = {"full": "full", "whole": "full", "first-half": "first-half",
                 "first_half": "first-half", "first half": "first-half",
                 "second-half": "second-half", "second_half": "second-half",
                 "second half": "second-half"}
_COLUMN_ALIASES = {"date": "date", "night": "date", "part": "part",
                   "start_utc": "start_utc", "start": "start_utc",
                   "end_utc": "end_utc", "end": "end_utc", "stop": "end_utc",
                   "stop_utc": "end_utc", "comment": "comment", "notes": "comment"}


@dataclass
class Allocation:
    """Per night of a :class:`~skyaware_sched.forecast.NightGrid`, the allocated pieces as
    (start, end) Julian dates (UTC), clipped to the night; ``source`` names the file."""

    windows: list          # one list of (start_jd, end_jd) per night of the grid
    source: str = "every night of the range"

    @property
    def nights_allocated(self) -> np.ndarray:
        """(n_nights,) bool: nights with any allocated time."""
        return np.array([bool(w) for w in self.windows])

    def hours(self) -> float:
        return float(sum(b - a for w in self.windows for a, b in w) * 24.0)

    def window_end_jd(self, grid: NightGrid) -> np.ndarray:
        """(n_slots,) for each slot start, the end (JD) of the allocated piece it lies in,
        or -inf when it lies in none: a visit starting in slot k fits when it ends before
        ``window_end_jd[k]``."""
        out = np.full(grid.n_slots, -np.inf)
        for n, pieces in enumerate(self.windows):
            a, b = grid.offsets[n], grid.offsets[n + 1]
            jd = grid.segments[n].jd
            for start, end in pieces:
                inside = (jd >= start - 1e-9) & (jd < end)
                out[a:b] = np.where(inside, np.maximum(out[a:b], end), out[a:b])
        return out


def full_allocation(grid: NightGrid) -> Allocation:
    """Every night of ``grid`` in full (nautical twilight to nautical twilight)."""
    return Allocation(windows=[[_night_bounds(grid, n)] for n in range(len(grid.nights))])


def _night_bounds(grid: NightGrid, n: int) -> tuple[float, float]:
    """(start, end) JD of night n: its first slot start to its last slot start + a step."""
    jd = grid.segments[n].jd
    return float(jd[0]), float(jd[-1] + grid.step_s / 86400.0)


def read_allocation(path, grid: NightGrid, site) -> Allocation:
    """Read an allocation CSV (see the module docstring) for the nights of ``grid``."""
    raw, _units = read_table_file(path, "allocation")
    file = str(path)
    cols = {}
    for col in raw.columns:
        key = _COLUMN_ALIASES.get(str(col).strip().lower())
        if key is None:
            raise InputError("unknown column (expected date and part, or start_utc and "
                             "end_utc, with an optional date and comment)", file=file,
                             field=str(col))
        cols[key] = col
    by_part = "part" in cols
    by_time = "start_utc" in cols or "end_utc" in cols
    if by_part == by_time or (by_part and "date" not in cols) or \
            (by_time and not ("start_utc" in cols and "end_utc" in cols)):
        raise InputError("an allocation needs columns date and part (full, first-half, "
                         "second-half), or start_utc and end_utc", file=file)
    index = {d: n for n, d in enumerate(grid.nights)}
    windows = [[] for _ in grid.nights]
    for i in range(len(raw)):
        row = i + 1
        if by_part:
            night = _night_index(raw[cols["date"]].iloc[i], index, grid, file, row,
                                 cols["date"])
            part = _PART_ALIASES.get(str(raw[cols["part"]].iloc[i]).strip().lower())
            if part is None:
                raise InputError(f"expected one of {', '.join(PARTS)}", file=file, row=row,
                                 field=cols["part"])
            start, end = _night_bounds(grid, night)
            mid = 0.5 * (start + end)
            piece = {"full": (start, end), "first-half": (start, mid),
                     "second-half": (mid, end)}[part]
        else:
            start = parse_time(raw[cols["start_utc"]].iloc[i], field=cols["start_utc"],
                               file=file, row=row)
            end = parse_time(raw[cols["end_utc"]].iloc[i], field=cols["end_utc"], file=file,
                             row=row)
            if not end.jd > start.jd:
                raise InputError("end_utc must be after start_utc", file=file, row=row,
                                 field=cols["end_utc"])
            if "date" in cols and str(raw[cols["date"]].iloc[i]).strip():
                night = _night_index(raw[cols["date"]].iloc[i], index, grid, file, row,
                                     cols["date"])
            else:  # the local date of the evening: 12 h before the piece starts
                local = (start.to_datetime(timezone=site.tz) - timedelta(hours=12)).date()
                night = _night_index(local, index, grid, file, row, cols["start_utc"])
            n0, n1 = _night_bounds(grid, night)
            piece = (max(start.jd, n0), min(end.jd, n1))
            if piece[1] <= piece[0]:
                raise InputError(f"{start.isot[:16]}-{end.isot[:16]} UTC lies outside the "
                                 f"night of {grid.nights[night]} (nautical twilights)",
                                 file=file, row=row, field=cols["start_utc"])
        windows[night].append(piece)
    return Allocation(windows=[_merge(w) for w in windows], source=file)


def _night_index(value, index, grid, file, row, field) -> int:
    night = parse_night(value, field, file=file, row=row)
    if night not in index:
        raise InputError(f"night {night} is outside the range {grid.nights[0]}.."
                         f"{grid.nights[-1]}", file=file, row=row, field=field)
    return index[night]


def _merge(pieces: list) -> list:
    """Overlapping or touching pieces of a night merged, in time order."""
    out = []
    for a, b in sorted(pieces):
        if out and a <= out[-1][1] + 1e-9:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out
