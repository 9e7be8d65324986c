"""Spectral estimates: Welch PSD with a chi-square confidence band, H1 frequency response.

All PSDs are one-sided (the variance is the integral over f >= 0) and per Hz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal, stats


@dataclass(frozen=True)
class Psd:
    """Welch estimate: ``psd`` in (unit of x)^2/Hz at ``f_hz``; [lower, upper] the band."""

    f_hz: np.ndarray
    psd: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    fs_hz: float
    nperseg: int
    n_segments: int
    dof: float            # equivalent degrees of freedom of each estimate
    confidence: float     # e.g. 0.95

    def scaled(self, factor: float) -> "Psd":
        """The same estimate with the PSD multiplied by ``factor`` (unit change)."""
        return Psd(self.f_hz, self.psd * factor, self.lower * factor, self.upper * factor,
                   self.fs_hz, self.nperseg, self.n_segments, self.dof, self.confidence)


@dataclass(frozen=True)
class FrequencyResponseEstimate:
    """H1 = P_xy / P_xx with the magnitude-squared coherence, at ``f_hz``."""

    f_hz: np.ndarray
    h: np.ndarray
    coherence: np.ndarray
    nperseg: int
    n_segments: int
    pxx: np.ndarray       # input PSD [(unit of x)^2/Hz]


#: the lowest frequency a PSD resolves when the record allows it [Hz]: half the body mode of
#: the project's vehicles (TR06 0.80 Hz, Table 1's 8-magnet car 1.0 Hz), so the body mode
#: has a bin below it
LOWEST_HZ = 0.4
#: the fewest half-overlapping segments accepted to resolve LOWEST_HZ (about 7.7 degrees of freedom)
FEWEST_SEGMENTS = 4


def _pow2_at_least(x: float) -> int:
    return 2 ** math.ceil(math.log2(max(x, 16)))


def default_nperseg(n: int, fs_hz: float, resolution_hz: float = 0.1, min_segments: int = 8,
                    lowest_hz: float = LOWEST_HZ, fewest_segments: int = FEWEST_SEGMENTS) -> int:
    """Power-of-two segment length: resolution ``resolution_hz`` if the record allows at
    least ``min_segments`` half-overlapping segments, otherwise shorter (>= 16); but when
    that puts the lowest bin fs / nperseg above ``lowest_hz`` and the record holds
    ``fewest_segments`` segments long enough for it, those (fewer, longer) segments: a
    10.24 s record at 1 kHz shows 0.244 Hz (4 segments of 4096) instead of 0.98 Hz."""
    want = _pow2_at_least(fs_hz / resolution_hz)
    cap = 2 ** math.floor(math.log2(max(2 * n / (min_segments + 1), 16)))
    nperseg = int(max(16, min(want, cap, n)))
    if fs_hz / nperseg > lowest_hz:
        need = _pow2_at_least(fs_hz / lowest_hz)
        if need <= min(want, n) and record_for(need, fewest_segments) <= n:
            nperseg = need
    return nperseg


def record_for(nperseg: int, segments: int) -> int:
    """Samples that hold ``segments`` half-overlapping segments of ``nperseg``."""
    return nperseg + (segments - 1) * (nperseg - nperseg // 2)


def nperseg_to_resolve(fs_hz: float, lowest_hz: float = LOWEST_HZ) -> int:
    """The segment length ``default_nperseg`` takes to put the lowest bin at or below ``lowest_hz``."""
    return _pow2_at_least(fs_hz / lowest_hz)


def samples_to_resolve(fs_hz: float, lowest_hz: float = LOWEST_HZ, fewest_segments: int = FEWEST_SEGMENTS) -> int:
    """The shortest record for which ``default_nperseg`` puts the lowest bin at or below ``lowest_hz``."""
    return record_for(nperseg_to_resolve(fs_hz, lowest_hz), fewest_segments)


def welch_dof(window: np.ndarray, step: int, n_segments: int) -> float:
    """Equivalent degrees of freedom of a Welch average of overlapping windowed segments
    (Welch 1967; Percival & Walden 1993, Eq. 292b): nu = 2 K / (1 + 2 sum_j (1 - j/K) rho_j^2),
    rho_j the window's normalised overlap correlation at lag j*step."""
    w2 = float(np.sum(window**2))
    k = n_segments
    total = 0.0
    for j in range(1, k):
        lag = j * step
        if lag >= len(window):
            break
        rho = float(np.sum(window[: len(window) - lag] * window[lag:])) / w2
        total += (1.0 - j / k) * rho**2
    return 2.0 * k / (1.0 + 2.0 * total)


def welch_psd(x: np.ndarray, fs_hz: float, nperseg: int | None = None, confidence: float = 0.95,
              window: str = "hann") -> Psd:
    """One-sided Welch PSD of ``x`` sampled at ``fs_hz`` (50 % overlap, linear detrend).

    Raises:
        ValueError: fewer than 16 finite samples, or NaN/Inf in ``x``.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or len(x) < 16:
        raise ValueError(f"welch_psd: need a 1-D record of >= 16 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("welch_psd: the record contains NaN/Inf")
    nperseg = nperseg or default_nperseg(len(x), fs_hz)
    noverlap = nperseg // 2
    f, p = signal.welch(x, fs=fs_hz, window=window, nperseg=nperseg, noverlap=noverlap,
                        detrend="linear", scaling="density")
    step = nperseg - noverlap
    n_seg = 1 + (len(x) - nperseg) // step
    dof = welch_dof(signal.get_window(window, nperseg), step, n_seg)
    alpha = 1.0 - confidence
    lower = dof * p / stats.chi2.ppf(1.0 - alpha / 2.0, dof)
    upper = dof * p / stats.chi2.ppf(alpha / 2.0, dof)
    return Psd(f, p, lower, upper, float(fs_hz), int(nperseg), int(n_seg), float(dof), confidence)


def h1_estimate(x: np.ndarray, y: np.ndarray, fs_hz: float, nperseg: int | None = None,
                window: str = "hann") -> FrequencyResponseEstimate:
    """H1 estimate Y/X = P_xy / P_xx and coherence |P_xy|^2 / (P_xx P_yy) from records x, y."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or len(x) < 16:
        raise ValueError(f"h1_estimate: x and y must be 1-D of equal length >= 16, got {x.shape}, {y.shape}")
    nperseg = nperseg or default_nperseg(len(x), fs_hz)
    noverlap = nperseg // 2
    kw = dict(fs=fs_hz, window=window, nperseg=nperseg, noverlap=noverlap, detrend="linear")
    f, pxx = signal.welch(x, **kw)
    _, pxy = signal.csd(x, y, **kw)   # scipy: conj(X) Y, so H1 = P_xy / P_xx
    _, coh = signal.coherence(x, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(pxx > 0, pxy / pxx, np.nan + 0j)
    n_seg = 1 + (len(x) - nperseg) // (nperseg - noverlap)
    return FrequencyResponseEstimate(f, h, coh, int(nperseg), int(n_seg), pxx)
