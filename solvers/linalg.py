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
            (a, bb, c), (d, e, f), (g, h, i) = (tuple(A[:, r, k] for k in range(3)) for r in range(3))
            co_a, co_b, co_c = e * i - f * h, f * g - d * i, d * h - e * g
            det = a * co_a + bb * co_b + c * co_c
            b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
            # x = adj(A) b / det, adj(A) = transposed cofactor matrix
            x0 = co_a * b0 + (c * h - bb * i) * b1 + (bb * f - c * e) * b2
            x1 = co_b * b0 + (a * i - c * g) * b1 + (c * d - a * f) * b2
            x2 = co_c * b0 + (bb * g - a * h) * b1 + (a * e - bb * d) * b2
            return np.stack([x0, x1, x2], axis=1) / det[:, None]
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
