"""LAPACK routines that numba does not wrap, called from compiled code: the balancing
(``dgebal``), the real Schur form (``dgees``), its reordering (``dtrsen``), the
triangular Sylvester equation (``dtrsyl``) and the banded LU solve (``dgbsv``).

They are scipy's own LAPACK (``scipy.linalg.cython_lapack``, the library scipy's
``schur``, ``matrix_balance``, ``lapack.dtrsen``/``dtrsyl`` and ``solve_banded`` call),
bound by symbol name (``llvmlite.binding.add_symbol`` at import) as numba external
functions, so the kernels that call them can be cached: the compiled code names the
symbol, which every process binds again when it imports this module.

Fortran's convention: every argument by pointer, matrices column-major. The wrappers
below take and return C-ordered arrays and transpose at the boundary. Each returns
LAPACK's ``info`` (0: success).
"""

from __future__ import annotations

import numpy as np
from llvmlite import binding as llvm
from numba import types
from numba.extending import get_cython_function_address

from ...compiled import jit


def _bind(name: str, n_args: int):
    """The LAPACK routine ``name`` as a numba external function of ``n_args`` pointers."""
    symbol = f"predictive_control_lapack_{name}"
    llvm.add_symbol(symbol, get_cython_function_address("scipy.linalg.cython_lapack", name))
    return types.ExternalFunction(symbol, types.void(*([types.voidptr] * n_args)))


_dgebal = _bind("dgebal", 8)
_dgees = _bind("dgees", 15)
_dtrsen = _bind("dtrsen", 18)
_dtrsyl = _bind("dtrsyl", 13)
_dgbsv = _bind("dgbsv", 10)

SCHUR_WORK_PER_ROW = 64
"""dgees' workspace per row (its blocked Hessenberg reduction wants n times its block
size, 32, plus 2 n)."""


@jit
def balance_scaling(A):
    """D of LAPACK's balancing by scaling only (``dgebal`` job 'S': scipy's
    ``matrix_balance(A, permute=False, separate=True)``), shape (n,): D^-1 A D has rows
    and columns of comparable norms (powers of two: exact)."""
    n = A.shape[0]
    a = A.T.copy()  # column-major A (dgebal scales it in place)
    scale = np.empty(n)
    job = np.array([ord("S")], dtype=np.uint8)
    ints = np.array([n, n, 0, 0, 0], dtype=np.int32)  # n, lda, ilo, ihi, info
    _dgebal(job.ctypes, ints[0:].ctypes, a.ctypes, ints[1:].ctypes, ints[2:].ctypes,
            ints[3:].ctypes, scale.ctypes, ints[4:].ctypes)  # fmt: skip
    if ints[4] != 0:
        scale[:] = 1.0
    return scale


@jit
def real_schur(A):
    """The real Schur form A = Q T Q^T (``dgees``, unsorted: scipy's ``schur(A, 'real')``).

    Returns:
        (T (n, n) upper quasi-triangular, Q (n, n) orthogonal, both column-major, i.e.
        F-ordered views; info).
    """
    n = A.shape[0]
    t = A.T.copy()
    q = np.empty((n, n))
    wr, wi = np.empty(n), np.empty(n)
    lwork = SCHUR_WORK_PER_ROW * n
    work = np.empty(lwork)
    bwork = np.zeros(n, dtype=np.int32)
    ints = np.array([n, n, 0, n, lwork, 0], dtype=np.int32)  # n, lda, sdim, ldvs, lwork, info
    chars = np.array([ord("V"), ord("N")], dtype=np.uint8)  # Schur vectors, no sorting
    _dgees(chars[0:].ctypes, chars[1:].ctypes, bwork.ctypes, ints[0:].ctypes, t.ctypes,
           ints[1:].ctypes, ints[2:].ctypes, wr.ctypes, wi.ctypes, q.ctypes, ints[3:].ctypes,
           work.ctypes, ints[4:].ctypes, bwork.ctypes, ints[5:].ctypes)  # fmt: skip
    return t.T, q.T, ints[5]


@jit
def reorder_schur(T, Q, select):
    """Move the selected eigenvalues to the leading block of the Schur form (``dtrsen``,
    job 'N', Schur vectors updated), in place on T and Q as :func:`real_schur` returns
    them (column-major).

    Args:
        T, Q: Schur form and vectors (F-ordered, overwritten).
        select: (n,) int32, 1 for the eigenvalues wanted first (a 2x2 block's pair moves
            together when either is selected).

    Returns:
        (sdim: the leading block's size, info: 1 when two eigenvalues were too close to
        swap, T and Q then partly reordered).
    """
    n = T.shape[0]
    t, q = T.T, Q.T  # (C-ordered views of the same memory)
    wr, wi = np.empty(n), np.empty(n)
    s_sep = np.zeros(2)
    work = np.empty(max(n, 1))
    iwork = np.zeros(1, dtype=np.int32)
    ints = np.array([n, n, n, 0, n, 1, 0], dtype=np.int32)  # n, ldt, ldq, m, lwork, liwork, info
    chars = np.array([ord("N"), ord("V")], dtype=np.uint8)
    _dtrsen(chars[0:].ctypes, chars[1:].ctypes, select.ctypes, ints[0:].ctypes, t.ctypes,
            ints[1:].ctypes, q.ctypes, ints[2:].ctypes, wr.ctypes, wi.ctypes, ints[3:].ctypes,
            s_sep[0:].ctypes, s_sep[1:].ctypes, work.ctypes, ints[4:].ctypes, iwork.ctypes,
            ints[5:].ctypes, ints[6:].ctypes)  # fmt: skip
    return ints[3], ints[6]


@jit
def sylvester_triangular(S11, S22, C):
    """Y with S11 Y - Y S22 = C for upper quasi-triangular S11 (m, m) and S22 (k, k)
    (``dtrsyl``, isgn = -1), shape (m, k); and info (1: eigenvalues of S11 and S22 close,
    Y from perturbed values)."""
    m, k = S11.shape[0], S22.shape[0]
    a, b = S11.T.copy(), S22.T.copy()
    c = C.T.copy()
    scale = np.ones(1)
    ints = np.array([-1, m, k, max(m, 1), max(k, 1), max(m, 1), 0], dtype=np.int32)
    chars = np.array([ord("N"), ord("N")], dtype=np.uint8)
    _dtrsyl(chars[0:].ctypes, chars[1:].ctypes, ints[0:].ctypes, ints[1:].ctypes,
            ints[2:].ctypes, a.ctypes, ints[3:].ctypes, b.ctypes, ints[4:].ctypes, c.ctypes,
            ints[5:].ctypes, scale.ctypes, ints[6:].ctypes)  # fmt: skip
    return c.T / scale[0], ints[6]


@jit
def solve_band(band, kl, ku, b):
    """x with A x = b, A of lower / upper bandwidths kl, ku given in LAPACK's band storage
    without the fill rows (``band[ku + i - j, j] = A[i, j]``, shape (kl + ku + 1, n): as
    scipy's ``solve_banded``), by ``dgbsv`` (banded LU with partial pivoting).

    Returns:
        (x (n,), info: > 0 when U is exactly singular).
    """
    n = band.shape[1]
    ldab = 2 * kl + ku + 1
    ab = np.zeros((n, ldab))  # column-major (ldab, n): column j is row j here
    for j in range(n):
        for d in range(kl + ku + 1):
            ab[j, kl + d] = band[d, j]
    x = b.copy()
    ipiv = np.empty(max(n, 1), dtype=np.int32)
    ints = np.array([n, kl, ku, 1, ldab, max(n, 1), 0], dtype=np.int32)
    _dgbsv(ints[0:].ctypes, ints[1:].ctypes, ints[2:].ctypes, ints[3:].ctypes, ab.ctypes,
           ints[4:].ctypes, ipiv.ctypes, x.ctypes, ints[5:].ctypes, ints[6:].ctypes)  # fmt: skip
    return x, ints[6]


def warm_up() -> None:
    """Load (the first time: compile) the wrappers on a small matrix."""
    A = np.array([[1.0, 2.0, 0.0], [0.5, -3.0, 1.0], [0.0, 1.0, 4.0]])
    balance_scaling(A)
    T, Q, _ = real_schur(A)
    reorder_schur(T, Q, np.array([0, 1, 0], dtype=np.int32))
    sylvester_triangular(np.ascontiguousarray(T[:1, :1]), np.ascontiguousarray(T[1:, 1:]),
                         np.ascontiguousarray(T[:1, 1:]))  # fmt: skip
    band = np.array([[0.0, 1.0, 2.0], [4.0, 5.0, 6.0], [1.0, 1.0, 0.0]])
    solve_band(band, 1, 1, np.ones(3))
