"""Measurement noise: white Gaussian noise at a given SNR added to a sampled signal (4.6)."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import (Block, Kernels, Port, as_gain_vector, as_sample_period, require_positive,
                   require_sample_period)


# ------------------------------------------------------------------ kernels (see blocks.base)
class NoiseParams(NamedTuple):
    """The standard deviation of each channel."""
    sigma: Any


class NoiseWork(NamedTuple):
    """The generator and the noise sample n_k held for the next hit."""
    rng: Any
    nk: Any


def measurement_noise_output(t, x, u, y, p, w):
    """y_k = x(t_k) + n_k (w: ``NoiseWork``)."""
    np.add(u[0], w.nk, y[0])


def measurement_noise_update(t, x, u, p, w):
    """Draw the next sample n_{k+1} = sigma * N(0, 1) per channel (p: ``NoiseParams``), one
    ``standard_normal()`` per channel in order (the numbers of ``standard_normal(n)``)."""
    rng, nk = w.rng, w.nk
    sigma = p.sigma
    for i in range(nk.size):
        nk[i] = rng.standard_normal() * sigma[i]


class MeasurementNoise(Block):
    """Sampled noisy measurement  y_k = x(t_k) + n_k,  n_k ~ N(0, P_s 10^(-SNR/10)) per channel.

    Equations
    ---------
    Section 4.6: "white Gaussian noise with SNR 60 dB is added to the position measurements"
    (Table 4-1's caption says 50 dB): SNR = 10 log10(P_signal / P_noise).

    Ports
    -----
    x : (n,) the noise-free signal (rad).  y : (n,) the noisy sample (rad), direct feedthrough,
    held between samples.

    States
    ------
    None (held: the next noise sample).

    Parameters
    ----------
    n : int >= 1 (2).
    snr_db : dB, the signal-to-noise ratio (scalar or per channel); ``inf`` gives no noise.
    signal_power : rad^2, scalar or (n,), positive: P_signal, the mean-square value of the
    noise-free signal. Default 0.125 = 0.5^2/2, the power of 4.6's x_d = 0.5 [sin 2t, cos 2t].
    sample_period : s, positive, or omitted to inherit ``simulation.step``.

    Choices
    -------
    * Signal power: the SNR is defined against a given ``signal_power`` per channel (the power
      of the nominal trajectory, known before the run), not measured from the run (that would be
      non-causal, as MATLAB's ``awgn(x, snr, 'measured')`` is). Noise std per channel is
      sqrt(signal_power) 10^(-snr_db/20): 60 dB -> 3.54e-4 rad, 50 dB -> 1.12e-3 rad.
    * Noise is drawn from the block's own stream of the diagram seed (``standard_normal()``
      once per channel and sample, the first sample in ``start()``), so a seed repeats a run
      bit for bit, in either backend (compiled code draws from the same generator).
    """

    in_ports = {"x": Port("n", "rad")}
    out_ports = {"y": Port("n", "rad")}
    states = {}
    feedthrough = {"y": ("x",)}
    inherit_sample_period = True
    kernels = Kernels(output=measurement_noise_output, update=measurement_noise_update)
    infinite_params = ("snr_db",)

    def __init__(self, *, n: int = 2, snr_db=60.0, signal_power=0.125,
                 sample_period: float | None = None):
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise self.param_error("n", f"must be a positive integer, got {n!r}")
        self.n = int(n)
        snr = as_gain_vector(self, "snr_db", snr_db, self.n) if not np.all(
            np.isinf(np.asarray(snr_db, dtype=float))) else np.full(self.n, np.inf)
        if np.any(np.isnan(snr)):
            raise self.param_error("snr_db", "must be a number of dB (or inf for no noise)")
        self.snr_db = snr
        self.signal_power = as_gain_vector(self, "signal_power", signal_power, self.n)
        require_positive(self, "signal_power", self.signal_power)
        self.sigma = np.sqrt(self.signal_power) * 10.0 ** (-self.snr_db / 20.0)
        self.sample_period = as_sample_period(self, sample_period)
        self.inherit_sample_period = self.sample_period is None
        self._w = np.zeros(self.n)        # the noise sample for the next hit
        self.kernel_params = NoiseParams(self.sigma)

    def start(self, t0, rng):
        require_sample_period(self)
        self._rng = rng
        self.kernel_work = NoiseWork(rng, self._w)
        measurement_noise_update(t0, (), (), self.kernel_params, self.kernel_work)
        return None

    def held_state(self):
        """No memory: the noise sample is an exogenous input, not a state of the loop."""
        return ()
