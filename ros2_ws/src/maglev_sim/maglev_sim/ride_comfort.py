"""Ride-comfort measures of a vertical car-body acceleration PSD.

Units: PSDs here are one-sided (m/s^2)^2/Hz; g^2/Hz (g0 = 9.80665 m/s^2) only for limit
curves and display. Frequencies in Hz.

Sources of the constants:
  * ISO 2631-1:1997 "Mechanical vibration and shock - Evaluation of human exposure to
    whole-body vibration - Part 1: General requirements", Annex A (normative): W_k is the
    product of the band-limiting high-pass (f1 = 0.4 Hz) and low-pass (f2 = 100 Hz)
    2nd-order Butterworth filters, the acceleration-velocity transition
    (f3 = f4 = 12.5 Hz, Q4 = 0.63) and the upward step (f5 = 2.37 Hz, Q5 = 0.91,
    f6 = 3.35 Hz, Q6 = 0.91). The one-third-octave values of W_k in the standard's
    Table 3 (e.g. 0.482 at 1 Hz, 0.967 at 4 Hz, 1.054 at 6.3 Hz) are checked against this
    formula in tests/test_ride_comfort.py.
  * ISO 2631-1:1997 Annex C (informative), C.2.3: comfort reactions of public-transport
    passengers to a_w (overlapping bands, reproduced in ``COMFORT_BANDS``).
  * Sperling's ride index W_z (Sperling & Betzhold, Glasers Annalen 80, 1956), in the
    form given by Garg & Dukkipati, "Dynamics of Railway Vehicle Systems", Academic
    Press 1984, Sec. 12: W_z = 0.896 (b^3 F(f) / f)^(1/10), b peak acceleration [cm/s^2],
    vertical F(f) = 0.325 f^2 (0.5-5.9 Hz), 400/f^2 (5.9-20 Hz), 1 (> 20 Hz); for a
    spectrum W_z = (sum_i W_z,i^10)^(1/10) over its components.
"""
from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .constants import STANDARD_GRAVITY as G0  # [m/s^2]

# ISO 2631-1:1997 Annex A, weighting W_k (vertical, seated/standing/recumbent)
WK_PARAMETERS = {"f1": 0.4, "f2": 100.0, "f3": 12.5, "f4": 12.5, "q4": 0.63,
                 "f5": 2.37, "q5": 0.91, "f6": 3.35, "q6": 0.91}

# ISO 2631-1:1997 Annex C.2.3: (lower, upper) a_w [m/s^2] and the reaction; overlapping.
COMFORT_BANDS: tuple[tuple[float, float, str], ...] = (
    (0.0, 0.315, "not uncomfortable"),
    (0.315, 0.63, "a little uncomfortable"),
    (0.5, 1.0, "fairly uncomfortable"),
    (0.8, 1.6, "uncomfortable"),
    (1.25, 2.5, "very uncomfortable"),
    (2.0, math.inf, "extremely uncomfortable"),
)

# Sperling's ride-quality scale (Garg & Dukkipati 1984): W_z = 1 very good, 2 good,
# 3 satisfactory, 4 acceptable for running, 4.5 not acceptable for running, 5 dangerous.
# Stored as (upper W_z of the interval, wording of the interval).
SPERLING_SCALE: tuple[tuple[float, str], ...] = (
    (1.0, "very good"), (2.0, "very good to good"), (3.0, "good to satisfactory"),
    (4.0, "satisfactory to acceptable for running"),
    (4.5, "acceptable for running to not acceptable"), (5.0, "not acceptable for running"),
    (math.inf, "dangerous"),
)

SPERLING_F_MIN, SPERLING_F_MAX = 0.5, 30.0  # Hz, range of Sperling's experiments


def iso2631_wk(f_hz: np.ndarray | float) -> np.ndarray:
    """|W_k(j 2 pi f)| of ISO 2631-1:1997 Annex A (dimensionless); f > 0 [Hz]."""
    f = np.asarray(f_hz, dtype=float)
    p = 1j * 2.0 * math.pi * f
    w = {k: 2.0 * math.pi * v for k, v in WK_PARAMETERS.items() if k.startswith("f")}
    q = WK_PARAMETERS
    h_h = 1.0 / (1.0 + math.sqrt(2.0) * w["f1"] / p + (w["f1"] / p) ** 2)
    h_l = 1.0 / (1.0 + math.sqrt(2.0) * p / w["f2"] + (p / w["f2"]) ** 2)
    h_t = (1.0 + p / w["f3"]) / (1.0 + p / (q["q4"] * w["f4"]) + (p / w["f4"]) ** 2)
    h_s = ((1.0 + p / (q["q5"] * w["f5"]) + (p / w["f5"]) ** 2)
           / (1.0 + p / (q["q6"] * w["f6"]) + (p / w["f6"]) ** 2) * (w["f5"] / w["f6"]) ** 2)
    return np.abs(h_h * h_l * h_t * h_s)


def _check_psd(f_hz, psd, who: str) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(f_hz, dtype=float)
    g = np.asarray(psd, dtype=float)
    if f.shape != g.shape or f.ndim != 1 or f.size < 2:
        raise ValueError(f"{who}: f_hz and psd must be 1-D of equal length >= 2, got {f.shape}, {g.shape}")
    if np.any(np.diff(f) <= 0) or f[0] <= 0:
        raise ValueError(f"{who}: f_hz must be > 0 and strictly increasing")
    if np.any(~np.isfinite(g)) or np.any(g < 0):
        raise ValueError(f"{who}: psd must be finite and >= 0")
    return f, g


def weighted_rms(f_hz: np.ndarray, psd_m2s4_per_hz: np.ndarray) -> float:
    """ISO 2631-1 W_k-weighted r.m.s. acceleration a_w [m/s^2] = sqrt(int W_k^2 G df).

    The integral is the trapezoid rule over the given grid (use one that covers about
    0.2-200 Hz; W_k's band limits take care of the rest).
    """
    f, g = _check_psd(f_hz, psd_m2s4_per_hz, "weighted_rms")
    return float(math.sqrt(np.trapezoid(iso2631_wk(f) ** 2 * g, f)))


def unweighted_rms(f_hz: np.ndarray, psd_m2s4_per_hz: np.ndarray) -> float:
    """r.m.s. acceleration [m/s^2] = sqrt(int G df) over the given grid."""
    f, g = _check_psd(f_hz, psd_m2s4_per_hz, "unweighted_rms")
    return float(math.sqrt(np.trapezoid(g, f)))


def comfort_band(a_w: float) -> list[str]:
    """ISO 2631-1 Annex C.2.3 reaction(s) for a_w [m/s^2]; the bands overlap, so 1 or 2."""
    if not (math.isfinite(a_w) and a_w >= 0):
        raise ValueError(f"comfort_band: a_w = {a_w!r}: expected a finite value >= 0 m/s^2")
    return [label for lo, hi, label in COMFORT_BANDS if lo <= a_w < hi or (a_w == 0.0 and lo == 0.0)]


def sperling_f_vertical(f_hz: np.ndarray | float) -> np.ndarray:
    """Sperling's vertical frequency factor F(f) (Garg & Dukkipati 1984)."""
    f = np.asarray(f_hz, dtype=float)
    return np.where(f < 5.9, 0.325 * f**2, np.where(f < 20.0, 400.0 / f**2, 1.0))


def third_octave_bands(f_lo: float, f_hi: float) -> np.ndarray:
    """Exact base-10 one-third-octave centre frequencies 10^(n/10) in [f_lo, f_hi] [Hz]."""
    n = np.arange(math.ceil(10 * math.log10(f_lo) - 1e-9), math.floor(10 * math.log10(f_hi) + 1e-9) + 1)
    return 10.0 ** (n / 10.0)


def sperling_wz(f_hz: np.ndarray, psd_m2s4_per_hz: np.ndarray) -> float:
    """Sperling ride index W_z (vertical) of an acceleration PSD.

    W_z of a spectrum depends on how it is cut into components (b grows with the band
    width). We use one-third-octave bands between 0.5 and 30 Hz: b = sqrt(2) x band r.m.s.
    [cm/s^2] at the band centre f_c, W_z,i = 0.896 (b^3 F(f_c) / f_c)^0.1 and
    W_z = (sum W_z,i^10)^0.1. Returns 0 for a zero PSD.
    """
    f, g = _check_psd(f_hz, psd_m2s4_per_hz, "sperling_wz")
    total = 0.0
    for fc in third_octave_bands(SPERLING_F_MIN, SPERLING_F_MAX):
        lo, hi = fc * 10 ** -0.05, fc * 10 ** 0.05
        inner = f[(f > lo) & (f < hi)]
        grid = np.concatenate([[lo], inner, [hi]])
        var = float(np.trapezoid(np.interp(grid, f, g, left=0.0, right=0.0), grid))
        b_cm = 100.0 * math.sqrt(2.0 * var)
        total += 0.896**10 * b_cm**3 * float(sperling_f_vertical(fc)) / fc
    return float(total ** 0.1)


def sperling_label(wz: float) -> str:
    """Sperling's ride-quality wording for W_z."""
    for upper, label in SPERLING_SCALE:
        if wz <= upper:
            return label
    return SPERLING_SCALE[-1][1]


# ------------------------------------------------------------------------ limit curves
@dataclass(frozen=True)
class LimitVerdict:
    """Where a PSD exceeds a limit curve; ratios are PSD / limit (> 1 exceeds)."""

    curve: str
    passes: bool
    worst_ratio: float
    worst_frequency_hz: float
    exceedances: list[dict] = field(default_factory=list)  # {f_start_hz, f_end_hz, max_ratio, f_at_max_hz}
    checked_range_hz: tuple[float, float] = (0.0, 0.0)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["worst_excess_db"] = 10.0 * math.log10(self.worst_ratio) if self.worst_ratio > 0 else None
        return d


@dataclass(frozen=True)
class LimitCurve:
    """A user PSD limit curve: frequency [Hz] -> limit [g^2/Hz], interpolated log-log.

    Files: CSV with two columns ``frequency_hz, psd_limit_g2_per_hz`` (a header row and
    ``#`` comment lines allowed), or YAML ``{name:, source:, points: [[f, limit], ...]}``.
    """

    name: str
    frequency_hz: np.ndarray
    limit_g2_per_hz: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        f = np.asarray(self.frequency_hz, dtype=float)
        lim = np.asarray(self.limit_g2_per_hz, dtype=float)
        if f.ndim != 1 or f.shape != lim.shape or f.size < 2:
            raise ValueError(f"limit curve {self.name!r}: need >= 2 (frequency, limit) points")
        if np.any(f <= 0) or np.any(np.diff(f) <= 0):
            raise ValueError(f"limit curve {self.name!r}: frequencies must be > 0 and strictly increasing")
        if np.any(lim <= 0) or np.any(~np.isfinite(lim)):
            raise ValueError(f"limit curve {self.name!r}: limits must be finite and > 0 g^2/Hz")
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "limit_g2_per_hz", lim)

    @classmethod
    def load(cls, path: str | Path) -> "LimitCurve":
        """Load a CSV or YAML limit file (see class doc). Raises ValueError naming the file."""
        path = Path(path)
        text = path.read_text(encoding="utf-8")
        if path.suffix.lower() in (".yaml", ".yml"):
            raw = yaml.safe_load(text)
            if not isinstance(raw, dict) or "points" not in raw:
                raise ValueError(f"{path}: expected a mapping with 'points: [[f_hz, limit_g2_per_hz], ...]'")
            try:
                pts = np.array([[float(a), float(b)] for a, b in raw["points"]])
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path}: bad 'points' entry: {exc}") from None
            return cls(str(raw.get("name", path.stem)), pts[:, 0], pts[:, 1], str(raw.get("source", "")))
        rows = []
        for i, row in enumerate(csv.reader(line for line in text.splitlines()
                                           if line.strip() and not line.lstrip().startswith("#"))):
            try:
                rows.append((float(row[0]), float(row[1])))
            except (ValueError, IndexError):
                if i == 0:
                    continue  # header
                raise ValueError(f"{path}: row {row!r}: expected 'frequency_hz, psd_limit_g2_per_hz'") from None
        if not rows:
            raise ValueError(f"{path}: no (frequency, limit) rows")
        pts = np.array(rows)
        return cls(path.stem, pts[:, 0], pts[:, 1], str(path))

    def limit_at(self, f_hz: np.ndarray) -> np.ndarray:
        """Limit [g^2/Hz] at f, log-log interpolated; NaN outside the curve's range."""
        f = np.asarray(f_hz, dtype=float)
        out = 10.0 ** np.interp(np.log10(f), np.log10(self.frequency_hz), np.log10(self.limit_g2_per_hz))
        return np.where((f >= self.frequency_hz[0]) & (f <= self.frequency_hz[-1]), out, np.nan)

    def check(self, f_hz: np.ndarray, psd_g2_per_hz: np.ndarray) -> LimitVerdict:
        """Compare a PSD [g^2/Hz] with the curve inside the curve's frequency range."""
        f, g = _check_psd(f_hz, psd_g2_per_hz, f"LimitCurve({self.name}).check")
        lim = self.limit_at(f)
        inside = np.isfinite(lim)
        if not np.any(inside):
            raise ValueError(f"limit curve {self.name!r} ({self.frequency_hz[0]}-{self.frequency_hz[-1]} Hz) "
                             f"does not overlap the PSD's {f[0]}-{f[-1]} Hz")
        ratio = np.where(inside, g / np.where(inside, lim, 1.0), 0.0)
        k = int(np.argmax(ratio))
        exceed = ratio > 1.0
        runs, start = [], None
        for i, e in enumerate(exceed):
            if e and start is None:
                start = i
            if start is not None and (not e or i == len(exceed) - 1):
                end = i if e else i - 1
                seg = slice(start, end + 1)
                j = start + int(np.argmax(ratio[seg]))
                runs.append({"f_start_hz": float(f[start]), "f_end_hz": float(f[end]),
                             "max_ratio": float(ratio[j]), "f_at_max_hz": float(f[j])})
                start = None
        return LimitVerdict(self.name, not runs, float(ratio[k]), float(f[k]), runs,
                            (float(f[inside][0]), float(f[inside][-1])))


# --------------------------------------------------------------------------- summary
@dataclass(frozen=True)
class RideComfort:
    """Ride-comfort figures of one acceleration PSD."""

    a_rms: float                 # unweighted r.m.s. [m/s^2]
    a_w: float                   # ISO 2631-1 W_k-weighted r.m.s. [m/s^2]
    comfort: list[str]           # ISO 2631-1 Annex C reaction(s)
    sperling_wz: float           # Sperling W_z (vertical)
    sperling: str                # Sperling scale wording
    limit: LimitVerdict | None = None

    def as_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k != "limit"}
        d["limit"] = self.limit.as_dict() if self.limit is not None else None
        return d


def evaluate_ride_comfort(f_hz: np.ndarray, psd_m2s4_per_hz: np.ndarray,
                          limit: LimitCurve | None = None) -> RideComfort:
    """All ride-comfort figures of a vertical body-acceleration PSD [(m/s^2)^2/Hz]."""
    a_w = weighted_rms(f_hz, psd_m2s4_per_hz)
    wz = sperling_wz(f_hz, psd_m2s4_per_hz)
    verdict = limit.check(f_hz, np.asarray(psd_m2s4_per_hz) / G0**2) if limit is not None else None
    return RideComfort(unweighted_rms(f_hz, psd_m2s4_per_hz), a_w, comfort_band(a_w), wz,
                       sperling_label(wz), verdict)


EXAMPLE_LIMIT_FILE = "example_psd_limit.yaml"


def example_limit_curve_path() -> Path:
    """Path of the shipped EXAMPLE limit curve (ISO 2631-1 derived; not the UTACV curve)."""
    from importlib import resources
    return Path(str(resources.files("maglev_sim") / "config" / EXAMPLE_LIMIT_FILE))
