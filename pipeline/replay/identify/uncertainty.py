"""Least squares with honest standard errors: white-noise and block-sandwich covariances (package docstring)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import least_squares

from .results import FittedParameter, POORLY_DETERMINED, _UNITS



# --------------------------------------------------------------------------------------------
# Least squares with honest standard errors
# --------------------------------------------------------------------------------------------

def _correlation_length(r: np.ndarray) -> int:
    """Samples to the first zero crossing of the residual's autocorrelation (>= 1)."""
    x = r - r.mean()
    n = x.size
    if n < 4 or not np.any(x):
        return 1
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf /= acf[0]
    below = np.flatnonzero(acf <= 0.0)
    return int(below[0]) if below.size else n


def _blocks(segments: Sequence[int], residual: np.ndarray, min_blocks: int) -> tuple[list[slice], int]:
    """Contiguous blocks for the sandwich covariance: 4 correlation lengths, within each segment."""
    edges = np.concatenate([[0], np.cumsum(segments)])
    lengths = [_correlation_length(residual[edges[i]:edges[i + 1]]) for i in range(len(segments))]
    block = max(10, 4 * int(np.median(lengths)) if lengths else 10)
    total = int(edges[-1])
    block = min(block, max(10, total // max(min_blocks, 1)))
    out: list[slice] = []
    for i in range(len(segments)):
        start, stop = int(edges[i]), int(edges[i + 1])
        for b in range(start, stop, block):
            out.append(slice(b, min(b + block, stop)))
    return out, block


def _covariances(jac: np.ndarray, residual: np.ndarray, blocks: list[slice]) -> tuple[np.ndarray, np.ndarray]:
    """(white-noise covariance, block-sandwich covariance) of the parameters."""
    m, p = jac.shape
    hess = jac.T @ jac
    try:
        inv = np.linalg.inv(hess)
    except np.linalg.LinAlgError:
        inv = np.linalg.pinv(hess)
    dof = max(m - p, 1)
    white = inv * float(residual @ residual) / dof
    meat = np.zeros((p, p))
    for b in blocks:
        g = jac[b].T @ residual[b]
        meat += np.outer(g, g)
    sandwich = inv @ meat @ inv * (m / dof)
    return white, sandwich


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        c = cov / np.outer(d, d)
    return np.nan_to_num(c, nan=0.0)


def _column_correlation(jac: np.ndarray) -> np.ndarray:
    """Cosines between Jacobian columns: +/-1 means the data see only a combination of the two."""
    norms = np.linalg.norm(jac, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (jac.T @ jac) / np.outer(norms, norms)
    return np.nan_to_num(c, nan=0.0)


@dataclass
class _Fit:
    x: np.ndarray
    residual: np.ndarray
    jac: np.ndarray
    white: np.ndarray
    sandwich: np.ndarray
    block: int
    n_blocks: int
    nominal_residual: np.ndarray
    success: bool
    message: str
    nfev: int


def _least_squares(fun: Callable[[np.ndarray], np.ndarray], x0: Sequence[float], lower: Sequence[float],
                   upper: Sequence[float], segments: Sequence[int], x_nominal: Sequence[float] | None = None,
                   diff_step: float = 1e-3) -> _Fit:
    x0 = np.asarray(x0, float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    x0 = np.clip(x0, lo + 1e-12 * np.abs(lo), hi - 1e-12 * np.abs(hi))
    res = least_squares(fun, x0, bounds=(lo, hi), jac="3-point", diff_step=diff_step, x_scale="jac",
                        xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=400)
    r = res.fun
    blocks, block = _blocks(segments, r, min_blocks=10 * len(x0))
    white, sandwich = _covariances(res.jac, r, blocks)
    nominal = fun(np.asarray(x_nominal, float)) if x_nominal is not None else fun(x0)
    return _Fit(res.x, r, res.jac, white, sandwich, block, len(blocks), nominal, bool(res.success),
                str(res.message), int(res.nfev))


def _residual_stats(fit: _Fit, unit: str) -> dict[str, float]:
    r, r0 = fit.residual, fit.nominal_residual
    return {"unit": unit, "samples": int(r.size), "rms": float(np.sqrt(np.mean(r * r))),
            "max": float(np.max(np.abs(r))), "mean": float(np.mean(r)),
            "rms_nominal": float(np.sqrt(np.mean(r0 * r0))), "max_nominal": float(np.max(np.abs(r0))),
            "block_samples": int(fit.block), "blocks": int(fit.n_blocks)}


def _parameters(names: Sequence[str], values: np.ndarray, scale: Sequence[float], fit: _Fit,
                nominal: Sequence[float | None], rig_keys: Sequence[str | None], group: str,
                warnings: list[str]) -> dict[str, FittedParameter]:
    """FittedParameters from a fit in scaled variables (value = x * scale)."""
    out: dict[str, FittedParameter] = {}
    s = np.asarray(scale, float)
    sw = np.sqrt(np.maximum(np.diag(fit.white), 0.0)) * np.abs(s)
    sb = np.sqrt(np.maximum(np.diag(fit.sandwich), 0.0)) * np.abs(s)
    for i, name in enumerate(names):
        std = float(max(sw[i], sb[i]))
        p = FittedParameter(name=name, value=float(values[i]), std=std, std_white=float(sw[i]),
                            std_block=float(sb[i]), nominal=nominal[i], unit=_UNITS.get(name, ""),
                            rig_key=rig_keys[i], group=group)
        if p.relative_std > POORLY_DETERMINED:
            warnings.append(f"{group}: {name} = {p.value:.4g} is poorly determined by these data "
                            f"(std {p.std:.2g}, {100 * p.relative_std:.0f}% of the value)")
        out[name] = p
    if fit.n_blocks < 10 * len(names):
        warnings.append(f"{group}: only {fit.n_blocks} independent blocks of {fit.block} samples for "
                        f"{len(names)} parameter(s): the block standard errors are rough")
    if not fit.success:
        warnings.append(f"{group}: least squares did not converge ({fit.message})")
    return out
