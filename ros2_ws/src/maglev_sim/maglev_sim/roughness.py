"""Guideway roughness of Eq. 44 and the body-acceleration PSD of Eq. 45.

PSD conventions (all one-sided, i.e. the variance is the integral over f >= 0 or w >= 0):

    S(w)   = A v / w^2          guideway displacement, temporal, per rad/s  [m^2 s/rad]
    S_f(f) = 2 pi S(2 pi f)     the same per Hz = A v / (2 pi f^2)           [m^2/Hz]

Where Eq. 44 comes from: a spatial roughness PSD A / Omega^2 [m^2/(rad/m)] at wavenumber
Omega [rad/m]. At speed v the wavenumber maps to w = v Omega, and equal variance in
corresponding bands, S(w) dw = S_sp(Omega) dOmega with dOmega = dw / v, gives
S(w) = A / (w/v)^2 / v = A v / w^2.

Body acceleration: Y_s = G_s Y_i, so the acceleration transfer is (jw)^2 G_s and its PSD
per rad/s is |w^2 G_s|^2 A v / w^2 = A v |jw G_s(jw)|^2; per Hz multiply by 2 pi:

    Phi(f) = 2 pi A v |jw G_s(jw)|^2         [(m/s^2)^2/Hz],   w = 2 pi f
    Phi_g(f) = Phi(f) / g0^2                   [g^2/Hz]

(Eq. 45 of the study divides by g, not g^2; for a PSD in g^2/Hz it must be g^2, see
docs/study-notes.md.) g0 = 9.80665 m/s^2 is the standard acceleration of gravity
(3rd CGPM 1901; ISO 80000-3:2019, item 3-9.1 note).

``roughness_profile`` draws a reproducible random guideway profile with that PSD over a
band [f_min, f_max]: S(w) diverges as 1/w^2 at w -> 0 (the integral of A v / w^2 from 0
is infinite: a random walk has no finite variance), so the displacement needs a low
cutoff; its variance is then A v / (2 pi) (1/f_min - 1/f_max).
"""
from __future__ import annotations

import functools
import math

from typing import TYPE_CHECKING
import numpy as np
import scipy.fft

if TYPE_CHECKING:  # python-control is imported where it is used: it costs seconds at start-up
    import control

from .parameters import ParameterError, RoughnessParameters

from .constants import STANDARD_GRAVITY as G0  # [m/s^2]

_UNIT = RoughnessParameters(amplitude=1.0, speed=1.0)   # A v = 1 m^2/s: the profile's shape

DEFAULT_F_MIN_HZ = 0.1   # 1 km wavelength at 100 m/s: below the body mode (0.8 Hz) by 8x
DEFAULT_F_MAX_HZ = 50.0  # above the primary modes (7-17 Hz); W_k is < 0.25 there


def roughness_psd(omega_rad_s: np.ndarray | float, roughness: RoughnessParameters) -> np.ndarray:
    """S(w) = A v / w^2 of Eq. 44, one-sided per rad/s [m^2 s/rad]; w > 0 [rad/s]."""
    w = np.asarray(omega_rad_s, dtype=float)
    if np.any(w <= 0.0):
        raise ValueError("roughness_psd: omega must be > 0 rad/s (S diverges at 0)")
    return roughness.amplitude * roughness.speed / w**2


def roughness_psd_hz(f_hz: np.ndarray | float, roughness: RoughnessParameters) -> np.ndarray:
    """S_f(f) = A v / (2 pi f^2), one-sided per Hz [m^2/Hz]; f > 0 [Hz]."""
    f = np.asarray(f_hz, dtype=float)
    return 2.0 * math.pi * roughness_psd(2.0 * math.pi * f, roughness)


def frequency_response(sys: control.LTI, f_hz: np.ndarray, output: int | str = 0,
                       input: int | str = 0) -> np.ndarray:
    """Complex frequency response of one output/input pair of ``sys`` at f [Hz]."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    resp = sys(1j * 2.0 * math.pi * f)
    resp = np.asarray(resp)
    if resp.ndim == 1:
        return resp
    if isinstance(output, str):
        output = sys.output_labels.index(output)
    if isinstance(input, str):
        input = sys.input_labels.index(input)
    return resp[output, input, :]


def acceleration_psd(displacement_tf: control.LTI, f_hz: np.ndarray,
                     roughness: RoughnessParameters, output: int | str = 0) -> np.ndarray:
    """Acceleration PSD [(m/s^2)^2/Hz] of a displacement Y = G Y_i under roughness (Eq. 45).

    Args:
        displacement_tf: LTI from y_i [m] to a displacement [m] (e.g. G_s); for a MIMO
            system ``output`` picks the row (input 0 = y_i).
        f_hz: frequencies > 0 [Hz].
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    g = frequency_response(displacement_tf, f, output=output, input=0)
    w = 2.0 * math.pi * f
    return 2.0 * math.pi * roughness.amplitude * roughness.speed * np.abs(1j * w * g) ** 2


def roughness_profile(duration_s: float, dt_s: float, roughness: RoughnessParameters,
                      seed: int, f_min_hz: float = DEFAULT_F_MIN_HZ,
                      f_max_hz: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded random guideway profile y_i(t) whose one-sided PSD is S_f over [f_min, f_max].

    Spectral representation (random-phase multisine, Shinozuka & Deodatis 1991, Appl.
    Mech. Rev. 44(4) 191-204): y_i(t) = sum_k sqrt(2 S_f(f_k) df) cos(2 pi f_k t + phi_k)
    on the FFT grid f_k = k df, df = 1/duration, phases phi_k uniform in [0, 2 pi) from
    ``numpy.random.default_rng(seed)``, evaluated exactly with one inverse FFT. The record
    is periodic with the duration; each bin carries exactly S_f(f_k) df of variance.

    Args:
        duration_s: record length T [s] (> 0); the number of samples is round(T/dt).
        dt_s: sample period [s] (> 0); f_max must be below the Nyquist frequency 1/(2 dt).
        roughness: A [m], v [m/s].
        seed: seed of the phase generator (same seed, same profile).
        f_min_hz, f_max_hz: band limits [Hz], 0 < f_min < f_max (see module doc);
            f_max defaults to min(50 Hz, 0.4/dt), below the Nyquist frequency 0.5/dt.
    Returns:
        t [s], y_i [m], dy_i/dt [m/s] (the exact derivative of the multisine).
    Raises:
        ParameterError: naming the offending argument.
    """
    if f_max_hz is None and isinstance(dt_s, (int, float)) and dt_s > 0:
        f_max_hz = min(DEFAULT_F_MAX_HZ, 0.4 / dt_s)
    for name, value in (("duration_s", duration_s), ("dt_s", dt_s), ("f_min_hz", f_min_hz),
                        ("f_max_hz", f_max_hz)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            raise ParameterError(f"roughness_profile: {name} = {value!r}: expected a finite value > 0")
    if f_min_hz >= f_max_hz:
        raise ParameterError(f"roughness_profile: f_min_hz = {f_min_hz} must be < f_max_hz = {f_max_hz}")
    if f_max_hz >= 0.5 / dt_s:
        raise ParameterError(
            f"roughness_profile: f_max_hz = {f_max_hz} must be below the Nyquist frequency {0.5 / dt_s} Hz")
    n = int(round(duration_s / dt_s))
    if n < 4:
        raise ParameterError(f"roughness_profile: duration_s/dt_s = {n} samples, need >= 4")
    df = 1.0 / (n * dt_s)
    if f_min_hz < df:
        raise ParameterError(
            f"roughness_profile: f_min_hz = {f_min_hz} is below the resolution 1/duration = {df} Hz")
    y1, dy1 = _unit_profile(n, float(dt_s), int(seed), float(f_min_hz), float(f_max_hz))
    scale = math.sqrt(roughness.amplitude * roughness.speed)   # S_f is A v times the unit spectrum
    t = np.arange(n) * dt_s
    return t, scale * y1, scale * dy1


@functools.lru_cache(maxsize=4)
def _unit_profile(n: int, dt_s: float, seed: int, f_min_hz: float, f_max_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(y, dy/dt) of the multisine for A v = 1 m^2/s (read-only; cached: the points of a sweep
    that differ in speed, amplitude or anything but the record share its two inverse FFTs)."""
    df = 1.0 / (n * dt_s)
    k = np.arange(n // 2 + 1)
    f = k * df
    in_band = (f >= f_min_hz) & (f <= f_max_hz)
    amp = np.zeros_like(f)
    amp[in_band] = np.sqrt(2.0 * roughness_psd_hz(f[in_band], _UNIT) * df)
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 2.0 * math.pi, size=f.size)
    # irfft(X)[m] = (1/n) sum X_k e^{j 2 pi k m / n} (+ conj): X_k = n/2 * a_k e^{j phi_k}
    spec = 0.5 * n * amp * np.exp(1j * phase)
    # scipy.fft: the same pocketfft, about 2x faster than numpy.fft for lengths with large prime factors
    y = scipy.fft.irfft(spec, n=n)
    dy = scipy.fft.irfft(spec * (1j * 2.0 * math.pi * f), n=n)
    y.flags.writeable = dy.flags.writeable = False
    return y, dy


def profile_variance(roughness: RoughnessParameters, f_min_hz: float, f_max_hz: float) -> float:
    """Variance [m^2] of y_i in the band: integral of A v / (2 pi f^2) from f_min to f_max."""
    return roughness.amplitude * roughness.speed / (2.0 * math.pi) * (1.0 / f_min_hz - 1.0 / f_max_hz)
