"""Factory-calibration fits of the a-priori sensor model (seed paper section 5, Figure 3, eq. (2)).

Problem: from a burn-in session (a rate table in a temperature chamber) estimate, per
sensor triad, the 30 parameters of the model of :mod:`seapath.fusion.calibration`: per axis
the 8 coefficients of ``f_c(T, x)`` and the 2 small angles of that axis' row of ``C_sb``;
and, for the magnetometer, soft iron ``S`` and hard iron ``h`` of ``m = S b_b + h``.

The procedure is the paper's, section 5:

(a) ``C_sb = I`` (no cross-coupling);
(b) LSQ1: per axis, the 8 parameters of ``f_c`` by linear least squares
    (``m - x_s`` is linear in ``b0 b1 b2 s0 s1 s2 n2 n3`` for a fixed ``x_s = C_sb x_b``);
(c) LSQ2: per axis, the row of ``C_sb`` by SVD: with ``f_c`` fixed, ``f_c^-1(T, m) = c . x_b``
    is linear in the row ``c`` (Press et al. 1988, svdfit), then normalised;
(d) repeat (b)-(c) until the chi-square stops changing.

Then one joint Gauss-Newton step over all 10 parameters of each axis (the step is a
convergence check: it is a small fraction of a sigma when (a)-(d) converged) gives the
covariance ``(J^T W J)^-1`` and the per-parameter standard deviations.

Weighted chi-square: the data are segment means (the table holds one rate and one
orientation per segment). The noise of a segment mean is white sensor noise
(``sigma_w^2 / n``, ``sigma_w`` per sample from within-segment first differences) plus
the bias instability, a first-order Gauss-Markov process (``sigma_d``, ``tau``) that
correlates neighbouring segments; the full covariance is used (Cholesky whitening,
i.e. generalised least squares), so that chi-square per degree of freedom is 1 for a
healthy sensor and an honest session.

Assumptions: the reference (commanded table rate plus Earth rate, gravity, field) is
exact; the temperature measurement is representative of the sensor (paper: "representative
temperature measurements must be available"); no acceleration sensitivity of the gyros
(paper: "marginal"); each axis' measurement depends only on its own ``f_c`` and row of
``C_sb``, so the 30-parameter problem splits into three 10-parameter problems.
Units: those of the triad (rad/s, m/s^2 or T); temperatures deg C; times s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from seapath.fusion.calibration import TriadCalibration, misalignment_matrix

Array = NDArray[np.float64]

PARAMS = ("b0", "b1", "b2", "s0", "s1", "s2", "n2", "n3", "m1", "m2")
"""Per-axis parameter order; ``m1 m2`` are the axis' two misalignment angles
(axis x: a_xy a_xz; y: a_yx a_yz; z: a_zx a_zy, as in :func:`misalignment_matrix`)."""
AXES = "xyz"
_OTHERS = ((1, 2), (0, 2), (0, 1))
_EYE = np.eye(3)


# ---------------------------------------------------------------- data and noise

@dataclass(frozen=True)
class SegmentData:
    """In-segment samples of one triad, concatenated segment after segment.

    x_b (M, 3) reference over each sample interval, body axes [unit]; m_s (M, 3) measured,
    sensor axes [unit]; temperature_c (M,); counts (K,) samples per segment (all > 0);
    span_s (K, 2) start and end time of each segment's samples [s].
    """

    x_b: Array
    m_s: Array
    temperature_c: Array
    counts: NDArray[np.int64]
    span_s: Array

    @property
    def offsets(self) -> NDArray[np.int64]:
        return np.concatenate([[0], np.cumsum(self.counts)[:-1]]).astype(np.int64)

    def means(self, values: Array) -> Array:
        """Segment means of per-sample ``values`` (M, ...) -> (K, ...)."""
        shape = (-1,) + (1,) * (values.ndim - 1)
        return np.add.reduceat(values, self.offsets, axis=0) / self.counts.reshape(shape)


@dataclass(frozen=True)
class NoiseModel:
    """white_sigma (3,) per-sample white noise [unit]; bias instability ``drift_sigma`` [unit], ``drift_tau_s``."""

    white_sigma: Array
    drift_sigma: float = 0.0
    drift_tau_s: float = 300.0


def white_sigma(values: Array, counts: NDArray[np.int64]) -> Array:
    """Per-sample white noise (3,) from first differences inside segments: ``rms(diff) / sqrt 2``."""
    d = np.diff(values, axis=0)
    keep = np.ones(len(d), bool)
    keep[np.cumsum(counts)[:-1] - 1] = False
    return np.sqrt(np.mean(d[keep] ** 2, axis=0) / 2.0)


def _k2(u: Array, tau: float) -> Array:
    """Second antiderivative of ``exp(-|u| / tau)``."""
    return tau**2 * np.exp(-np.abs(u) / tau) + tau * np.abs(u)


def drift_correlation(span_s: Array, tau_s: float) -> Array:
    """(K, K) covariance of the segment means of a unit-variance Gauss-Markov process.

    ``G_ab = 1/(T_a T_b) int_A int_B exp(-|t - s| / tau) ds dt`` (exact double integral).
    """
    a0, a1 = span_s[:, 0][:, None], span_s[:, 1][:, None]
    b0, b1 = span_s[:, 0][None, :], span_s[:, 1][None, :]
    i = _k2(a1 - b0, tau_s) - _k2(a0 - b0, tau_s) - _k2(a1 - b1, tau_s) + _k2(a0 - b1, tau_s)
    length = span_s[:, 1] - span_s[:, 0]
    return i / np.outer(length, length)


def segment_covariance(data: SegmentData, noise: NoiseModel) -> Array:
    """(3, K, K) noise covariance of the segment means, per axis [unit^2]."""
    diag = noise.white_sigma[:, None] ** 2 / data.counts[None, :]
    cov = np.zeros((3, len(data.counts), len(data.counts)))
    if noise.drift_sigma > 0.0:
        cov += noise.drift_sigma**2 * drift_correlation(data.span_s, noise.drift_tau_s)[None]
    idx = np.arange(len(data.counts))
    cov[:, idx, idx] += diag
    return cov


# ---------------------------------------------------------------- least squares

def lstsq_svd(A: Array, y: Array, rcond: float = 1e-10) -> tuple[Array, Array, list[tuple[int, ...]]]:
    """Truncated-SVD least squares with column equilibration (Press et al. 1988, svdfit).

    Returns the minimum-norm solution (p,), its covariance (p, p) for unit-variance ``y``
    and, for each discarded singular direction, the columns that make it up.
    """
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0.0] = 1.0
    U, s, Vt = np.linalg.svd(A / scale, full_matrices=False)
    keep = s > rcond * max(s[0], 1e-300)
    inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    p = (Vt.T @ (inv * (U.T @ y))) / scale
    cov = (Vt.T * inv**2) @ Vt / np.outer(scale, scale)
    return p, cov, [tuple(int(c) for c in np.flatnonzero(np.abs(Vt[j]) > 0.3 * np.max(np.abs(Vt[j]))))
                    for j in np.flatnonzero(~keep)]


def whitener(cov: Array) -> Array:
    """``W = L^-1`` with ``cov = L L^T`` (so ``W^T W = cov^-1``), by forward substitution.

    (Plain numpy loops: LAPACK's threaded factorisations are slow on small shared machines.)
    """
    n = len(cov)
    L = np.zeros_like(cov)
    for j in range(n):
        L[j, j] = math.sqrt(cov[j, j] - L[j, :j] @ L[j, :j])
        L[j + 1:, j] = (cov[j + 1:, j] - L[j + 1:, :j] @ L[j, :j]) / L[j, j]
    W = np.zeros_like(L)
    for i in range(n):
        W[i, :i + 1] = -(L[i, :i] @ W[:i, :i + 1]) / L[i, i]
        W[i, i] = 1.0 / L[i, i]
    return W


def _whiten(W: Array, a: Array) -> Array:
    return W @ a


def _regressors(x: Array, tp: Array) -> Array:
    """(M, 8) columns of ``m - x`` for ``b0 b1 b2 s0 s1 s2 n2 n3`` at sensor-axis input ``x``."""
    return np.column_stack([np.ones_like(x), tp, tp**2, x, tp * x, tp**2 * x, x**2, x**3])


def _slope(p8: Array, x: Array, tp: Array) -> Array:
    """``d f_c / d x`` (M,)."""
    return 1.0 + p8[3] + p8[4] * tp + p8[5] * tp**2 + 2.0 * p8[6] * x + 3.0 * p8[7] * x**2


def _axis_input(data: SegmentData, axis: int, a2: Array) -> tuple[Array, Array, float]:
    """Sensor-axis input ``x_s`` (M,), the unnormalised row and its norm."""
    row = _EYE[axis].copy()
    row[list(_OTHERS[axis])] = a2
    norm = float(np.linalg.norm(row))
    return data.x_b @ row / norm, row, norm


def _lsq1(data: SegmentData, W: Array, used: Array, axis: int, x_s: Array, tp: Array,
          rcond: float) -> Array:
    """Step (b): the 8 ``f_c`` parameters of one axis for a fixed ``x_s``."""
    A = data.means(_regressors(x_s, tp))[used]
    y = data.means(data.m_s[:, axis] - x_s)[used]
    return lstsq_svd(_whiten(W, A), _whiten(W, y), rcond)[0]


def _lsq2(data: SegmentData, W: Array, used: Array, axis: int, p8: Array, temp: Array, tp: Array,
          t_ref_c: float, rcond: float) -> Array:
    """Step (c): the row of ``C_sb`` of one axis, ``f_c^-1(T, m) = c . x_b``, by SVD -> its 2 angles."""
    single = np.zeros((3, 8))
    single[axis] = p8
    inv = TriadCalibration(bias=single[:, 0:3], scale=single[:, 3:6], nonlinearity=single[:, 6:8],
                           t_ref_c=t_ref_c).compensate(data.m_s, temp)[:, axis]
    slope = data.means(_slope(p8, inv, tp))[used]
    A = slope[:, None] * data.means(data.x_b)[used]
    y = slope * data.means(inv)[used]
    c, _, _ = lstsq_svd(_whiten(W, A), _whiten(W, y), rcond)
    return c[list(_OTHERS[axis])] / c[axis]


def _jacobian(data: SegmentData, axis: int, p10: Array, tp: Array) -> tuple[Array, Array]:
    """Segment-mean Jacobian (K, 10) of the joint model and residual ``m - f_c(T, x_s)`` (K,)."""
    x_s, row, norm = _axis_input(data, axis, p10[8:])
    R = _regressors(x_s, tp)
    slope = _slope(p10[:8], x_s, tp)
    d_angles = [slope * (data.x_b[:, j] / norm - x_s * row[j] / norm**2) for j in _OTHERS[axis]]
    J = data.means(np.column_stack([R] + d_angles))
    resid = data.means(data.m_s[:, axis] - x_s - R @ p10[:8])
    return J, resid


# ---------------------------------------------------------------- the triad fit

@dataclass(frozen=True)
class TriadFit:
    """Result of :func:`fit_triad`.

    params, sigma (3, 10) per axis in :data:`PARAMS` order; covariance (3, 10, 10);
    residual (K, 3) segment-mean residual ``measured - model`` of every segment (also the
    excluded ones) [unit]; residual_sigma (K, 3) its noise sigma; used (K,) segments in the fit;
    prediction_sigma (K, 3) sigma of the model's segment means from the parameter covariance;
    chi2, dof (3,) per axis over the used segments; chi2_history after each (b)-(c) pass;
    joint_step_sigma: the largest final joint step in sigmas; unobservable: parameter names.
    """

    calibration: TriadCalibration
    params: Array
    sigma: Array
    covariance: Array
    residual: Array
    residual_sigma: Array
    prediction_sigma: Array
    used: NDArray[np.bool_]
    chi2: Array
    dof: NDArray[np.int64]
    chi2_history: tuple[float, ...]
    joint_step_sigma: float
    unobservable: tuple[str, ...]

    @property
    def z(self) -> Array:
        """Standardised segment residuals (K, 3)."""
        return self.residual / self.residual_sigma

    @property
    def chi2_per_dof(self) -> float:
        return float(self.chi2.sum() / max(int(self.dof.sum()), 1))


def calibration_from_params(params: Array, t_ref_c: float) -> TriadCalibration:
    """(3, 10) parameters -> :class:`TriadCalibration`."""
    return TriadCalibration(bias=params[:, 0:3], scale=params[:, 3:6], nonlinearity=params[:, 6:8],
                            angles=params[:, 8:10].reshape(6), t_ref_c=t_ref_c)


def params_from_calibration(cal: TriadCalibration) -> Array:
    """:class:`TriadCalibration` -> (3, 10) parameters (the inverse of :func:`calibration_from_params`)."""
    return np.column_stack([cal.bias, cal.scale, cal.nonlinearity, cal.angles.reshape(3, 2)])


def _alternate(data: SegmentData, Ws: list[Array], used: Array, temp: Array, tp: Array, t_ref_c: float,
               max_iter: int, tol: float, rcond: float) -> tuple[Array, list[float]]:
    """Steps (a)-(d): returns (3, 10) parameters and the chi-square after each (b)-(c) pass."""
    params = np.zeros((3, 10))                                            # (a) C_sb = I
    history: list[float] = []
    for _ in range(max_iter):
        x_s = data.x_b @ misalignment_matrix(params[:, 8:10].reshape(6)).T
        for i in range(3):                                                # (b) LSQ1
            params[i, :8] = _lsq1(data, Ws[i], used, i, x_s[:, i], tp, rcond)
        for i in range(3):                                                # (c) LSQ2
            params[i, 8:] = _lsq2(data, Ws[i], used, i, params[i, :8], temp, tp, t_ref_c, rcond)
        history.append(sum(float(np.sum(_whiten(Ws[i], _jacobian(data, i, params[i], tp)[1][used]) ** 2))
                           for i in range(3)))
        if len(history) > 1 and abs(history[-2] - history[-1]) <= tol * max(history[-1], 1.0):   # (d)
            break
    return params, history


def fit_triad(data: SegmentData, noise: NoiseModel, t_ref_c: float = 20.0, used: Array | None = None, *,
              max_iter: int = 30, tol: float = 1e-7, rcond: float = 1e-10) -> TriadFit:
    """The 30 parameters of one triad from segment data (steps (a)-(d), module docstring)."""
    k = len(data.counts)
    used = np.ones(k, bool) if used is None else np.asarray(used, bool)
    temp = data.temperature_c
    tp = np.where(np.isfinite(temp), temp - t_ref_c, 0.0)
    cov_all = segment_covariance(data, noise)
    Ws = [whitener(cov_all[i][np.ix_(used, used)]) for i in range(3)]
    params, history = _alternate(data, Ws, used, temp, tp, t_ref_c, max_iter, tol, rcond)
    covariance, chi2, step, null_names = np.zeros((3, 10, 10)), np.zeros(3), 0.0, []
    residual, prediction = np.zeros((k, 3)), np.zeros((k, 3))
    for i in range(3):                                                    # joint step + covariance
        J, r = _jacobian(data, i, params[i], tp)
        delta, covariance[i], null = lstsq_svd(_whiten(Ws[i], J[used]), _whiten(Ws[i], r[used]), rcond)
        params[i] += delta
        null_names += ["+".join(f"{AXES[i]}.{PARAMS[j]}" for j in cols) for cols in null]
        sig = np.sqrt(np.maximum(np.diag(covariance[i]), 0.0))
        step = max(step, float(np.max(np.abs(delta) / np.where(sig > 0, sig, np.inf))))
        J, residual[:, i] = _jacobian(data, i, params[i], tp)
        prediction[:, i] = np.sqrt(np.maximum(np.einsum("kp,pq,kq->k", J, covariance[i], J), 0.0))
        chi2[i] = float(np.sum(_whiten(Ws[i], residual[used, i]) ** 2))
    rank = 10 - np.array([sum(n.startswith(a) for n in null_names) for a in AXES])
    return TriadFit(calibration_from_params(params, t_ref_c), params,
                    np.sqrt(np.maximum(np.diagonal(covariance, axis1=1, axis2=2), 0.0)), covariance,
                    residual, np.sqrt(np.diagonal(cov_all, axis1=1, axis2=2)).T, prediction, used, chi2,
                    (int(used.sum()) - rank).astype(np.int64), tuple(history), step, tuple(null_names))


def _exclusion_step(z: Array, used: NDArray[np.bool_], outlier_sigma: float, max_excluded: float
                    ) -> NDArray[np.bool_] | None:
    """Next set of used segments, or None when done: drop the worst (a few at a time), take back the explained."""
    worst = float(np.max(np.where(used, z, -np.inf)))
    if worst <= outlier_sigma:
        new = used | (z <= outlier_sigma)
        return None if np.array_equal(new, used) else new
    candidates = np.flatnonzero(used & (z > max(outlier_sigma, worst / 4.0)))
    step = max(1, int(0.05 * len(used)))
    new = used.copy()
    new[candidates[np.argsort(-z[candidates])][:step]] = False
    return None if (~new).sum() > max_excluded * len(used) else new


def fit_triad_robust(data: SegmentData, noise: NoiseModel, t_ref_c: float = 20.0, *,
                     outlier_sigma: float = 6.0, max_excluded_fraction: float = 0.25) -> TriadFit:
    """:func:`fit_triad` without the segments whose residual exceeds ``outlier_sigma``.

    A gross error distorts the whole fit, so each pass excludes only the worst few segments
    (at most 5 %, within a factor 4 of the worst) and refits; excluded segments come back
    when the new fit predicts them (residual against noise plus prediction variance).
    At most ``max_excluded_fraction`` of the segments are excluded.
    """
    used = np.ones(len(data.counts), bool)
    fit = fit_triad(data, noise, t_ref_c, used, max_iter=6)               # exploratory passes: a few (b)-(c)
    for _ in range(40):
        var = fit.residual_sigma**2 + np.where(used[:, None], 0.0, fit.prediction_sigma**2)
        new = _exclusion_step(np.max(np.abs(fit.residual) / np.sqrt(var), axis=1), used, outlier_sigma,
                              max_excluded_fraction)
        if new is None:
            break
        used = new
        fit = fit_triad(data, noise, t_ref_c, used, max_iter=6)
    return fit if len(fit.chi2_history) < 6 else fit_triad(data, noise, t_ref_c, used)


# ---------------------------------------------------------------- magnetometer

@dataclass(frozen=True)
class MagFit:
    """Soft iron (3, 3) and hard iron (3,) [T] of ``m = S b_b + h``, their sigmas, chi2 and dof per axis,
    residual (M, 3) [T] and the parameters left at their prior (unobservable)."""

    soft_iron: Array
    hard_iron_t: Array
    sigma_soft_iron: Array
    sigma_hard_iron_t: Array
    chi2: Array
    dof: NDArray[np.int64]
    residual: Array
    unobservable: tuple[str, ...]


def fit_magnetometer(b_ref_b: Array, m: Array, sigma_t: Array, prior_soft_iron: Array | None = None,
                     prior_hard_iron_t: Array | None = None, rcond: float = 1e-3) -> MagFit:
    """Per axis, ``m_i = S_i . b_b + h_i`` by truncated SVD around the prior (block 6, section 5 "in the same style").

    b_ref_b (M, 3) reference field in body axes [T]; m (M, 3) measured [T]; sigma_t (3,)
    per-sample noise. Directions the data do not determine (e.g. the vertical column of
    ``S`` against ``h_z`` in a level ship's swing) keep the prior (default identity, zero).
    """
    S0 = np.eye(3) if prior_soft_iron is None else np.asarray(prior_soft_iron, float)
    h0 = np.zeros(3) if prior_hard_iron_t is None else np.asarray(prior_hard_iron_t, float)
    A = np.column_stack([b_ref_b, np.ones(len(b_ref_b))])
    S, h, sS, sh = np.zeros((3, 3)), np.zeros(3), np.zeros((3, 3)), np.zeros(3)
    chi2, dof, resid, null_names = np.zeros(3), np.zeros(3, np.int64), np.zeros_like(m), []
    names = ("S1", "S2", "S3", "h")
    for i in range(3):
        p0 = np.append(S0[i], h0[i])
        delta, cov, null = lstsq_svd(A / sigma_t[i], (m[:, i] - A @ p0) / sigma_t[i], rcond)
        p = p0 + delta
        S[i], h[i] = p[:3], p[3]
        sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
        sS[i], sh[i] = sig[:3], sig[3]
        resid[:, i] = m[:, i] - A @ p
        chi2[i] = float(np.sum((resid[:, i] / sigma_t[i]) ** 2))
        dof[i] = len(m) - (4 - len(null))
        null_names += ["+".join(f"{AXES[i]}.{names[j]}" for j in cols) for cols in null]
    return MagFit(S, h, sS, sh, chi2, dof, resid, tuple(null_names))


def segment_chi2_z(residual: Array, sigma: Array, counts: NDArray[np.int64]) -> Array:
    """Per segment and axis (K, 3): ``(chi2 - n) / sqrt(2 n)`` of the samples' standardised residuals."""
    chi2 = np.add.reduceat((residual / sigma) ** 2, np.cumsum(counts) - counts, axis=0)
    return (chi2 - counts[:, None]) / np.sqrt(2.0 * counts[:, None])


def fit_magnetometer_robust(b_ref_b: Array, m: Array, sigma_t: Array, counts: NDArray[np.int64],
                            outlier_sigma: float = 6.0, max_excluded_fraction: float = 0.25,
                            ) -> tuple[MagFit, NDArray[np.bool_], Array]:
    """:func:`fit_magnetometer` without the segments (``counts`` samples each) that it does not explain.

    The scheme of :func:`fit_triad_robust` on :func:`segment_chi2_z` (the leverage of one
    segment among thousands of samples is negligible). Returns the fit, the
    segments used (K,) and their statistic (K,) (largest over the axes) under the final fit.
    """
    seg = np.repeat(np.arange(len(counts)), counts)
    used = np.ones(len(counts), bool)
    for _ in range(20):
        keep = used[seg]
        fit = fit_magnetometer(b_ref_b[keep], m[keep], sigma_t)
        resid = m - np.column_stack([b_ref_b, np.ones(len(m))]) @ np.column_stack([fit.soft_iron, fit.hard_iron_t]).T
        z = np.max(segment_chi2_z(resid, sigma_t, counts), axis=1)
        new = _exclusion_step(z, used, outlier_sigma, max_excluded_fraction)
        if new is None:
            break
        used = new
    return fit, used, z


# ---------------------------------------------------------------- rate-table kinematics

def table_reference(C_nb0: Array, table_rate_rad_s: Array, t_start_s: Array, t_prev_s: Array, t_s: Array,
                    omega_ie_n: Array, gravity_m_s2: float, field_n_t: Array) -> tuple[Array, Array, Array]:
    """Reference rate, specific force and field in body axes per sample, on a table turning about the vertical.

    Per sample (M,): the segment's start attitude ``C_nb0`` (M, 3, 3), table rate about the
    local down axis [rad/s], segment start [s], and the sample interval ``(t_prev, t]``.
    ``C_nb(t) = Rz(rate (t - t_start)) C_nb0``. Returns (M, 3) each:

    * rate: ``rate C_bn0 e_down`` plus the interval mean of ``C_bn(t) omega_ie_n`` (exact);
    * specific force: ``C_bn0 (0, 0, -g)`` (the vertical axis is invariant; IMU on the axis);
    * field: ``C_bn(t) B_n`` at the sample time ``t`` (the magnetometer samples instantaneously).
    """
    C_bn0 = np.swapaxes(C_nb0, 1, 2)
    th_a = table_rate_rad_s * (t_prev_s - t_start_s)
    th_b = table_rate_rad_s * (t_s - t_start_s)
    half = 0.5 * (th_b - th_a)
    mid = 0.5 * (th_a + th_b)
    c, s = np.cos(mid) * np.sinc(half / np.pi), np.sin(mid) * np.sinc(half / np.pi)
    rate = table_rate_rad_s[:, None] * C_bn0[:, :, 2] + np.einsum("mij,mj->mi", C_bn0, _rz_t(c, s, omega_ie_n))
    f_b = C_bn0 @ np.array([0.0, 0.0, -gravity_m_s2])
    b_b = np.einsum("mij,mj->mi", C_bn0, _rz_t(np.cos(th_b), np.sin(th_b), field_n_t))
    return rate, f_b, b_b


def _rz_t(c: Array, s: Array, v_n: Array) -> Array:
    """``Rz(theta)^T v`` for (M,) cos/sin (possibly interval means) -> (M, 3)."""
    return np.column_stack([c * v_n[0] + s * v_n[1], -s * v_n[0] + c * v_n[1], np.full_like(c, v_n[2])])


# ---------------------------------------------------------------- session geometry and checks

def segment_samples(t: Array, spans_s: Array, min_samples: int = 5) -> tuple[list[NDArray[np.int64]], list[int]]:
    """Per segment (K spans [s]) the indices of the samples whose interval ``(t_prev, t]`` lies inside.

    Returns the index arrays of the segments with at least ``min_samples`` and the list of
    segments without (their positions in ``spans_s``).
    """
    first = np.searchsorted(t, spans_s[:, 0] - 1e-6, "left") + 1
    last = np.searchsorted(t, spans_s[:, 1] + 1e-6, "right") - 1
    ok = last - first + 1 >= min_samples
    return [np.arange(a, b + 1) for a, b, k in zip(first, last, ok) if k], [int(k) for k in np.flatnonzero(~ok)]


def plateaus(temperature_c: Array, gap_c: float = 5.0) -> Array:
    """Mean temperatures of the clusters of segment temperatures separated by more than ``gap_c``."""
    t = np.sort(np.asarray(temperature_c, float))
    groups = np.split(t, np.flatnonzero(np.diff(t) > gap_c) + 1)
    return np.array([g.mean() for g in groups])


def levels(values: Array, resolution: float) -> int:
    """Number of distinct positive input levels (relative ``resolution`` of the largest value)."""
    v = np.asarray(values, float)
    top = float(np.max(np.abs(v))) if v.size else 0.0
    pos = v[v > resolution * top]
    return int(np.unique(np.round(np.log(pos) / resolution)).size) if top > 0 else 0


def nearest_axis(v: Array) -> str:
    """The signed body axis closest to the direction of ``v``, e.g. ``"-y"``."""
    i = int(np.argmax(np.abs(v)))
    return ("+" if v[i] > 0 else "-") + AXES[i]


def parameter_extremes(params: Array, t_range_c: tuple[float, float], full_scale: Array,
                       t_ref_c: float = 20.0) -> dict[str, Array]:
    """Largest |bias(T)|, |scale error(T)| over ``t_range_c`` and non-linearity at ``full_scale`` (3,), per axis.

    Returns signed values (3,) of the extremes: ``bias`` [unit], ``scale`` and ``nonlinearity``
    (``(n2 x^2 + n3 x^3) / x`` at the full-scale input, a fraction of the reading).
    """
    tp = np.linspace(t_range_c[0], t_range_c[1], 21) - t_ref_c
    powers = np.stack([np.ones_like(tp), tp, tp**2])
    out = {}
    for key, cols in (("bias", slice(0, 3)), ("scale", slice(3, 6))):
        curve = params[:, cols] @ powers
        out[key] = curve[np.arange(3), np.argmax(np.abs(curve), axis=1)]
    out["nonlinearity"] = params[:, 6] * full_scale + params[:, 7] * full_scale**2
    return out
