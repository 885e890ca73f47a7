"""Order tracking: resampling to the angle domain with the measured rotor angle, order
spectra and time-synchronous averaging (TSA).

Computed order tracking (FEATURES-REFERENCE.md section 3.4; MATLAB ``orderspectrum`` /
``tsa`` as the reference behaviour):

1. The measured rotor angle is unwrapped (``np.unwrap``), its sign set so that it increases
   over the window, and made non-decreasing (``np.maximum.accumulate``, which only matters at
   standstill or a reversal, both flagged by the transformers).
2. No aliasing is introduced: the angle grid is chosen at least as dense as the time samples at
   the window's lowest speed (``fine_samples_per_period``: samples_per_rev x 2^k, up to 64 x),
   so resampling only interpolates. The band limit is then applied in the order domain, where
   it is the same at every speed: the fine TSA's spectrum is truncated to the orders below
   samples_per_rev / 2 (``band_limit``), an ideal low-pass in orders. (A time-domain
   anti-alias filter at a fixed frequency would cut different orders at different speeds in a
   variable-speed window.)
3. Resampling: for each point of the uniform angle grid the fractional sample index is found
   by linear interpolation of the (smooth) angle, and the signal is evaluated there with the
   Keys cubic convolution kernel (a = -1/2; error O(h^3)).
4. Before averaging, the slow non-synchronous part of the load (gusts, the once-per-carrier-
   revolution line at 1/(i-1) relative orders, a ramp) is removed by subtracting a centred
   moving average over exactly one period in the angle domain (``synchronous_detrend``):
   this passes every integer order unchanged and removes DC and linear trends exactly, where a
   plain average would fold a trend into every order as a sawtooth. It costs one period: the
   TSA averages the M - 1 whole periods of the detrended signal.

Time-synchronous average over the sun's rotation relative to the carrier: one relative
revolution = 2 pi in (theta_s - theta_c) = (z_s + z_r)/z_r motor revolutions (= the sun-fault
period x N: in it every sun tooth meets every planet once). On that grid the sun-fault lines
of torque / speed / i_q are integer orders: j N (baseband, = j f_sp) and m z_s + k (around the
m-th mesh harmonic), while motor-synchronous lines of a non-degenerate set are not, so the
average keeps the former and attenuates the latter and the noise (~ 1/sqrt(M), M averages).
McFadden 1991 (J. Sound Vib. 144(1)) for planetary TSA; Ottewill & Orkisz 2013 (MSSP 38(2))
for TSA of motor electrical signals.
"""

from __future__ import annotations

import math
import numpy as np
import scipy.fft as sfft

from phm.features.spectra import amplitude_spectrum

__all__ = ["monotonic_angle", "synchronous_detrend", "AngleResampler", "time_synchronous_average", "order_spectrum",
           "segment_speeds", "fine_samples_per_period", "band_limit"]

#: Largest oversampling of the angle grid over the requested samples per revolution.
MAX_OVERSAMPLING = 64


def fine_samples_per_period(samples_per_period: int, periods_per_s_min: float, sample_rate_hz: float) -> int:
    """samples_per_period x 2^k, the smallest such that the angle grid is at least as dense as
    the time samples at the lowest speed (``periods_per_s_min`` periods per second), capped at
    MAX_OVERSAMPLING x."""
    mult = 1
    while samples_per_period * mult * periods_per_s_min < sample_rate_hz and mult < MAX_OVERSAMPLING:
        mult *= 2
    return samples_per_period * mult


def band_limit(x_period: np.ndarray, samples_per_period: int) -> np.ndarray:
    """One period sampled finely -> ``samples_per_period`` samples with the orders at and above
    samples_per_period / 2 removed (ideal low-pass in orders, by FFT truncation)."""
    n = x_period.size
    if n == samples_per_period:
        return x_period
    X = sfft.rfft(x_period)[: samples_per_period // 2 + 1].copy()
    X[samples_per_period // 2:] = 0.0
    return sfft.irfft(X, n=samples_per_period) * (samples_per_period / n)

def monotonic_angle(angle_rad: np.ndarray, wrapped: bool = True) -> tuple[np.ndarray, int]:
    """Unwrapped angle made increasing: returns (angle, direction) with direction = +1 if the
    shaft turned forwards over the window, -1 backwards (the angle is then negated), 0 if it
    did not move."""
    a = np.unwrap(angle_rad) if wrapped else np.asarray(angle_rad, dtype=float)
    d = a[-1] - a[0]
    direction = 0 if d == 0 else (1 if d > 0 else -1)
    if direction < 0:
        a = -a
    return np.maximum.accumulate(a), direction


def segment_speeds(angle_rad: np.ndarray, sample_rate_hz: float, n_segments: int = 16) -> np.ndarray:
    """Mean angular speed [rad/s] over ``n_segments`` equal parts of the window, from the
    angle's advance (robust to angle noise)."""
    n = angle_rad.size
    edges = np.linspace(0, n - 1, min(n_segments, max(1, n // 8)) + 1).round().astype(np.int64)
    da = np.diff(angle_rad[edges])
    dt = np.diff(edges) / sample_rate_hz
    return da / dt


class AngleResampler:
    """Evaluates signals of one window on a uniform grid of the shaft angle.

    ``angle`` is the non-decreasing shaft angle per sample [rad] (``monotonic_angle``),
    ``period_rad`` the angle of one averaging period and ``samples_per_period`` the grid
    density; the grid starts at ``angle[0]`` and holds the largest whole number of periods
    (``n_periods``) inside the window.
    """

    def __init__(self, angle: np.ndarray, period_rad: float, samples_per_period: int):
        angle = np.asarray(angle, dtype=float)
        self.samples_per_period = int(samples_per_period)
        self.period_rad = float(period_rad)
        span = angle[-1] - angle[0]
        self.n_periods = int(math.floor(span / period_rad * (1 + 1e-12))) if span > 0 else 0
        m = self.n_periods * self.samples_per_period
        if m == 0:
            self._i = np.zeros(0, dtype=np.int64)
            self._w = (np.zeros(0),) * 4
            return
        grid = angle[0] + np.arange(m) * (period_rad / self.samples_per_period)
        u = np.interp(grid, angle, np.arange(angle.size, dtype=float))
        i = np.floor(u).astype(np.int64)
        t = u - i
        t2 = t * t
        t3 = t2 * t
        # Keys (a = -1/2) weights of samples i-1, i, i+1, i+2; indices into the edge-padded
        # signal (2 samples each side) are i+1 .. i+4
        self._i = i + 1
        self._w = (0.5 * (-t3 + 2 * t2 - t), 0.5 * (3 * t3 - 5 * t2 + 2), 0.5 * (-3 * t3 + 4 * t2 + t), 0.5 * (t3 - t2))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The signal on the angle grid (length n_periods x samples_per_period)."""
        x = np.asarray(x, dtype=float)
        if self._i.size == 0:
            return np.zeros(0)
        xp = np.concatenate(([x[0], x[0]], x, [x[-1], x[-1]]))
        i = self._i
        w0, w1, w2, w3 = self._w
        return xp[i] * w0 + xp[i + 1] * w1 + xp[i + 2] * w2 + xp[i + 3] * w3


def synchronous_detrend(x_angle: np.ndarray, samples_per_period: int) -> np.ndarray:
    """x - centred moving average over exactly one period (trapezoidal weights over
    samples_per_period + 1 points, so the centre falls on a sample), for the samples where the
    average is defined: returns x[s/2 : L - s/2] minus the average (length L - s). Integer
    orders pass unchanged; DC and linear trends are removed exactly."""
    s = int(samples_per_period)
    x = np.asarray(x_angle, dtype=float)
    if x.size <= s:
        return np.zeros(0)
    x = x - x.mean()
    c = np.concatenate(([0.0], np.cumsum(x)))
    n_out = x.size - s
    ma = (c[s + 1: s + 1 + n_out] - c[:n_out] - 0.5 * (x[:n_out] + x[s: s + n_out])) * (1.0 / s)
    return x[s // 2: s // 2 + n_out] - ma


def time_synchronous_average(x_angle: np.ndarray, samples_per_period: int) -> tuple[np.ndarray, int]:
    """TSA of an angle-domain signal: mean of its whole periods. Returns (tsa, n_averages)."""
    m = x_angle.size // samples_per_period
    if m == 0:
        return np.full(samples_per_period, np.nan), 0
    return x_angle[: m * samples_per_period].reshape(m, samples_per_period).mean(axis=0), m


def order_spectrum(x: np.ndarray, angle_rad: np.ndarray, sample_rate_hz: float, max_order: float | None = None,
                   rev_rad: float = 2 * math.pi, wrapped: bool = True):
    """Order spectrum of a whole record (MATLAB ``orderspectrum`` analogue, Hann instead of a
    flat-top window): resampled onto an angle grid at least as dense as the time samples at the
    lowest speed (no aliasing introduced), Hann window over the whole revolutions of ``rev_rad``,
    amplitude-corrected (a line of amplitude A on an order bin reads A). Returns (orders,
    amplitude, n_revolutions), orders up to ``max_order`` (default: all below the grid's
    Nyquist order); resolution 1 / n_revolutions orders."""
    ang, _ = monotonic_angle(angle_rad, wrapped)
    sp = segment_speeds(ang, sample_rate_hz)
    w_min = float(np.min(sp)) if sp.size else 0.0
    if not w_min > 0:
        raise ValueError("order_spectrum: the shaft stands still or reverses in the record")
    spr = fine_samples_per_period(64, w_min / rev_rad, sample_rate_hz)
    rs = AngleResampler(ang, rev_rad, spr)
    if rs.n_periods == 0:
        raise ValueError("order_spectrum: the record holds less than one revolution")
    orders, amp = amplitude_spectrum(rs(x), spr)
    if max_order is not None:
        keep = orders <= max_order
        orders, amp = orders[keep], amp[keep]
    return orders, amp, rs.n_periods
