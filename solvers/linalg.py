"""Batched solves of many small dense linear systems."""

from __future__ import annotations

import numpy as np

__all__ = ["solve_small"]


def solve_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``A[k] x[k] = b[k]`` for A (K, m, m), b (K, m); singular rows give inf/NaN.

    m = 2 and 3 use Cramer's rule (a few vectorized multiplies, no LAPACK call per row);
    larger m use LAPACK, one row at a time only where the batched call meets a singular row.
    """
    m = A.shape[-1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if m == 1:
            return b / A[:, 0, :]
        if m == 2:
            a, bb, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
            det = a * d - bb * c
            return np.stack([(d * b[:, 0] - bb * b[:, 1]) / det, (a * b[:, 1] - c * b[:, 0]) / det], axis=1)
        if m == 3:
            c0 = np.cross(A[:, 1, :], A[:, 2, :])
            c1 = np.cross(A[:, 2, :], A[:, 0, :])
            c2 = np.cross(A[:, 0, :], A[:, 1, :])
            det = np.einsum("ki,ki->k", A[:, 0, :], c0)
            # inverse = [c0 c1 c2] / det (columns are cofactor rows)
            x = (c0 * b[:, :1] + c1 * b[:, 1:2] + c2 * b[:, 2:3]) / det[:, None]
            return x
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.nan)
        for k in range(len(A)):
            try:
                out[k] = np.linalg.solve(A[k], b[k])
            except np.linalg.LinAlgError:
                pass
        return out
