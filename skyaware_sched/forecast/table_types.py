"""Which error table each target reads: its spectral type's (docs/spectral_types.md).

A target's ``star_type`` (``TargetList.star_type``: from its ``sptype``, else its ``teff``,
else G2) maps to the packaged table type nearest in Teff
(:func:`skyaware_sched.tables.table_type`); the forecast looks up each group of targets in
its table and records, per (target, slot), the target's type (``star_type``) and the table's
(``table_sptype``). Where they differ the forecast says so in a note.
"""
from __future__ import annotations

import numpy as np

from ..sptypes import DEFAULT_SPTYPE
from ..tables import load_table, table_type

__all__ = ["star_types", "type_tables", "group_types", "merge_rows", "type_notes"]

#: at most this many target names in a note (then "and N more")
NOTE_NAMES = 5


def star_types(targets) -> np.ndarray:
    """(n_t,) the targets' own spectral types (``TargetList.star_type``; G2 without one)."""
    types = getattr(targets, "star_type", None)
    return (np.full(len(targets), DEFAULT_SPTYPE) if types is None
            else np.asarray(types, dtype=str))


def type_tables(targets, instrument: str, method: str, table=None) -> list:
    """[(rows, ErrorTable)]: the packaged table each target's type maps to (nearest in Teff,
    :func:`~skyaware_sched.tables.table_type`), ``rows`` a (n_t,) bool mask, hottest type
    first; one group when ``table`` is given (a user's or test table serves every target)."""
    n_t = len(targets)
    if table is not None or n_t == 0:
        return [(np.ones(n_t, bool), table if table is not None
                 else load_table(instrument, method))]
    types = star_types(targets)
    used_by_type = {t: table_type(instrument, method, t).used for t in dict.fromkeys(types)}
    used = np.array([used_by_type[t] for t in types])
    return [(used == c, load_table(instrument, method, sptype=c)) for c in dict.fromkeys(used)]


def group_types(groups: list, n_t: int) -> np.ndarray:
    """(n_t,) the type of the table each target reads, from :func:`type_tables`' groups."""
    out = np.full(n_t, DEFAULT_SPTYPE, dtype=object)
    for rows, table in groups:
        out[rows] = table.sptype
    return out.astype(str)


def merge_rows(rows: np.ndarray, new, old):
    """``new`` where ``rows`` (targets, the first axis), ``old`` elsewhere; arrays or dicts
    of arrays; ``old`` None: ``new`` itself."""
    if old is None:
        return new
    if isinstance(new, dict):
        return {k: merge_rows(rows, new[k], old[k]) for k in new}
    mask = rows.reshape(rows.shape + (1,) * (np.ndim(new) - 1))
    return np.where(mask, new, old)


def type_notes(targets, table_types: dict, instrument: str) -> list[str]:
    """One note per (star type, table type) pair that differ, e.g. "error tables: K1
    (5170 K) uses K2 (5100 K), the nearest available type (neid-hr none, ccf_subtraction):
    HD 1, HD 2". ``table_types`` maps each method to its (n_t,) table types."""
    names = np.asarray(getattr(targets, "names", [f"target{i}" for i in range(len(targets))]))
    types = star_types(targets)
    pairs: dict[tuple[str, str], list[str]] = {}
    for method, used in table_types.items():
        used = np.asarray(used, dtype=str)
        for star, tab in dict.fromkeys(zip(types, used)):
            if star != tab:
                pairs.setdefault((star, tab), []).append(method)
    notes = []
    for (star, tab), methods in pairs.items():
        choice = table_type(instrument, methods[0], star)
        who = names[types == star]
        listed = ", ".join(map(str, who[:NOTE_NAMES]))
        more = f" and {who.size - NOTE_NAMES} more" if who.size > NOTE_NAMES else ""
        # a table the caller gave (not the packaged choice) serves every type
        text = choice.note if choice.used == tab else f"{star} uses the {tab} table given"
        notes.append(f"error tables: {text} ({instrument} {', '.join(methods)}): "
                     f"{listed}{more}")
    return notes
