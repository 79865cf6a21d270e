"""An independent reference solver for the section problem: direct transcription.

Minimise int_0^H |E|^2 ds with E = a_E y'' + b_E y' + c_E y + P_E phi and subject to
g = a_g y'' + b_g y' + c_g y + P_g phi = 0, y(0) = y_s, y'(0) = v_s, on a uniform grid of
N intervals: y at the nodes are the unknowns, y' and y'' central differences at interior
nodes, the integral a trapezoid-like sum over interior nodes, the start velocity a
second-order one-sided difference. The equality-constrained least-squares problem is
solved through its sparse KKT system. The matrices may differ between segments
(piecewise-linear problems of the multi-segment controller): node j uses the segment that
contains it. Nothing here uses the Euler-Lagrange equations, Sylvester, or exponentials.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def direct_solve(
    problems,
    segment_s: float,
    y_s,
    v_s,
    n_intervals: int,
    terminal_weight_s: float = 0.0,
    n_outputs: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Solve the (piecewise) linear section problem on a grid.

    Args:
        problems: LinearisedProblem of each segment (one for the paper's method).
        segment_s: Length of each segment [s].
        y_s: Start deviation, shape (f,).
        v_s: Start velocity, shape (f,).
        n_intervals: Grid intervals N over the whole horizon.
        terminal_weight_s: Weight [s] of a terminal cost |E_r(H)|^2 (the first
            ``n_outputs`` rows of E, which depend on y only).
        n_outputs: Number of tracking rows l of E.

    Returns:
        (s nodes, y at the nodes of shape (N + 1, f)).
    """
    K = len(problems)
    H = K * segment_s
    N = n_intervals
    h = H / N
    f = problems[0].f
    p = problems[0].p
    s = np.linspace(0.0, H, N + 1)
    n_unk = (N + 1) * f

    def idx(j: int) -> slice:
        return slice(j * f, (j + 1) * f)

    rows_A, cols_A, vals_A, b_A = [], [], [], []
    rows_C, cols_C, vals_C, d_C = [], [], [], []
    r_a = r_c = 0
    for j in range(1, N):
        k = min(int(s[j] // segment_s), K - 1)
        pb = problems[k]
        sigma = s[j] - k * segment_s
        phi = pb.basis.values(sigma)
        w = np.sqrt(h)
        # y'' ~ (y_{j+1} - 2 y_j + y_{j-1}) / h^2, y' ~ (y_{j+1} - y_{j-1}) / (2 h)
        stencil = {
            j - 1: pb.alpha_E / h**2 - pb.beta_E / (2 * h),
            j: -2 * pb.alpha_E / h**2 + pb.gamma_E,
            j + 1: pb.alpha_E / h**2 + pb.beta_E / (2 * h),
        }
        nE = pb.alpha_E.shape[0]
        for jj, block in stencil.items():
            rr, cc = np.nonzero(block)
            rows_A += list(r_a + rr)
            cols_A += list(jj * f + cc)
            vals_A += list(w * block[rr, cc])
        b_A += list(-w * (pb.P_E @ phi))
        r_a += nE
        if p:
            gst = {
                j - 1: pb.alpha_g / h**2 - pb.beta_g / (2 * h),
                j: -2 * pb.alpha_g / h**2 + pb.gamma_g,
                j + 1: pb.alpha_g / h**2 + pb.beta_g / (2 * h),
            }
            for jj, block in gst.items():
                rr, cc = np.nonzero(block)
                rows_C += list(r_c + rr)
                cols_C += list(jj * f + cc)
                vals_C += list(block[rr, cc])
            d_C += list(-(pb.P_g @ phi))
            r_c += p
    if terminal_weight_s > 0:
        pb = problems[-1]
        w = np.sqrt(terminal_weight_s)
        block = w * pb.gamma_E[:n_outputs]
        rr, cc = np.nonzero(block)
        rows_A += list(r_a + rr)
        cols_A += list(N * f + cc)
        vals_A += list(block[rr, cc])
        b_A += list(-w * (pb.P_E[:n_outputs] @ pb.basis.values(segment_s)))
        r_a += n_outputs
    # y(0) = y_s; (-3 y0 + 4 y1 - y2) / (2h) = v_s
    for i in range(f):
        rows_C += [r_c + i]
        cols_C += [i]
        vals_C += [1.0]
    d_C += list(y_s)
    r_c += f
    for i in range(f):
        rows_C += [r_c + i] * 3
        cols_C += [i, f + i, 2 * f + i]
        vals_C += [-3 / (2 * h), 4 / (2 * h), -1 / (2 * h)]
    d_C += list(v_s)
    r_c += f
    A = sp.csr_matrix((vals_A, (rows_A, cols_A)), shape=(r_a, n_unk))
    C = sp.csr_matrix((vals_C, (rows_C, cols_C)), shape=(r_c, n_unk))
    # Augmented system (no normal equations, whose condition number would be squared):
    # r + A Y = b, A^T r - C^T lam = 0, C Y = d, solved for Y_s = Y / h^2 with
    # A_s = h^2 A and C_s = h^2 C, which keeps the entries of order one.
    scale = h**2
    A_s, C_s = A * scale, C * scale
    KKT = sp.bmat(
        [
            [sp.identity(r_a), A_s, None],
            [A_s.T, None, -C_s.T],
            [None, C_s, None],
        ],
        format="csc",
    )
    rhs = np.concatenate([np.array(b_A), np.zeros(n_unk), np.array(d_C)])
    sol = spla.spsolve(KKT, rhs)
    Y = sol[r_a : r_a + n_unk] * scale
    return s, Y.reshape(N + 1, f)


def direct_solve_torque_rate(
    problems,
    H_act: np.ndarray,
    w_tau: float,
    w_rate: float,
    n_outputs: int,
    segment_s: float,
    v_s,
    tau_s,
    n_intervals: int,
    state_rows=None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The torque-rate section problem on a grid, with the torque as an unknown.

    Minimise sum_j h (|E_x,j|^2 + w_tau^2 |tau_j|^2 + w_rate^2 |tau'_j|^2) (tau' by forward
    differences; E_x = b_E y' + c_E y + P_E phi on ``state_rows`` of E, default the first
    ``n_outputs``, y' by central differences) subject to the
    linearised equation of motion M y'' + D_v y' + D_q y - H tau + c = 0 at interior nodes,
    y(0) = 0, y'(0) = v_s, tau(0) = tau_s (central differences, as :func:`direct_solve`).

    Returns:
        (s nodes, y at the nodes (N + 1, f), tau at the nodes (N + 1, m)).
    """
    K = len(problems)
    N = n_intervals
    h = K * segment_s / N
    f, m = problems[0].f, H_act.shape[1]
    nu = f + m  # unknowns per node: y_j, tau_j
    s = np.linspace(0.0, K * segment_s, N + 1)
    n_unk = (N + 1) * nu
    rows_A, cols_A, vals_A, b_A = [], [], [], []
    rows_C, cols_C, vals_C, d_C = [], [], [], []
    r_a = r_c = 0
    kept = np.arange(n_outputs) if state_rows is None else np.asarray(state_rows)

    def put(rows, cols, vals, r0, c0, block):
        rr, cc = np.nonzero(block)
        rows += list(r0 + rr)
        cols += list(c0 + cc)
        vals += list(block[rr, cc])

    for j in range(1, N):
        k = min(int(s[j] // segment_s), K - 1)
        pb = problems[k]
        phi = pb.basis.values(s[j] - k * segment_s)
        w = np.sqrt(h)
        put(rows_A, cols_A, vals_A, r_a, j * nu, w * pb.gamma_E[kept])
        beta = w * pb.beta_E[kept] / (2 * h)
        put(rows_A, cols_A, vals_A, r_a, (j + 1) * nu, beta)
        put(rows_A, cols_A, vals_A, r_a, (j - 1) * nu, -beta)
        b_A += list(-w * (pb.P_E[kept] @ phi))
        r_a += kept.size
        put(rows_A, cols_A, vals_A, r_a, j * nu + f, w * w_tau * np.eye(m))
        b_A += [0.0] * m
        r_a += m
        M, Dv, Dq = pb.mass, pb.d_dv, pb.d_dq
        put(rows_C, cols_C, vals_C, r_c, (j - 1) * nu, M / h**2 - Dv / (2 * h))
        put(rows_C, cols_C, vals_C, r_c, j * nu, -2 * M / h**2 + Dq)
        put(rows_C, cols_C, vals_C, r_c, (j + 1) * nu, M / h**2 + Dv / (2 * h))
        put(rows_C, cols_C, vals_C, r_c, j * nu + f, -H_act)
        d_C += list(-pb.id_const)
        r_c += f
    # tau' by forward differences on every interval (central ones leave a checkerboard free)
    for j in range(N):
        w = np.sqrt(h) * w_rate / h
        put(rows_A, cols_A, vals_A, r_a, (j + 1) * nu + f, w * np.eye(m))
        put(rows_A, cols_A, vals_A, r_a, j * nu + f, -w * np.eye(m))
        b_A += [0.0] * m
        r_a += m
    put(rows_C, cols_C, vals_C, r_c, 0, np.eye(f))
    d_C += [0.0] * f
    r_c += f
    put(rows_C, cols_C, vals_C, r_c, 0, -3 / (2 * h) * np.eye(f))
    put(rows_C, cols_C, vals_C, r_c, nu, 4 / (2 * h) * np.eye(f))
    put(rows_C, cols_C, vals_C, r_c, 2 * nu, -1 / (2 * h) * np.eye(f))
    d_C += list(v_s)
    r_c += f
    put(rows_C, cols_C, vals_C, r_c, f, np.eye(m))
    d_C += list(tau_s)
    r_c += m
    A = sp.csr_matrix((vals_A, (rows_A, cols_A)), shape=(r_a, n_unk))
    C = sp.csr_matrix((vals_C, (rows_C, cols_C)), shape=(r_c, n_unk))
    KKT = sp.bmat([[sp.identity(r_a), A, None], [A.T, None, -C.T], [None, C, None]], format="csc")
    rhs = np.concatenate([np.array(b_A), np.zeros(n_unk), np.array(d_C)])
    X = spla.spsolve(KKT, rhs)[r_a : r_a + n_unk].reshape(N + 1, nu)
    return s, X[:, :f], X[:, f:]
