"""Spectra and line/band measurements (time domain).

Conventions (stated once, used by every spectral feature):

- **Window**: Hann (``scipy.signal.get_window('hann', n, fftbins=True)``) over the whole analysis
  window of n samples, after removing the mean. Frequency resolution (bin spacing)
  df = fs / n = 1 / window length; equivalent noise bandwidth 1.5 df; main lobe +/- 2 df.
- **Power per bin** (one-sided): P_k = 2 |X_k|^2 / (n sum w^2) (DC and Nyquist bins not
  doubled), so that sum_k P_k = variance of x (Parseval) and a sinusoid of amplitude A
  contributes A^2 / 2 in total over its main lobe, wherever it falls between bins.
- **Band power** around f0: sum of P_k over the bins with |f_k - f0| <= half width.
  **Line amplitude** = sqrt(2 * band power): the amplitude of a sinusoid that lies in the
  band (exact for a lone line, independent of scalloping and of a speed smear narrower than
  the band; noise in the band adds in power). This is the "BandPower" of MATLAB's
  ``faultBandMetrics`` expressed as an amplitude.
- :func:`welch_psd` (averaged Hann periodograms, PSD in unit^2/Hz) is provided for plots and
  broadband features; the line features use the single-window spectrum above for its
  resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft
from scipy.signal import get_window, welch

__all__ = ["PowerSpectrum", "power_spectrum", "amplitude_spectrum", "welch_psd", "HANN_ENBW_BINS"]

#: Equivalent noise bandwidth of the Hann window, in bins.
HANN_ENBW_BINS = 1.5

_WINDOWS: dict[int, tuple[np.ndarray, float]] = {}


def hann_window(n: int) -> tuple[np.ndarray, float]:
    """Periodic Hann window of n points and sum(w^2), memoised for a few recent lengths."""
    w = _WINDOWS.get(n)
    if w is None:
        win = get_window("hann", n, fftbins=True)
        w = (win, float(np.sum(win * win)))
        if len(_WINDOWS) >= 8:
            _WINDOWS.pop(next(iter(_WINDOWS)))
        _WINDOWS[n] = w
    return w


@dataclass(frozen=True)
class PowerSpectrum:
    """One-sided Hann power spectrum of one analysis window (see module docstring)."""

    power: np.ndarray
    """P_k [unit^2] per bin, summing to the variance of the window."""
    df_hz: float
    """Bin spacing = resolution = fs / n [Hz]."""
    _cum: np.ndarray

    @property
    def freqs_hz(self) -> np.ndarray:
        return np.arange(self.power.size) * self.df_hz

    def band_power(self, f0_hz, half_width_hz) -> np.ndarray:
        """Sum of P_k with |f_k - f0| <= half width, vectorised over f0 (and half width).
        NaN where the band is not inside (0, Nyquist]."""
        f0 = np.atleast_1d(np.asarray(f0_hz, dtype=float))
        hw = np.broadcast_to(np.asarray(half_width_hz, dtype=float), f0.shape)
        nb = self.power.size
        lo = np.ceil((f0 - hw) / self.df_hz - 1e-9)
        hi = np.floor((f0 + hw) / self.df_hz + 1e-9)
        ok = np.isfinite(f0) & np.isfinite(hw) & (lo >= 1) & (hi <= nb - 1) & (hi >= lo)
        lo_i = np.where(ok, lo, 1).astype(np.int64)
        hi_i = np.where(ok, hi, 1).astype(np.int64)
        out = self._cum[hi_i + 1] - self._cum[lo_i]
        return np.where(ok, np.maximum(out, 0.0), np.nan)

    def line_amplitude(self, f0_hz, half_width_hz) -> np.ndarray:
        """sqrt(2 * band power): amplitude of a sinusoid within the band [unit]."""
        return np.sqrt(2.0 * self.band_power(f0_hz, half_width_hz))


def power_spectrum(x: np.ndarray, sample_rate_hz: float) -> PowerSpectrum:
    """Hann-windowed, mean-removed, one-sided power spectrum of ``x`` (module docstring)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 8:
        raise ValueError(f"power_spectrum: need at least 8 samples, got {n}")
    w, s2 = hann_window(n)
    X = sfft.rfft((x - x.mean()) * w)
    p = (X.real * X.real + X.imag * X.imag) * (2.0 / (n * s2))
    p[0] *= 0.5
    if n % 2 == 0:
        p[-1] *= 0.5
    cum = np.concatenate(([0.0], np.cumsum(p)))
    return PowerSpectrum(p, sample_rate_hz / n, cum)


def amplitude_spectrum(x: np.ndarray, sample_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Hann-windowed amplitude spectrum, amplitude-corrected (2 |X_k| / sum w): a sinusoid of
    amplitude A on a bin reads A. Returns (freqs_hz, amplitude); resolution fs / n."""
    x = np.asarray(x, dtype=float)
    n = x.size
    w, _ = hann_window(n)
    X = sfft.rfft((x - x.mean()) * w)
    a = np.abs(X) * (2.0 / np.sum(w))
    a[0] *= 0.5
    return sfft.rfftfreq(n, 1.0 / sample_rate_hz), a


def welch_psd(x: np.ndarray, sample_rate_hz: float, segment_s: float = 1.0, overlap: float = 0.5):
    """Welch PSD with Hann segments of ``segment_s`` and fractional ``overlap``.

    Returns (freqs_hz, psd [unit^2/Hz], resolution_hz) with resolution = bin spacing
    = 1 / segment_s (ENBW 1.5 x that)."""
    nper = int(round(segment_s * sample_rate_hz))
    nper = max(8, min(nper, np.asarray(x).size))
    f, p = welch(np.asarray(x, dtype=float), fs=sample_rate_hz, window="hann", nperseg=nper,
                 noverlap=int(round(overlap * nper)), detrend="constant", scaling="density")
    return f, p, sample_rate_hz / nper
