r"""Counting wrinkles ring by ring: ``m(rho)`` from a field such as the minimum principal stress.

The paper (section 4) maps the ABAQUS minimum principal stress (MPS) onto a polar grid with
MATLAB's ``griddata(..., 'nearest')``, cuts the shell into rings and counts the troughs of the
azimuthal signal on each.  This module does the same on any field:

1. a *sampler* ``f(x, y) -> values`` -- a callable (e.g. finite-element point evaluation), or
   scattered nodal values ``(points, values)`` sampled at the nearest node
   (:func:`nearest_node_sampler`, a :class:`scipy.spatial.cKDTree`, as ``griddata 'nearest'``);
2. :func:`sample_rings` evaluates it on ``n_theta`` equally spaced angles per ring, giving a
   ``(n_rings, n_theta)`` array, one periodic signal per row;
3. :func:`count_troughs` counts troughs with hysteresis (the main count);
   :func:`fft_wave_number` and :func:`count_prominent_troughs` are independent cross-checks;
4. :func:`count_wrinkles` does all of it and flags which rings are wrinkled.

Levels of a ring
----------------
All thresholds are relative to the ring's own robust levels, from the percentiles
``P_lo, P_hi`` (default 2 % and 98 %) of its samples: mid-level ``c = (P_hi + P_lo) / 2`` and
half-amplitude ``h = (P_hi - P_lo) / 2``.  Percentiles, unlike the extremes, ignore isolated
spikes.

Trough criterion (:func:`count_troughs`)
----------------------------------------
Each ring is first smoothed by a periodic Gaussian one tenth of its own dominant wavelength
wide (:func:`smooth_rings`; the dominant mode loses 18 % of its amplitude, sample noise is
averaged over ~0.35 n_theta / m samples).  A sample is then *low* if it is below ``c - lower h``
and *high* if above ``c + upper h``.  Walking once around the ring from its maximum, a trough is
counted at each entry into the low band after the signal was last high.  The gap between the
bands, ``(lower + upper) h`` (default ``0.6 h``), is the hysteresis: noise and round-off must
swing across it to make an extra trough.

Contract (``tests/test_wrinkles.py``): on ``cos(m theta)`` the count is exact up to Gaussian
noise of 30 % of the amplitude and within ±1 at 50 %, and exact for an amplitude modulated 3:1
around the ring; the FFT mode and the prominence count cross-check it.  Nearest-node sampling of
a mesh's nodes needs ~3 nodes per wavelength on the ring (below, the FFT mode exposes spurious
troughs through ``m_err``; below 2 the pattern aliases): mesh for ``m_max`` with >= 4 nodes per
wavelength on the outermost wrinkled ring.  The measurements are in docs/history/fem-and-post.md.

Wrinkled rings (:func:`count_wrinkles`)
---------------------------------------
A ring is wrinkled when all of

* its field is compressive somewhere: ``P_lo < 0``;
* its variation is significant against its mean level: ``h >= min_contrast |mean|``
  (default 0.1, so that a uniformly compressed, unbuckled ring is not wrinkled);
* its variation is above round-off: ``h >= amplitude_floor S``, ``S`` the largest
  ``max(|P_lo|, |P_hi|)`` over all rings (default ``1e-3``);
* it has at least ``min_wave_number`` troughs (default 3; one or two troughs are a tilt or
  an ovalisation, not wrinkles).

Non-wrinkled rings report ``m = m_fft = m_prominence = m_err = 0``.
"""

import csv
from dataclasses import dataclass, fields

import numpy as np
from scipy.signal import find_peaks
from scipy.spatial import cKDTree

__all__ = [
    "nearest_node_sampler",
    "as_sampler",
    "ring_angles",
    "sample_rings",
    "ring_levels",
    "smooth_rings",
    "count_troughs",
    "fft_wave_number",
    "count_prominent_troughs",
    "WrinkleCount",
    "count_wrinkles",
]


# --- sampling ------------------------------------------------------------------------------

def nearest_node_sampler(points, values):
    """Sampler returning the value at the nearest node (``griddata(..., 'nearest')``).

    Parameters
    ----------
    points : array_like
        Node coordinates, units of ``l_p``: shape ``(2, n)`` (as ``skfem.Mesh.p``) or ``(n, 2)``.
    values : array_like
        Nodal values, shape ``(n,)``.

    Returns
    -------
    callable
        ``f(x, y) -> ndarray`` with ``x, y`` of any common shape; result of that shape.
    """
    points = np.asarray(points, dtype=float)
    values = np.asarray(values, dtype=float)
    if points.ndim != 2 or 2 not in points.shape:
        raise ValueError(f"points must have shape (2, n) or (n, 2), got {points.shape}.")
    if points.shape[0] == 2:
        points = points.T
    if values.shape != (points.shape[0],):
        raise ValueError(f"values must have shape ({points.shape[0]},), one per point, "
                         f"got {values.shape}.")
    tree = cKDTree(points)

    def sampler(x, y):
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        _, index = tree.query(np.column_stack([x.ravel(), y.ravel()]))
        return values[index].reshape(x.shape)

    return sampler


def as_sampler(field):
    """Return ``field`` if callable, else a :func:`nearest_node_sampler` of ``(points, values)``.

    Parameters
    ----------
    field : callable or tuple
        ``f(x, y) -> values`` or ``(points, values)``.

    Returns
    -------
    callable
    """
    if callable(field):
        return field
    if isinstance(field, (tuple, list)) and len(field) == 2:
        return nearest_node_sampler(*field)
    raise ValueError("field must be a callable f(x, y) -> values or a tuple (points, values), "
                     f"got {type(field).__name__}.")


def ring_angles(n_theta, theta0=0.0):
    """Equally spaced angles ``theta0 + 2 pi j / n_theta``, ``j = 0 .. n_theta - 1``.

    Parameters
    ----------
    n_theta : int
        Samples per ring, ``>= 8``.
    theta0 : float
        Angle of the first sample, radians.

    Returns
    -------
    ndarray
        Shape ``(n_theta,)``.
    """
    if int(n_theta) != n_theta or n_theta < 8:
        raise ValueError(f"n_theta must be an integer >= 8, got {n_theta!r}; use at least "
                         "~8 samples per expected wavelength (n_theta >= 8 m_max).")
    return theta0 + 2.0 * np.pi * np.arange(int(n_theta)) / int(n_theta)


def sample_rings(sampler, radii, n_theta, theta0=0.0):
    """Sample a field on concentric rings about the pole.

    Parameters
    ----------
    sampler : callable or tuple
        ``f(x, y) -> values`` taking flat arrays of shape ``(n,)``, or ``(points, values)``
        (nearest node, :func:`as_sampler`).
    radii : array_like
        Ring radii, units of ``l_p``, shape ``(n_rings,)``, ``>= 0``.
    n_theta : int
        Samples per ring (:func:`ring_angles`).
    theta0 : float
        Angle of the first sample, radians.

    Returns
    -------
    ndarray
        Shape ``(n_rings, n_theta)``: row ``i`` is the field on ``radii[i]``.
    """
    sampler = as_sampler(sampler)
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    if radii.ndim != 1 or np.any(radii < 0):
        raise ValueError(f"radii must be a 1D array of radii >= 0, got {radii!r}.")
    theta = ring_angles(n_theta, theta0)
    x = radii[:, None] * np.cos(theta)[None, :]
    y = radii[:, None] * np.sin(theta)[None, :]
    values = np.asarray(sampler(x.ravel(), y.ravel()), dtype=float)
    if values.size != x.size:
        raise ValueError(f"sampler returned {values.size} values for {x.size} points; it must "
                         "return one value per (x, y).")
    values = values.reshape(x.shape)
    bad = ~np.all(np.isfinite(values), axis=1)
    if np.any(bad):
        raise ValueError(f"sampler returned non-finite values on rings rho = {radii[bad]}; "
                         "keep the radii inside the mesh.")
    return values


# --- per-ring criteria ---------------------------------------------------------------------

def _rows(signal):
    signal = np.asarray(signal, dtype=float)
    if signal.ndim < 1 or signal.shape[-1] < 3:
        raise ValueError(f"signal must have shape (..., n_theta) with n_theta >= 3, "
                         f"got {signal.shape}.")
    return signal.reshape(-1, signal.shape[-1]), signal.shape[:-1]


def ring_levels(signal, percentiles=(2.0, 98.0)):
    """Robust mid-level and half-amplitude of each ring.

    Parameters
    ----------
    signal : array_like
        Shape ``(..., n_theta)``, one periodic signal per row.
    percentiles : (float, float)
        Lower and upper percentiles ``P_lo, P_hi`` standing for the extremes.

    Returns
    -------
    mid, half : ndarray
        ``(P_hi + P_lo) / 2`` and ``(P_hi - P_lo) / 2``, shape ``(...)``.
    """
    rows, shape = _rows(signal)
    lo, hi = np.percentile(rows, percentiles, axis=1)
    return (0.5 * (hi + lo)).reshape(shape), (0.5 * (hi - lo)).reshape(shape)


def smooth_rings(signal, smoothing=0.1):
    """Periodic Gaussian smoothing of each ring on the scale of its own wavelength.

    The Gaussian's standard deviation is ``smoothing x 2 pi / m_fft`` (``m_fft`` of
    :func:`fft_wave_number` over modes ``>= 3``, so that a tilt or ovalisation of the ring does
    not set the scale), applied in Fourier space, so the dominant mode is only scaled
    (by ``exp(-(2 pi smoothing)^2 / 2) = 0.82`` for the default) while sample-to-sample noise is
    averaged over ``~ 0.35 smoothing n_theta / m_fft`` samples.  Constant rings are returned as is.

    Parameters
    ----------
    signal : array_like
        Shape ``(..., n_theta)``, one periodic signal per row, equally spaced in angle.
    smoothing : float
        Width as a fraction of the dominant wavelength, ``>= 0`` (0: no smoothing).

    Returns
    -------
    ndarray
        Same shape as ``signal``.
    """
    if not smoothing >= 0:
        raise ValueError(f"smoothing must be >= 0 (a fraction of the wavelength), "
                         f"got {smoothing!r}.")
    rows, shape = _rows(signal)
    n = rows.shape[1]
    mode = fft_wave_number(rows, min_mode=3)
    width = np.where(mode > 0, smoothing * 2.0 * np.pi / np.maximum(mode, 1), 0.0)
    k = np.arange(n // 2 + 1)
    gain = np.exp(-0.5 * (k[None, :] * width[:, None]) ** 2)
    smooth = np.fft.irfft(np.fft.rfft(rows, axis=1) * gain, n=n, axis=1)
    return smooth.reshape(shape + (n,))


def count_troughs(signal, lower=0.3, upper=0.3, smoothing=0.1, percentiles=(2.0, 98.0)):
    """Troughs of periodic signals, counted with hysteresis.

    A trough is an entry into the low band ``s < c - lower h`` after the signal was last in the
    high band ``s > c + upper h`` (``c``, ``h`` of :func:`ring_levels`); each ring is scanned
    once around, starting from its maximum.  The signal is first smoothed on a tenth of its
    wavelength (:func:`smooth_rings`).

    Parameters
    ----------
    signal : array_like
        Shape ``(..., n_theta)``, one periodic signal per row, equally spaced in angle.
    lower, upper : float
        Band offsets as fractions of the half-amplitude, in ``[0, 1)``.
    smoothing : float
        See :func:`smooth_rings`; 0 counts the raw signal.
    percentiles : (float, float)
        See :func:`ring_levels`.

    Returns
    -------
    ndarray of int
        Trough counts, shape ``(...)``.  A constant ring has 0.
    """
    for name, value in (("lower", lower), ("upper", upper)):
        if not 0.0 <= value < 1.0:
            raise ValueError(f"{name} must be in [0, 1) (a fraction of the half-amplitude), "
                             f"got {value!r}.")
    rows, shape = _rows(signal)
    if smoothing > 0:
        rows = smooth_rings(rows, smoothing)
    n = rows.shape[1]
    mid, half = ring_levels(rows, percentiles)
    label = np.zeros(rows.shape, dtype=np.int8)
    label[rows > (mid + upper * half)[:, None]] = 1
    label[rows < (mid - lower * half)[:, None]] = -1
    # start each ring at its maximum (always high unless the ring is constant)
    order = (np.argmax(rows, axis=1)[:, None] + np.arange(n)[None, :]) % n
    label = np.take_along_axis(label, order, axis=1)
    # forward-fill the unlabelled samples with the last band visited (hysteresis)
    last = np.maximum.accumulate(np.where(label != 0, np.arange(n)[None, :], 0), axis=1)
    state = np.take_along_axis(label, last, axis=1)
    entries = (state[:, 1:] == -1) & (state[:, :-1] == 1)
    return entries.sum(axis=1).reshape(shape)


def fft_wave_number(signal, min_mode=1):
    """Dominant azimuthal mode of periodic signals.

    ``argmax_k |FFT(s - mean)|_k`` over ``k >= min_mode``.

    Parameters
    ----------
    signal : array_like
        Shape ``(..., n_theta)``, equally spaced in angle over one full turn.
    min_mode : int
        Lowest mode considered, ``>= 1``.

    Returns
    -------
    ndarray of int
        Mode numbers, shape ``(...)``; 0 for a constant ring.
    """
    rows, shape = _rows(signal)
    spectrum = np.abs(np.fft.rfft(rows - rows.mean(axis=1, keepdims=True), axis=1))
    spectrum[:, :max(int(min_mode), 1)] = 0.0
    mode = np.argmax(spectrum, axis=1)
    roundoff = 1e-12 * rows.shape[1] * np.abs(rows).max(axis=1)
    mode[spectrum.max(axis=1) <= roundoff] = 0
    return mode.reshape(shape)


def count_prominent_troughs(signal, prominence=0.5, smoothing=0.1, percentiles=(2.0, 98.0)):
    """Troughs whose prominence exceeds a fraction of the ring's full amplitude.

    :func:`scipy.signal.find_peaks` on ``-s`` tiled three times (periodicity); the troughs
    of the middle copy are counted.  The threshold is ``prominence x 2 h`` (``h`` of
    :func:`ring_levels`, after the same smoothing as :func:`count_troughs`).

    Parameters
    ----------
    signal : array_like
        Shape ``(..., n_theta)``, one periodic signal per row.
    prominence : float
        Fraction of the full amplitude ``2 h``, in ``(0, 1]``.
    smoothing : float
        See :func:`smooth_rings`; 0 uses the raw signal.
    percentiles : (float, float)
        See :func:`ring_levels`.

    Returns
    -------
    ndarray of int
        Trough counts, shape ``(...)``.
    """
    if not 0.0 < prominence <= 1.0:
        raise ValueError(f"prominence must be in (0, 1] (a fraction of the full amplitude), "
                         f"got {prominence!r}.")
    rows, shape = _rows(signal)
    if smoothing > 0:
        rows = smooth_rings(rows, smoothing)
    n = rows.shape[1]
    _, half = ring_levels(rows, percentiles)
    counts = np.zeros(rows.shape[0], dtype=int)
    for i, (row, h) in enumerate(zip(rows, half)):  # find_peaks is one-dimensional
        if h <= 0:
            continue
        peaks, _ = find_peaks(-np.tile(row, 3), prominence=prominence * 2.0 * h)
        counts[i] = np.count_nonzero((peaks >= n) & (peaks < 2 * n))
    return counts.reshape(shape)


# --- all together --------------------------------------------------------------------------

@dataclass
class WrinkleCount:
    """Wrinkle counts on rings; arrays of shape ``(n_rings,)``.

    Attributes
    ----------
    rho : ndarray
        Ring radii, units of ``l_p``.
    m : ndarray of int
        Trough count (:func:`count_troughs`), the reported wave number; 0 if not wrinkled.
    m_fft : ndarray of int
        Dominant azimuthal mode ``>= min_wave_number`` (:func:`fft_wave_number`): the local
        wave number, which exceeds the count on a partly wrinkled ring; 0 if not wrinkled.
    m_prominence : ndarray of int
        Prominent-trough count (:func:`count_prominent_troughs`); 0 if not wrinkled.
    m_err : ndarray
        Uncertainty of ``m``: ``max(|m - m_fft|, |m - m_prominence|, max_j |m - m_j| / 2)``
        over the wrinkled neighbouring rings ``j = i ± 1`` (in the order of ``radii``); the
        neighbour term is half the jump to the next ring, so space rings finely where ``m``
        varies.  0 if not wrinkled.
    wrinkled : ndarray of bool
        The criterion of the module docstring.
    level : ndarray
        Mean of the field on the ring (units of the field).
    amplitude : ndarray
        Robust half-amplitude ``h`` on the ring (units of the field).
    """

    rho: np.ndarray
    m: np.ndarray
    m_fft: np.ndarray
    m_prominence: np.ndarray
    m_err: np.ndarray
    wrinkled: np.ndarray
    level: np.ndarray
    amplitude: np.ndarray

    @property
    def columns(self):
        """Column names of :meth:`to_rows`, in order."""
        return tuple(f.name for f in fields(self))

    @property
    def inner_radius(self):
        """Smallest wrinkled radius, ``nan`` if no ring is wrinkled."""
        return float(self.rho[self.wrinkled].min()) if self.wrinkled.any() else float("nan")

    @property
    def outer_radius(self):
        """Largest wrinkled radius, ``nan`` if no ring is wrinkled."""
        return float(self.rho[self.wrinkled].max()) if self.wrinkled.any() else float("nan")

    def to_rows(self, **extra):
        """One dict per ring, ready for :class:`csv.DictWriter`.

        Parameters
        ----------
        **extra
            Constant columns put first, e.g. ``delta=5.0``.

        Returns
        -------
        list of dict
            Keys: ``extra`` then :attr:`columns`; ``wrinkled`` as 0/1.
        """
        rows = []
        for i in range(self.rho.size):
            row = dict(extra)
            for name in self.columns:
                value = getattr(self, name)[i]
                row[name] = int(value) if name == "wrinkled" else value.item()
            rows.append(row)
        return rows

    def to_csv(self, path, **extra):
        """Write :meth:`to_rows` to ``path`` (with a header line)."""
        rows = self.to_rows(**extra)
        with open(path, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(extra) + list(self.columns))
            writer.writeheader()
            writer.writerows(rows)


def count_wrinkles(field, radii, n_theta=2048, lower=0.3, upper=0.3, smoothing=0.1,
                   prominence=0.5, min_contrast=0.1, amplitude_floor=1e-3, min_wave_number=3,
                   percentiles=(2.0, 98.0), max_wave_number=None):
    """Count the wrinkles on rings of a field (typically the minimum principal stress).

    Parameters
    ----------
    field : callable, tuple or ndarray
        ``f(x, y) -> values`` or ``(points, values)`` (nearest node), see :func:`sample_rings`;
        or the rings already sampled by :func:`sample_rings`, shape ``(n_rings, n_theta)``.
    radii : array_like
        Ring radii, units of ``l_p``, shape ``(n_rings,)``.
    n_theta : int
        Samples per ring; resolve the largest expected ``m`` with >= 8 samples per wavelength
        (ignored for sampled rings).
    lower, upper, smoothing : float
        Hysteresis band and smoothing of :func:`count_troughs`.
    prominence : float
        Threshold of :func:`count_prominent_troughs`.
    min_contrast, amplitude_floor : float
        Significance of the azimuthal variation (module docstring).
    min_wave_number : int
        Fewest troughs for a ring to count as wrinkled.
    percentiles : (float, float)
        See :func:`ring_levels`.
    max_wave_number : int or array_like, optional
        Most troughs a ring may resolve (scalar or one per ring): a ring whose trough count or
        dominant mode exceeds it is not counted as wrinkled.  On a finite element mesh this is
        the local sector count over 4 -- a pattern with fewer than 4 elements per wavelength is
        the mesh's own (a polar mesh with alternating diagonals imprints ``m = sectors / 2``
        on an axisymmetric stress), not a wrinkle.

    Returns
    -------
    WrinkleCount
        Per-ring counts; ``inner_radius``/``outer_radius`` bound the wrinkled rings.
    """
    rho = np.atleast_1d(np.asarray(radii, dtype=float))
    if isinstance(field, np.ndarray) and field.ndim == 2:  # the rings already sampled
        if field.shape[0] != rho.size:
            raise ValueError(f"sampled rings of shape {field.shape} do not match "
                             f"{rho.size} radii")
        signal = field
    else:
        signal = sample_rings(field, rho, n_theta)
    lo, hi = np.percentile(signal, percentiles, axis=1)
    half = 0.5 * (hi - lo)
    level = signal.mean(axis=1)
    m = count_troughs(signal, lower, upper, smoothing, percentiles)
    m_fft = fft_wave_number(signal, min_mode=min_wave_number)
    m_prominence = count_prominent_troughs(signal, prominence, smoothing, percentiles)
    scale = np.max(np.maximum(np.abs(lo), np.abs(hi)))
    wrinkled = ((lo < 0) & (half >= min_contrast * np.abs(level))
                & (half >= amplitude_floor * scale) & (half > 0) & (m >= min_wave_number))
    if max_wave_number is not None:
        limit = np.broadcast_to(np.asarray(max_wave_number), rho.shape)
        wrinkled &= (m <= limit) & (m_fft <= limit)

    m, m_fft, m_prominence = (np.where(wrinkled, a, 0) for a in (m, m_fft, m_prominence))
    err = np.maximum(np.abs(m - m_fft), np.abs(m - m_prominence)).astype(float)
    for shift in (1, -1):  # neighbouring rings; radii are taken in the order given
        neighbour = np.roll(m, shift)
        valid = wrinkled & np.roll(wrinkled, shift)
        valid[0 if shift == 1 else -1] = False
        err = np.where(valid, np.maximum(err, 0.5 * np.abs(m - neighbour)), err)
    err[~wrinkled] = 0.0
    return WrinkleCount(rho=rho, m=m, m_fft=m_fft, m_prominence=m_prominence, m_err=err,
                        wrinkled=wrinkled, level=level, amplitude=half)
