"""The epochs file's vocabulary: column names and aliases, which RV column wins, time
formats, and the instrument names of archives (DACE, radvel, RVBank) mapped to ids."""
from __future__ import annotations

import re

from ..errors import InputError
from ..instruments import instrument_ids

__all__ = ["EPOCH_COLUMN_ALIASES", "TIME_COLUMNS", "TARGET_COLUMNS", "RV_COLUMNS",
           "TIME_FORMATS", "INSTRUMENT_NAMES", "NOT_MODELLED", "DACE_INSTRUMENTS",
           "canonical_column", "rv_column_pair", "instrument_id", "NotModelled"]

#: canonical column -> its aliases (compared lower-case, spaces and dashes folded to "_");
#: the RV columns are in :data:`RV_COLUMNS`
EPOCH_COLUMN_ALIASES: dict[str, tuple[str, ...]] = {
    "target": ("name", "star", "starname", "object", "obj"),
    "time": ("time_utc", "utc", "time_mid"),
    "jd": ("jd_utc",),
    "mjd": ("mjd_utc",),
    "bjd": ("bjd_tdb",),
    "rjd": (),
    "exptime_s": ("exptime", "texp", "t_exp", "exposure_time", "exposure_time_s"),
    "sky_sb": ("sky_v", "sky_brightness"),
    "seeing": ("seeing_arcsec", "seeing_fwhm"),
    "instrument": ("ins_name", "inst", "tel", "telescope", "ins"),
    "method": ("correction",),
    "site": ("observatory",),
    # target-defining columns (as in skyaware_sched.targets)
    "ra": ("ra_deg",),
    "dec": ("dec_deg",),
    "vmag": ("v", "v_mag"),
    "rv_kms": ("rv_km_s",),
    "rv_err_kms": ("rv_err_km_s",),
    "pmra": ("pmra_masyr", "pm_ra_cosdec"),
    "pmdec": ("pmdec_masyr", "pm_dec"),
    "parallax": ("parallax_mas", "plx"),
    "epoch": ("ref_epoch",),
    # the star's spectral type, else its Teff (docs/spectral_types.md)
    "sptype": ("spectral_type", "spt", "sp_type", "spectype"),
    "teff": ("teff_k",),
}
#: measured RV columns (m/s unless a unit says otherwise) with their error columns, in
#: order of precedence: the first present is used, the others are listed as ignored
#: (HARPS RVBank, Trifonov et al. 2020: the NZP-corrected SERVAL ``mlc`` RVs before the DRS)
RV_COLUMNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("rv_ms", ("rv_err_ms", "e_rv_ms", "sig_rv_ms")),
    ("rv_m_s", ("rv_err_m_s", "e_rv_m_s")),
    ("vrad", ("svrad", "e_vrad")),                       # DACE
    ("mnvel", ("errvel",)),                              # radvel
    ("rv_mlc_nzp", ("e_rv_mlc_nzp",)),                   # HARPS RVBank
    ("rv_mlc", ("e_rv_mlc",)),
    ("rv_drs_nzp", ("e_rv_drs_nzp",)),
    ("rv_drs", ("e_rv_drs",)),
    ("rv", ("e_rv", "rv_err", "erv")),                   # VizieR and others
)
TIME_COLUMNS = ("time", "jd", "mjd", "bjd", "rjd")
#: ``--time-format`` values -> the kind of a numeric time column
TIME_FORMATS = {"jd_utc": "jd", "bjd_tdb": "bjd", "mjd_utc": "mjd", "rjd": "rjd"}
TARGET_COLUMNS = ("ra", "dec", "vmag", "rv_kms", "rv_err_kms", "pmra", "pmdec", "parallax",
                  "epoch", "sptype", "teff")
#: instrument names as archives write them (lower case, spaces and dashes removed, a
#: trailing number removed: HARPS03, HARPS15, ESPRESSO18, CORALIE07) -> instrument id
INSTRUMENT_NAMES = {"harps": "harps", "harpn": "harps-n", "harpsn": "harps-n",
                    "harpsnorth": "harps-n", "espresso": "espresso", "neid": "neid-hr",
                    "neidhr": "neid-hr", "neidhe": "neid-he", "kpf": "kpf", "expres": "expres"}
DACE_INSTRUMENTS = INSTRUMENT_NAMES  # the name it had when only DACE's names were mapped
#: instruments the tables do not model (same folding): their rows are skipped and reported;
#: radvel's example files code HIRES as ``j`` (after the 2004 upgrade) and ``k`` (before),
#: the APF as ``a``
NOT_MODELLED = {"hires": "HIRES", "hiresj": "HIRES", "hiresk": "HIRES", "j": "HIRES",
                "k": "HIRES", "apf": "APF", "levy": "APF", "a": "APF", "feros": "FEROS",
                "coralie": "CORALIE", "sophie": "SOPHIE", "elodie": "ELODIE",
                "carmenes": "CARMENES", "carmvis": "CARMENES", "carmnir": "CARMENES",
                "uves": "UVES", "pfs": "PFS", "hamilton": "Lick Hamilton", "lick": "Lick",
                "tull": "Tull", "hrs": "HET HRS", "hpf": "HPF", "spirou": "SPIRou",
                "nirps": "NIRPS", "maroonx": "MAROON-X", "irdirs": "IRD", "ird": "IRD",
                "chiron": "CHIRON", "minerva": "MINERVA", "aat": "AAT UCLES",
                "ucles": "AAT UCLES", "mcdonald": "McDonald"}


class NotModelled(InputError):
    """An instrument known to exist whose contamination the tables do not model."""


def _fold(label) -> str:
    return re.sub(r"[\s\-]+", "_", str(label).strip().lower())


_CANONICAL = {_fold(label): canon for canon, aliases in EPOCH_COLUMN_ALIASES.items()
              for label in (canon,) + aliases}


def canonical_column(label) -> str | None:
    """The canonical name of a column label (an alias, any case), or None if unknown (or an
    RV column: :func:`rv_column_pair`)."""
    return _CANONICAL.get(_fold(label))


def rv_column_pair(labels) -> tuple[str | None, str | None, list]:
    """(RV column, its error column, other RV columns not used) among ``labels`` (the
    file's own labels), by :data:`RV_COLUMNS` precedence."""
    folded = {_fold(x): str(x) for x in labels}
    chosen = err = None
    unused = []
    for rv, errors in RV_COLUMNS:
        if rv not in folded:
            continue
        if chosen is None:
            chosen = folded[rv]
            err = next((folded[e] for e in errors if e in folded), None)
        else:
            unused.append(folded[rv])
            unused += [folded[e] for e in errors if e in folded]
    return chosen, err, unused


def instrument_id(text: str) -> str:
    """The instrument id of ``text``: an id (``neid-hr``) or an archive name (HARPS03,
    HARPN, ESPRESSO18, NEID, KPF; :data:`INSTRUMENT_NAMES`). :class:`NotModelled` for a
    known instrument without tables (HIRES, APF, FEROS, CORALIE, ...), InputError for an
    unknown name (no file or row: the caller adds them)."""
    key = str(text).strip().lower()
    ids = instrument_ids()
    if key in ids:
        return key
    squashed = re.sub(r"[\s\-_]+", "", key)
    stripped = re.sub(r"\d+$", "", squashed)
    for name in (squashed, stripped):
        if name in INSTRUMENT_NAMES:
            return INSTRUMENT_NAMES[name]
    for name in (squashed, stripped):
        if name in NOT_MODELLED:
            raise NotModelled(f"instrument not modelled: {text!r} ({NOT_MODELLED[name]}; "
                              f"tables exist for {', '.join(ids)})")
    raise InputError(f"unknown instrument {text!r} (known: {', '.join(ids)}; archive names "
                     "such as HARPS03, HARPN, ESPRESSO18 are accepted; see docs/audit.md for "
                     "the instruments that are recognised but not modelled)")
