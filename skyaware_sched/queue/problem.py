"""A physics-free description of one night's queue problem, and what every solver derives from it.

:class:`QueueProblem` holds a slot grid, the targets (what to observe, how long, how often)
and per (target, slot) arrays shaped ``(n_targets, n_slots)`` that say when an exposure may
START: ``observable`` (altitude/airmass/twilight/Moon limits hold for the whole exposure),
``contamination_ms`` (predicted contamination error |bias| + sigma of an exposure starting
there, m/s) and ``airmass``. The optimiser never looks at the sky itself: the forecast (or a
test) fills these arrays. :meth:`QueueProblem.from_frame` maps a tidy forecast DataFrame with
one row per (target, slot) onto it.

Units: times are astropy ``Time`` (UTC); durations in seconds (``*_s``) or hours (``*_h``);
velocities in m/s (``*_ms``); angles in degrees; rates in deg/s.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import astropy.units as u
import numpy as np
import pandas as pd
from astropy.coordinates import AltAz, SkyCoord
from astropy.time import Time

from ..errors import InputError
from ..instruments import load_instrument

@dataclass(frozen=True)
class Budget:
    """The contamination budget.

    per_exposure_ms : the limit on one exposure's predicted contamination error (m/s);
        default 0.10 m/s = 10 cm/s (Roy et al. 2020). ``None`` means no per-exposure limit.
    soft_weight : ``None`` (default) makes the per-exposure limit HARD: a visit may only start
        where every one of its exposures is predicted under the limit. A number makes it SOFT:
        any observable start is allowed and each exposure over the limit costs
        ``soft_weight * (contamination - limit) / limit`` priority units in the objective.
    per_target_total_ms : optional accumulated budget: the sum over a target's scheduled
        exposures of their contamination errors (m/s) may not exceed this in the night.
    unknown : what a NaN contamination means: ``"infeasible"`` (default, conservative: it is
        not known to be under budget) or ``"zero"`` (treated as uncontaminated).
    """

    per_exposure_ms: float | None = 0.10
    soft_weight: float | None = None
    per_target_total_ms: float | None = None
    unknown: str = "infeasible"

    def __post_init__(self):
        if self.per_exposure_ms is not None and not self.per_exposure_ms > 0:
            raise InputError("the per-exposure budget must be > 0 m/s", field="budget")
        if self.soft_weight is not None and not self.soft_weight >= 0:
            raise InputError("soft_weight must be >= 0", field="soft_weight")
        if self.soft_weight is not None and self.per_exposure_ms is None:
            raise InputError("a soft budget needs per_exposure_ms", field="soft_weight")
        if self.per_target_total_ms is not None and not self.per_target_total_ms > 0:
            raise InputError("per_target_total_ms must be > 0 m/s", field="per_target_total_ms")
        if self.unknown not in ("infeasible", "zero"):
            raise InputError("unknown must be 'infeasible' or 'zero'", field="unknown")

    @property
    def hard(self) -> bool:
        return self.per_exposure_ms is not None and self.soft_weight is None


@dataclass(frozen=True)
class Overheads:
    """Time between science exposures.

    Every visit (``exposures_per_visit`` back-to-back exposures of one target) is preceded by
    an overhead during which the shutter is closed:

    * fixed model (``slew_rate_az_deg_s is None``): ``acquisition_s`` before every visit
      (slew + settle + acquisition lumped together). Default 300 s.
    * sequence-dependent model (both slew rates given): ``settle_s + slew`` where
      ``slew = max(|d az| / slew_rate_az_deg_s, |d alt| / slew_rate_alt_deg_s)`` between the
      previous target and the next one (alt-az mount, both axes move at once); |d az| is taken
      the short way round, or, with ``az_wrap_deg``, the way that does not cross that azimuth
      (a cable-wrap limit, as TTP models Keck I). The first visit of the night pays
      ``settle_s``. The numbers come from an instrument's ``[slew]`` table
      (:meth:`from_instrument`; :meth:`wiyn_like` = NEID's, :meth:`keck_like` = KPF's).

    ``readout_s`` is added after every exposure (detector readout, default 0 s).
    Durations are rounded UP to whole slots.
    """

    acquisition_s: float = 300.0
    readout_s: float = 0.0
    slew_rate_az_deg_s: float | None = None
    slew_rate_alt_deg_s: float | None = None
    settle_s: float = 120.0
    az_wrap_deg: float | None = None

    def __post_init__(self):
        for name in ("acquisition_s", "readout_s", "settle_s"):
            if not getattr(self, name) >= 0:
                raise InputError(f"{name} must be >= 0 s", field=name)
        rates = (self.slew_rate_az_deg_s, self.slew_rate_alt_deg_s)
        if (rates[0] is None) != (rates[1] is None):
            raise InputError("give both slew rates or neither", field="slew_rate_az_deg_s")
        if rates[0] is not None and not (rates[0] > 0 and rates[1] > 0):
            raise InputError("slew rates must be > 0 deg/s", field="slew_rate_az_deg_s")
        if self.az_wrap_deg is not None and not 0.0 <= self.az_wrap_deg <= 360.0:
            raise InputError("az_wrap_deg must be in [0, 360] deg", field="az_wrap_deg")

    @property
    def sequence_dependent(self) -> bool:
        return self.slew_rate_az_deg_s is not None

    @classmethod
    def fixed(cls, acquisition_s: float = 300.0, readout_s: float = 0.0) -> "Overheads":
        return cls(acquisition_s=acquisition_s, readout_s=readout_s)

    @classmethod
    def from_instrument(cls, instrument, readout_s: float | None = None) -> "Overheads":
        """Sequence-dependent slews from an instrument's ``[slew]`` table (a packaged id such as
        ``"neid-hr"``, a TOML path or an Instrument); ``readout_s`` defaults to the
        instrument's."""
        inst = load_instrument(instrument)
        readout_s = inst.readout_s if readout_s is None else readout_s
        if inst.slew is None:
            raise InputError(f"instrument {inst.id!r} has no [slew] table (telescope slew "
                             "rates); add one to its TOML file or use a fixed acquisition time",
                             field="slews")
        return cls(readout_s=readout_s, slew_rate_az_deg_s=inst.slew.az_rate_deg_s,
                   slew_rate_alt_deg_s=inst.slew.alt_rate_deg_s, settle_s=inst.slew.settle_s,
                   az_wrap_deg=inst.slew.az_wrap_deg)

    @classmethod
    def wiyn_like(cls, readout_s: float | None = None) -> "Overheads":
        """WIYN-like slews (NEID's ``[slew]`` table: 1 deg/s per axis, 120 s settle, assumed)."""
        return cls.from_instrument("neid-hr", readout_s=readout_s)

    @classmethod
    def keck_like(cls, readout_s: float | None = None) -> "Overheads":
        """Keck-like slews (KPF's ``[slew]`` table: 0.85 / 0.65 deg/s in az / alt and 15 s
        settle after AstroQ's Keck-I model, cable wrap at 270 deg after TTP's Keck1) and
        KPF's 47 s readout."""
        return cls.from_instrument("kpf", readout_s=readout_s)

    def slew_s(self, alt1_deg, az1_deg, alt2_deg, az2_deg):
        """Slew time (s) between two alt/az positions (arrays broadcast), without settle."""
        az1, az2 = np.asarray(az1_deg, dtype=float), np.asarray(az2_deg, dtype=float)
        if self.az_wrap_deg is None:
            daz = np.abs(az1 - az2) % 360.0
            daz = np.minimum(daz, 360.0 - daz)
        else:  # azimuth measured from the wrap limit: the mount never passes through it
            daz = np.abs((az1 - self.az_wrap_deg) % 360.0 - (az2 - self.az_wrap_deg) % 360.0)
        dalt = np.abs(np.asarray(alt1_deg) - np.asarray(alt2_deg))
        return np.maximum(daz / self.slew_rate_az_deg_s, dalt / self.slew_rate_alt_deg_s)

    def max_slew_s(self) -> float:
        """The longest slew possible: half a turn in azimuth (a whole one with a cable wrap) or
        90 deg in elevation, whichever takes longer."""
        turn = 180.0 if self.az_wrap_deg is None else 360.0
        return max(turn / self.slew_rate_az_deg_s, 90.0 / self.slew_rate_alt_deg_s)


def _as_1d(values, n, name, dtype=float):
    arr = np.asarray(values, dtype=dtype)
    if arr.ndim == 0:
        arr = np.full(n, arr.item(), dtype=dtype)
    if arr.shape != (n,):
        raise InputError(f"{name} must have one value per target ({n}), got shape {arr.shape}",
                         field=name)
    return arr


@dataclass
class QueueProblem:
    """One night to schedule.

    start : Time of the start of slot 0 (UTC).
    slot_s : slot length in s (default 60 s = 1-minute resolution).
    names : target names, shape (n,).
    priority : > 0, larger = more important; a scheduled visit scores its target's priority
        (TTP-style objective, Handley et al. 2024).
    exptime_s : exposure time of one exposure (s).
    exposures_per_visit, visits : ints >= 1 (visits = visits requested in the night).
    min_visits : ints in [1, visits] (default 1): a target gets no visit or at least this
        many in the night (KPF-CC's ``n_intra_min``: fewer and the night does not count).
    min_spacing_h : minimum time between the starts of consecutive visits of a target (h).
    coords : SkyCoord (n,) or None; needed only for slews when ``alt_deg``/``az_deg`` are not
        given (with ``location``).
    observable : bool (n, n_slots): an exposure STARTING in the slot stays within the
        altitude/airmass/twilight/Moon limits for its whole duration.
    contamination_ms : float (n, n_slots) predicted contamination error (|bias| + sigma, m/s)
        of an exposure starting in the slot; NaN where unknown; ``None`` = no prediction
        (the budget is then not applied).
    airmass : float (n, n_slots) at the slot (NaN allowed where not observable); ``None``.
    alt_deg, az_deg : float (n, n_slots) target position at the slot start, for slews.
    location : EarthLocation, for computing alt/az from coords when needed.
    budget : :class:`Budget`; overheads : :class:`Overheads`.
    """

    start: Time
    names: np.ndarray
    priority: np.ndarray
    exptime_s: np.ndarray
    observable: np.ndarray
    slot_s: float = 60.0
    exposures_per_visit: np.ndarray | int = 1
    visits: np.ndarray | int = 1
    min_spacing_h: np.ndarray | float = 0.0
    contamination_ms: np.ndarray | None = None
    airmass: np.ndarray | None = None
    coords: SkyCoord | None = None
    alt_deg: np.ndarray | None = None
    az_deg: np.ndarray | None = None
    location: object | None = None
    budget: Budget = field(default_factory=Budget)
    overheads: Overheads = field(default_factory=Overheads)
    min_visits: np.ndarray | int = 1

    def __post_init__(self):
        self.start = Time(self.start).utc
        if not self.start.isscalar:
            raise InputError("start must be a single time", field="start")
        if not self.slot_s > 0:
            raise InputError("slot_s must be > 0", field="slot_s")
        self.names = np.asarray(self.names, dtype=str).reshape(-1)
        n = len(self.names)
        if len(set(self.names.tolist())) != n:
            raise InputError("target names must be unique", field="names")
        self.priority = _as_1d(self.priority, n, "priority")
        if n and not np.all(self.priority > 0):
            raise InputError("priorities must be > 0 (larger = more important)", field="priority")
        self.exptime_s = _as_1d(self.exptime_s, n, "exptime_s")
        if n and not np.all(self.exptime_s > 0):
            raise InputError("exposure times must be > 0 s", field="exptime_s")
        self.exposures_per_visit = _as_1d(self.exposures_per_visit, n, "exposures_per_visit", int)
        self.visits = _as_1d(self.visits, n, "visits", int)
        if n and (self.exposures_per_visit.min() < 1 or self.visits.min() < 1):
            raise InputError("exposures_per_visit and visits must be >= 1", field="visits")
        self.min_visits = _as_1d(self.min_visits, n, "min_visits", int)
        if n and not np.all((self.min_visits >= 1) & (self.min_visits <= self.visits)):
            bad = int(np.flatnonzero((self.min_visits < 1)
                                     | (self.min_visits > self.visits))[0])
            raise InputError(f"{self.names[bad]}: min_visits {self.min_visits[bad]} not in "
                             f"[1, visits = {self.visits[bad]}]", field="min_visits")
        self.min_spacing_h = _as_1d(self.min_spacing_h, n, "min_spacing_h")
        if n and not np.all(self.min_spacing_h >= 0):
            raise InputError("min_spacing_h must be >= 0", field="min_spacing_h")
        obs = np.asarray(self.observable)
        if obs.ndim != 2 or obs.shape[0] != n:
            raise InputError(f"observable must be shaped (n_targets={n}, n_slots), got "
                             f"{obs.shape}", field="observable")
        self.observable = obs.astype(bool)
        for name in ("contamination_ms", "airmass", "alt_deg", "az_deg"):
            arr = getattr(self, name)
            if arr is not None:
                arr = np.asarray(arr, dtype=float)
                if arr.shape != self.observable.shape:
                    raise InputError(f"{name} must be shaped {self.observable.shape}, got "
                                     f"{arr.shape}", field=name)
                setattr(self, name, arr)
        if self.coords is not None and n and len(self.coords) != n:
            raise InputError("coords must have one entry per target", field="coords")

    # ----------------------------------------------------------------- grid
    @property
    def n_targets(self) -> int:
        return len(self.names)

    @property
    def n_slots(self) -> int:
        return self.observable.shape[1]

    def slot_times(self) -> Time:
        """Start time of every slot."""
        return self.start + np.arange(self.n_slots) * self.slot_s * u.s

    def slot_time(self, index) -> Time:
        return self.start + np.asarray(index, dtype=float) * self.slot_s * u.s

    def slots(self, seconds) -> np.ndarray:
        """A duration in s rounded UP to whole slots."""
        return np.ceil(np.asarray(seconds, dtype=float) / self.slot_s - 1e-9).astype(int)

    # ------------------------------------------------------- derived quantities
    @property
    def exposure_slots(self) -> np.ndarray:
        """Slots taken by one exposure incl. readout, per target."""
        return self.slots(self.exptime_s + self.overheads.readout_s)

    @property
    def visit_slots(self) -> np.ndarray:
        return self.exposure_slots * self.exposures_per_visit

    @property
    def spacing_slots(self) -> np.ndarray:
        return self.slots(self.min_spacing_h * 3600.0)

    @property
    def lead_slots(self) -> int:
        """Overhead slots that precede every visit at least (acquisition, or settle)."""
        ov = self.overheads
        return int(self.slots(ov.settle_s if ov.sequence_dependent else ov.acquisition_s))

    def contamination_filled(self) -> np.ndarray:
        """Contamination with NaN replaced as the budget says (inf = infeasible, or 0)."""
        if self.contamination_ms is None:
            return np.zeros(self.observable.shape)
        fill = np.inf if self.budget.unknown == "infeasible" else 0.0
        return np.where(np.isnan(self.contamination_ms), fill, self.contamination_ms)

    def under_budget(self) -> np.ndarray:
        """bool (n, n_slots): an exposure starting here satisfies the HARD per-exposure limit."""
        if self.contamination_ms is None or not self.budget.hard:
            return np.ones(self.observable.shape, dtype=bool)
        return self.contamination_filled() <= self.budget.per_exposure_ms

    def exposure_offsets(self, target: int) -> np.ndarray:
        """Slot offsets of the exposures of one visit from the visit's start."""
        return np.arange(self.exposures_per_visit[target]) * self.exposure_slots[target]

    def visit_start_ok(self, *, budget: bool = True) -> np.ndarray:
        """bool (n, n_slots): a whole visit may start in the slot.

        Every exposure of the visit is observable (and, with ``budget``, under a hard budget),
        the visit ends inside the grid, and its preceding overhead fits after slot 0.
        """
        n, m = self.observable.shape
        ok_exp = self.observable & (self.under_budget() if budget else True)
        out = np.zeros((n, m), dtype=bool)
        for t in range(n):
            ok = np.ones(m, dtype=bool)
            for off in self.exposure_offsets(t):
                shifted = np.zeros(m, dtype=bool)
                if off < m:
                    shifted[: m - off] = ok_exp[t, off:]
                ok &= shifted
            last = m - self.visit_slots[t]
            ok[max(last + 1, 0):] = False
            ok[: min(self.lead_slots, m)] = False
            out[t] = ok
        return out

    def visit_contamination(self) -> np.ndarray:
        """float (n, n_slots, max_exposures): contamination of each exposure of a visit starting
        in the slot (NaN filled per the budget; inf past the grid)."""
        n, m = self.observable.shape
        k = int(self.exposures_per_visit.max()) if n else 1
        cont = self.contamination_filled()
        out = np.zeros((n, m, k))
        for t in range(n):
            for j, off in enumerate(self.exposure_offsets(t)):
                col = np.full(m, np.inf)
                if off < m:
                    col[: m - off] = cont[t, off:]
                out[t, :, j] = col
        return out

    def altaz(self) -> tuple[np.ndarray, np.ndarray]:
        """(alt_deg, az_deg) arrays (n, n_slots): given, or computed from coords + location."""
        if self.alt_deg is not None and self.az_deg is not None:
            return self.alt_deg, self.az_deg
        if self.coords is None or self.location is None:
            raise InputError("sequence-dependent slews need alt_deg/az_deg arrays or coords and "
                             "location", field="overheads")

        times = self.slot_times()
        frame = AltAz(obstime=times[None, :], location=self.location)
        aa = self.coords[:, None].transform_to(frame)
        self.alt_deg = np.asarray(aa.alt.deg, dtype=float)
        self.az_deg = np.asarray(aa.az.deg, dtype=float)
        return self.alt_deg, self.az_deg

    def subset(self, index) -> "QueueProblem":
        """The same night for a subset of targets (index array or boolean mask)."""
        idx = np.arange(self.n_targets)[index]
        pick = lambda a: None if a is None else a[idx]  # noqa: E731
        return QueueProblem(
            start=self.start, names=self.names[idx], priority=self.priority[idx],
            exptime_s=self.exptime_s[idx], observable=self.observable[idx], slot_s=self.slot_s,
            exposures_per_visit=self.exposures_per_visit[idx], visits=self.visits[idx],
            min_visits=self.min_visits[idx], min_spacing_h=self.min_spacing_h[idx],
            contamination_ms=pick(self.contamination_ms),
            airmass=pick(self.airmass), coords=None if self.coords is None else self.coords[idx],
            alt_deg=pick(self.alt_deg), az_deg=pick(self.az_deg), location=self.location,
            budget=self.budget, overheads=self.overheads)

    # ------------------------------------------------------------- from a frame
    @classmethod
    def from_frame(cls, frame, targets, *, start: Time | None = None, slot_s: float = 60.0,
                   slot_column: str = "slot", target_column: str = "target",
                   observable_column: str = "observable",
                   contamination_column: str = "total_ms", airmass_column: str = "airmass",
                   alt_column: str = "altitude_deg", az_column: str = "azimuth_deg",
                   time_column: str = "start_utc", budget: Budget | None = None,
                   overheads: Overheads | None = None, location=None,
                   n_slots: int | None = None) -> "QueueProblem":
        """Build a problem from a tidy forecast DataFrame, one row per (target, slot).

        ``targets`` is a TargetList-like object (``names``, ``priority``, ``exptime_s``,
        ``visits``, ``min_separation_h``, optional ``exposures_per_visit``, ``min_visits``
        (0 = 1; above ``visits`` = ``visits``, as the semester planner reads it) and
        ``coords``) or a
        DataFrame with those columns. ``frame`` needs ``target`` (a name in targets),
        ``slot`` (int index from 0) or ``start_utc`` (ISO / Time, then ``start`` defaults to the
        earliest), ``observable`` (bool), and optionally ``total_ms`` (contamination error),
        ``airmass``, ``altitude_deg``, ``azimuth_deg``, ``unsafe`` (True = never under budget),
        ``exptime_s`` and ``n_exp`` (per target, used when the target list lacks them; the
        frame's exptime_s wins). Missing (target, slot) rows are not
        observable. ``n_slots`` fixes the grid length (default: up to the last row's slot).
        """
        def col(obj, name, default=None):
            if isinstance(obj, pd.DataFrame):
                return obj[name].to_numpy() if name in obj else default
            return getattr(obj, name, default)

        names = np.asarray(col(targets, "names", col(targets, "name")), dtype=str)
        index = {name: i for i, name in enumerate(names)}
        if target_column not in frame:
            raise InputError(f"forecast frame has no '{target_column}' column",
                             field=target_column)
        unknown = set(frame[target_column].astype(str)) - set(index)
        if unknown:
            raise InputError(f"forecast names targets not in the target list: "
                             f"{sorted(unknown)[:5]}", field=target_column)
        rows = frame[target_column].astype(str).map(index).to_numpy()
        slots, start = _frame_slots(frame, slot_column, time_column, start, slot_s)
        if slots.size and slots.min() < 0:
            raise InputError("forecast rows before the start of the grid", field=slot_column)
        last = int(slots.max()) + 1 if slots.size else 0
        if n_slots is None:
            n_slots = last
        elif last > n_slots:
            raise InputError(f"forecast rows beyond slot {n_slots - 1}", field=slot_column)
        shape = (len(names), n_slots)

        def grid(column, fill, dtype=float):
            arr = np.full(shape, fill, dtype=dtype)
            if column in frame:
                arr[rows, slots] = frame[column].to_numpy().astype(dtype)
                return arr
            return None

        observable = grid(observable_column, False, bool)
        if observable is None:
            raise InputError(f"forecast frame has no '{observable_column}' column",
                             field=observable_column)
        coords = col(targets, "coords")

        def per_target(column):
            """A per-target value the forecast repeats on its rows (first row of each target);
            NaN for targets without rows, None without the column."""
            if column not in frame:
                return None
            first = pd.Series(frame[column].to_numpy(dtype=float), index=rows)
            first = first.groupby(level=0).first()
            out = np.full(len(names), np.nan)
            out[first.index.to_numpy()] = first.to_numpy()
            return out

        epv = col(targets, "exposures_per_visit")
        if epv is None:
            n_exp = per_target("n_exp")
            epv = 1 if n_exp is None else np.nan_to_num(n_exp, nan=1.0).astype(int)
        exptime = col(targets, "exptime_s")
        frame_exptime = per_target("exptime_s")
        if frame_exptime is not None:  # the exposure time the forecast predicted for wins
            exptime = (frame_exptime if exptime is None else
                       np.where(np.isfinite(frame_exptime), frame_exptime, exptime))
        visits = np.broadcast_to(np.asarray(col(targets, "visits", 1), dtype=int),
                                 (len(names),))
        least = np.clip(np.asarray(col(targets, "min_visits", 1), dtype=int), 1, visits)
        contamination = grid(contamination_column, np.nan)
        if contamination is not None and "unsafe" in frame:
            unsafe = grid("unsafe", False, bool)
            contamination[unsafe] = np.inf  # outside the tables' valid regime: never under budget
        return cls(start=start, names=names, priority=col(targets, "priority"),
                   exptime_s=exptime, observable=observable, slot_s=slot_s,
                   exposures_per_visit=epv, visits=visits, min_visits=least,
                   min_spacing_h=np.nan_to_num(np.asarray(col(targets, "min_separation_h", 0.0),
                                                          dtype=float), nan=0.0),
                   contamination_ms=contamination,
                   airmass=grid(airmass_column, np.nan), coords=coords,
                   alt_deg=grid(alt_column, np.nan), az_deg=grid(az_column, np.nan),
                   location=location, budget=budget or Budget(),
                   overheads=overheads or Overheads())


def _frame_slots(frame, slot_column: str, time_column: str, start, slot_s: float):
    """(slot index of every row, Time of slot 0): the frame's ``slot`` column (slot 0 at
    ``start``, else dated by the ``start_utc`` of a row), or its ``start_utc`` times on a grid
    of ``slot_s`` from ``start`` (default the earliest)."""
    if slot_column in frame:
        slots = frame[slot_column].to_numpy().astype(int)
        if start is None:
            if time_column not in frame:
                raise InputError("give start= or a start_utc column", field="start")
            first = np.argmin(slots)
            start = Time(frame[time_column].iloc[first]) - slots[first] * slot_s * u.s
        return slots, start
    if time_column not in frame:
        raise InputError(f"forecast frame needs '{slot_column}' or '{time_column}'",
                         field=slot_column)
    times = Time(list(frame[time_column]))
    start = times.min() if start is None else Time(start)
    return np.rint(((times - start).to_value(u.s)) / slot_s).astype(int), start
