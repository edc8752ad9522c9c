"""Small dense linear algebra for 3-vectors and 3x3 matrices, compiled with Numba without BLAS.

Numba's ``@`` and ``np.linalg`` need SciPy's BLAS; these explicit loops need nothing and are faster at this size.
"""

from __future__ import annotations

import numpy as np

from offboard._jit import njit


@njit(cache=True)
def mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Matrix product ``A @ B`` of (n, k) and (k, p) float arrays."""
    n, k = A.shape
    p = B.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for j in range(p):
            s = 0.0
            for m in range(k):
                s += A[i, m] * B[m, j]
            out[i, j] = s
    return out


@njit(cache=True)
def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Matrix-vector product ``A @ x`` of (n, k) and (k,)."""
    n, k = A.shape
    out = np.zeros(n)
    for i in range(n):
        s = 0.0
        for m in range(k):
            s += A[i, m] * x[m]
        out[i] = s
    return out


@njit(cache=True)
def mtv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Transposed matrix-vector product ``A.T @ x`` of (k, n) and (k,)."""
    k, n = A.shape
    out = np.zeros(n)
    for i in range(n):
        s = 0.0
        for m in range(k):
            s += A[m, i] * x[m]
        out[i] = s
    return out


@njit(cache=True)
def det3(A: np.ndarray) -> float:
    """Determinant of a (3, 3) matrix."""
    return (
        A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
        - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
        + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
    )


@njit(cache=True)
def solve3(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``A x = b`` for a (3, 3) ``A`` by Gaussian elimination with partial pivoting.

    Returns NaNs when ``A`` is singular, so that callers' finiteness checks catch it.
    """
    M = np.empty((3, 4))
    for i in range(3):
        for j in range(3):
            M[i, j] = A[i, j]
        M[i, 3] = b[i]
    for c in range(3):
        p = c
        for r in range(c + 1, 3):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if M[p, c] == 0.0:
            return np.full(3, np.nan)
        if p != c:
            for j in range(4):
                tmp = M[c, j]
                M[c, j] = M[p, j]
                M[p, j] = tmp
        for r in range(c + 1, 3):
            f = M[r, c] / M[c, c]
            for j in range(c, 4):
                M[r, j] -= f * M[c, j]
    x = np.empty(3)
    for i in range(2, -1, -1):
        s = M[i, 3]
        for j in range(i + 1, 3):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return x


@njit(cache=True)
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def norm(x: np.ndarray) -> float:
    """Euclidean norm of a vector (Frobenius norm of a flattened matrix)."""
    s = 0.0
    for v in x.ravel():
        s += v * v
    return np.sqrt(s)
