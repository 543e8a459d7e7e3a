"""Batched solves of many small dense linear systems, and the small-array helpers they share."""

from __future__ import annotations

import numpy as np

__all__ = ["solve_small", "cramer2", "cramer3", "matmul_rows", "filled"]


def cramer2(a, bb, c, d, b0, b1):
    """Solution of [[a, bb], [c, d]] x = (b0, b1) by Cramer's rule, elementwise: arrays of
    any (common) shape, or Python floats (which raise ZeroDivisionError on a zero
    determinant where arrays give inf/NaN)."""
    det = a * d - bb * c
    return (d * b0 - bb * b1) / det, (a * b1 - c * b0) / det


def cramer3(a, bb, c, d, e, f, g, h, i, b0, b1, b2):
    """Solution of [[a, bb, c], [d, e, f], [g, h, i]] x = (b0, b1, b2) by the adjugate
    (x = adj(A) b / det, adj(A) the transposed cofactor matrix), elementwise like
    :func:`cramer2`."""
    co_a, co_b, co_c = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co_a + bb * co_b + c * co_c
    x0 = co_a * b0 + (c * h - bb * i) * b1 + (bb * f - c * e) * b2
    x1 = co_b * b0 + (a * i - c * g) * b1 + (c * d - a * f) * b2
    x2 = co_c * b0 + (bb * g - a * h) * b1 + (a * e - bb * d) * b2
    return x0 / det, x1 / det, x2 / det


def filled(shape, value, dtype=float) -> np.ndarray:
    """``np.full(shape, value, dtype)`` at about half its cost (small arrays: single solves)."""
    out = np.empty(shape, dtype=dtype)
    out.fill(value)
    return out


def matmul_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a (K, m) and b (m, d) with each row's products summed in order
    (a_0 b_0 + a_1 b_1) + ...: the same bits whatever K (matmul's kernels round one row and
    many rows differently)."""
    out = a[:, :1] * b[0]
    for i in range(1, a.shape[1]):
        out += a[:, i:i + 1] * b[i]
    return out


#: m = 2, 3 systems of more rows are solved in chunks of this many (temporaries in cache)
CHUNK = 4096
#: up to this many rows, m = 2, 3 systems are solved on Python floats (a numpy call costs
#: as much as ~20 float operations); the result is bit for bit the vectorized one
SCALAR_ROWS = 2


def solve_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``A[k] x[k] = b[k]`` for A (K, m, m), b (K, m); singular rows give inf/NaN.

    m = 2 and 3 use Cramer's rule (a few vectorized multiplies, no LAPACK call per row);
    larger m use LAPACK, one row at a time only where the batched call meets a singular row.
    """
    m = A.shape[-1]
    if m in (2, 3) and len(A) <= SCALAR_ROWS and A.dtype == b.dtype == np.float64:
        try:
            rows = [cramer2(*a[0], *a[1], *bk) if m == 2 else cramer3(*a[0], *a[1], *a[2], *bk)
                    for a, bk in zip(A.tolist(), b.tolist())]
            return np.array(rows, dtype=float).reshape(b.shape)
        except ArithmeticError:  # a zero determinant: the array path gives its inf/NaN
            pass
    if m in (2, 3) and len(A) > 2 * CHUNK:  # elementwise: chunks of rows give the same bits
        out = np.empty(np.broadcast_shapes(A.shape[:-1], b.shape))
        for i in range(0, len(A), CHUNK):
            out[i:i + CHUNK] = solve_small(A[i:i + CHUNK], b[i:i + CHUNK])
        return out
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if m == 1:
            return b / A[:, 0, :]
        if m == 2:
            x = cramer2(A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1], b[:, 0], b[:, 1])
            return np.stack(x, axis=1)
        if m == 3:
            x = cramer3(*(A[:, r, k] for r in range(3) for k in range(3)), b[:, 0], b[:, 1], b[:, 2])
            return np.stack(x, axis=1)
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
