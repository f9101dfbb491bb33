"""MRAC of Section 4: least-squares estimator (Eqs. 4-6) and the RST
controller from the Diophantine equation for ``G_big = G_f G_p``.

Estimator
------------------------
The integrator of ``G_p`` is known, so ``A(p) y = b u`` with
``A(s) = s^3 + a1 s^2 + a2 s`` is linear in ``theta = [a1, a2, b]``. Both
sides are filtered by a fixed, stable, *monic* third-order
``Lambda(s) = (s + lambda_1)(s^2 + a1_0 s + a2_0)`` (``a1_0, a2_0`` the
design's nominal values, ``lambda_1 = 2 pi`` rad/s by default):

    z = p^3/Lambda y = [-p^2/Lambda y, -p/Lambda y, 1/Lambda u] . theta = phi^T theta.

Because ``Lambda`` is monic of the same degree as ``A``, ``z`` and the
equation error ``e = z - phi^T theta_hat`` are in metres; with ``Lambda``
equal to the estimated denominator (up to the integrator, replaced by
``s + lambda_1``) ``e`` is the output-prediction error
``(A_hat/Lambda)(y - y_hat)``, so the supervisor's thresholds ``e1, e2``
(Sec. 6.1) are in metres of relative position.

Normalization: ``theta = theta_s * th`` with ``theta_s`` the nominal
``[a1, a2, b]`` and signals divided by ``y_s`` (``SimSettings.lse_scale_m``,
1e-4 m): the estimator runs on ``th`` (order 1) and ``phi_n = phi theta_s /
y_s`` (order 1 for ~1 m/s^2 base motion); ``P(0) = p0 I`` is in these units.

Normalized least squares (``[mrac] normalization_s`` = kappa, Ioannou & Sun
Sec. 4.3.6): Eqs. 4 and 6 with the data term divided by
``m^2 = 1 + kappa phi^T P phi``,

    th' = P phi e / m^2,    P' = alpha P - P phi phi^T P / m^2 - (alpha/p_max) P^2,

so that the adaptation rate along ``phi`` (``phi^T P phi / m^2``, 1/s) never
exceeds ``1/kappa``. Without it (``kappa = 0``, plain Eqs. 4-6) the rate is
``phi^T P phi`` ~ ``p0 |phi_n|^2`` (~1e6 /s for ``p0 = 100``, ``|phi_n| ~ 60``), ``h phi^T P phi >> 1``:
the sampled estimator is deadbeat (it fits every sample exactly). The
``-(alpha/p_max) P^2`` term is bounded-gain forgetting, ``P <= p_max I``
(``p_max = p0``): a wind-up guard along directions the signal does not excite.

Sampling: with ``phi, z, m`` held over a step the data part integrates
EXACTLY in information form, ``d/dt P^-1 = phi phi^T / m^2`` and
``d/dt (P^-1 th) = phi z / m^2``:

    g = h / m^2,   P' = P - g P phi phi^T P / (1 + g phi^T P phi),
    th+ = th + g P phi e / (1 + g phi^T P phi),   P+ = e^{alpha h} P' - h (alpha/p_max) P'^2,

unconditionally positive definite; the posterior error along ``phi`` is
``e+ = e / (1 + g phi^T P phi)``: same sign as ``e``, never overshoots, and
shrinks by at most the factor ``1/(1 + h/kappa)`` per step.

Why a large ``p0`` (1e4 in designs/zhang2005.toml): below the plant's 55 Hz
resonance ``z = p^3/Lambda y`` is ~3 % of the regressor entries, and the
direction ``theta -> c theta`` changes the prediction only by ``(1 - c) z``:
it is excited ~1e-3 as strongly as the others. ``P(0) = p0 I`` is the prior's
inverse weight; with ``p0 = 100`` the data need tens of seconds to outweigh it
along ``c theta``. With the large ``p0`` the normalization is what keeps the strong directions
from being deadbeat.

Covariance resetting (``[mrac] covariance_reset``): ``P <- p0 I`` on the step
:func:`~workbench.sim.supervisor.jump_detected` fires (e_max crosses e2 right
after a converged window). After a plant jump, forgetting alone mixes pre- and
post-jump data for ~1/alpha = 5 s and their least-squares compromise is
``theta_hat -> c theta`` with ``c << 1`` (``phi^T theta ~ 0`` fits both data
sets to within ``z``).

Parameter projection (``[mrac] projection``): "none" (the paper):
``b_hat`` near 0 is handled by the Diophantine guard below (the RST update is
frozen, the supervisor forced to H-infinity). "box": after every LSE step the
estimate is replaced by its projection onto the plant box ``[mrac] theta_box``
(default: the ``[tuning]`` a1/a2/b ranges) in the metric of the covariance,
``argmin_{theta in box} (theta - theta_hat)^T P^-1 (theta - theta_hat)``
(:func:`project_box`, exact). Along the weakly excited direction ``theta -> c theta``
``P`` is large, so an estimate collapsed towards ``c theta`` after a jump is
moved back mostly along that direction, not coordinate-wise as plain clipping
would. With a box whose b range excludes 0 the ``b_min_fraction`` guard never
trips (it is kept for the condition-number test).

RST controller
--------------
``G_big = G_f G_p = B/A`` with ``A = s (s^2 + a1 s + a2) den(G_f)`` (degree 4)
and ``B = num(G_f) b``. The control law (Fig. 6) is
``R u = T r - S y_f`` with ``y_f = G_f y``. ``R`` monic of degree 3, ``S`` of
degree 3 and ``A R + B S = A_m A_o`` with ``A_o = den(G_f)`` (degree 1): the
observer polynomial cancels ``G_f``'s pole so that the closed loop from the
reference to the *true* position ``x_r`` is exactly ``G_m`` (Eq. 9) when
``T = B_m / (b num(G_f)/gain...)``: precisely ``T = B_m A_o/(B ...)`` reduces
to ``T = B_m / b`` (degree 2). See :func:`rst_solve`.

Guards (documented): the Diophantine equation is ill-posed
when ``b_hat -> 0`` (the Sylvester matrix is singular in ``b``). If
``b_hat < b_min_fraction * b_nominal`` or ``b_hat`` changes sign, or the
Sylvester matrix's condition number exceeds ``1e12``, or any estimate is not
finite, the RST update is frozen (previous controller kept) and
``guard_ok = 0`` forces the supervisor to the H-infinity controller.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from workbench.sim.linear import DiscreteLTI, expm_small, zoh
from workbench.sim.plant import plant_class
from workbench.sim.rst import W0, big_polynomials, polymul, rst_blocks, rst_solve, rst_structure

__all__ = ["W0", "lambda_poly", "lambda_companion", "regressor_filters", "box_inside", "BOX_EPS", "disturbance_filter",
           "disturbance_regression", "regressor", "regressor_advance", "lse_step", "project_box",
           "project_segment", "rst_robust", "rst_solve", "rst_blocks", "rst_linear_map", "rst_from_map",
           "polymul", "closed_loop_polys", "ccf", "design_polynomials"]


# ---------------------------------------------------------------------------
# estimator
# ---------------------------------------------------------------------------
def lambda_poly(design, lambda_1=2 * math.pi):
    """Regressor filter ``Lambda(s)`` (monic, of the plant's order ``n``, coefficients high
    first): the nominal ``A_p`` with each free integrator's ``s`` replaced by ``s + lambda_1``
    (the paper: ``(s + lambda_1)(s^2 + a1_0 s + a2_0)``)."""
    pc = plant_class(design.plant)
    th = pc.coefficients(design.plant.theta)
    na = pc.n - pc.n_int
    lam = np.concatenate([[1.0], th[:na]])
    for _ in range(pc.n_int):
        lam = np.polymul([1.0, lambda_1], lam)
    return lam


def lambda_companion(design, n, h, lambda_1=2 * math.pi):
    """``(low, A, B, Phi, Gam)``: the state of ``1/Lambda`` (order ``n``) in controllable canonical
    form, ``xi = [1, p, .., p^(n-1)]/Lambda`` of its input, and its ZOH at step ``h``; ``low`` =
    ``l_0 .. l_(n-1)``, Lambda's coefficients of ``p^0 ..`` (the regressor filters of ``y``, ``u``
    and of a measured disturbance share it)."""
    low = lambda_poly(design, lambda_1)[1:][::-1]
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -low
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    Phi, Gam = zoh(A, B, h)
    return low, A, B, Phi, Gam


def regressor_filters(design, h, lambda_1=2 * math.pi):
    """Discretized filter banks ``(Fy, Fu)`` of order ``n`` (the plant's).

    ``Fy``: input ``y``, state ``xi = [1, p, .., p^(n-1)]/Lambda y`` (controllable canonical
    form), outputs ``[p^(n-1)/Lambda y, .., p^(n_int)/Lambda y, p^n/Lambda y]`` (one per
    estimated denominator coefficient, then ``z``). ``Fu``: input ``u``, outputs
    ``[p^m/Lambda u, .., 1/Lambda u]`` (one per numerator coefficient).
    """
    pc = plant_class(design.plant)
    n, na, m = pc.n, pc.n - pc.n_int, pc.m
    low, A, B, Phi, Gam = lambda_companion(design, n, h, lambda_1)
    # first-order hold for the sampled (continuous) y: the interval [t_{k-1}, t_k]
    # is integrated with y linear between y[k-1] and y[k] (both known at t_k);
    # u is truly piecewise constant (ZOH exact). Gam1 = int_0^h e^{A(h-s)} B s/h ds.
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n:n + 1], M[n, n + 1] = A * h, B * h, 1.0
    E = expm_small(M)
    Gam1 = E[:n, n + 1:n + 2]
    Cy = np.zeros((na + 1, n))
    for i in range(na):
        Cy[i, n - 1 - i] = 1.0
    Cy[na, :] = -low                                    # p^n/Lambda = 1 - (l_(n-1) p^(n-1) + .. + l_0)/Lambda
    Dy = np.zeros((na + 1, 1))
    Dy[na, 0] = 1.0
    Cu = np.zeros((m + 1, n))
    for j in range(m + 1):
        Cu[j, m - j] = 1.0
    Du = np.zeros((m + 1, 1))
    Fy = DiscreteLTI(Phi, Gam, Cy, Dy)
    Fy.B1 = Gam1                        # FOH ramp term (see above)
    return Fy, DiscreteLTI(Phi, Gam, Cu, Du)


def disturbance_filter(design, h, lambda_1=2 * math.pi):
    """The filter bank of a measured disturbance ``w`` (a ``[plant.model]`` with ``B_d``), or None:
    input ``w`` (held over the step, as the simulated plant sees it), the state of ``1/Lambda``
    as in :func:`regressor_filters`, outputs ``[p^(m_w)/Lambda w, .., 1/Lambda w]``. The first
    multiplies ``B_d``'s known leading coefficient and moves to the known side of the regression,
    ``z = p^n/Lambda y - d_0 p^(m_w)/Lambda w``; the others are regressors of ``d_1 .. d_(m_w)``:

        A_p y = B_p u + B_d w   =>   z = phi^T [c; g; d].
    """
    pc = plant_class(design.plant)
    if pc.model is None or not pc.model.has_disturbance:
        return None
    n, mw = pc.n, pc.m_w
    _, _, _, Phi, Gam = lambda_companion(design, n, h, lambda_1)
    Cw = np.zeros((mw + 1, n))
    for j in range(mw + 1):
        Cw[j, mw - j] = 1.0
    return DiscreteLTI(Phi, Gam, Cw, np.zeros((mw + 1, 1)))


def disturbance_regression(z, phi, xw, Fw, lead, ops):
    """``(z, phi)`` of :func:`regressor` with the measured disturbance's terms (its filter state
    ``xw``; ``lead`` = ``B_d``'s known leading coefficient), :func:`disturbance_filter`."""
    ow = ops.mv(Fw.C, xw)
    k = Fw.C.shape[0]
    return z - lead * ow[0:1], list(phi) + [ow[j:j + 1] for j in range(1, k)]


def regressor_advance(xy, xu, y_prev, y, u_prev, Fy, Fu, ops):
    """Filter states at ``t_k`` from those at ``t_{k-1}`` (FOH in y, ZOH in u)."""
    xy_k = ops.mv(Fy.A, xy) + ops.mv(Fy.B, y_prev) + ops.mv(Fy.B1, y - y_prev)
    xu_k = ops.mv(Fu.A, xu) + ops.mv(Fu.B, u_prev)
    return xy_k, xu_k


def regressor(xy, xu, y, Fy, Fu, ops):
    """``(z, phi)`` of the filtered regression (rows ``(1, B)``; ``phi`` a list of
    ``n - n_int + m + 1`` rows)."""
    oy = ops.mv(Fy.C, xy) + ops.mv(Fy.D, y)
    ou = ops.mv(Fu.C, xu)
    na, nb = Fy.C.shape[0] - 1, Fu.C.shape[0]
    z = oy[na:na + 1]
    phi = [-oy[i:i + 1] for i in range(na)] + [ou[j:j + 1] for j in range(nb)]
    return z, phi


def lse_step(th, P, z, phi, p, ops):
    """One step of Eqs. 4-6 (information form, normalized units).

    Parameters
    ----------
    th : (k, B) normalized estimates ``theta_hat / theta_s`` (``k = len(theta_s)``).
    P : (k^2, B) covariance, row-major k x k.
    z, phi : regression (metres); ``phi`` a list of three ``(1, B)`` rows.
    p : dict with ``theta_s`` (3 floats), ``y_s``, ``h``, ``alpha``, ``p_max``,
        ``freeze`` (indicator, 1 = hold the estimator, e.g. during a sensor fault).

    Returns
    -------
    th_next, P_next, e : the identification error ``e`` (Eq. 5) in metres.
    """
    h, ys = p["h"], p["y_s"]
    k = len(p["theta_s"])
    ph = [phi[i] * (p["theta_s"][i] / ys) for i in range(k)]
    zn = z / ys
    thr = [th[i:i + 1] for i in range(k)]
    en = zn - _sum([ph[i] * thr[i] for i in range(k)])                      # Eq. 5
    Pm = [[P[k * i + j:k * i + j + 1] for j in range(k)] for i in range(k)]
    Pphi = [_sum([Pm[i][j] * ph[j] for j in range(k)]) for i in range(k)]
    q = _sum([ph[i] * Pphi[i] for i in range(k)])                           # phi^T P phi (1/s)
    # normalization m^2 = 1 + kappa phi^T P phi: the adaptation rate phi^T P phi / m^2 <= 1/kappa
    g = h / (1.0 + p.get("kappa", 0.0) * q)                                 # h / m^2
    s = 1.0 + g * q
    keep = 1.0 - p["freeze"]
    # Eq. 6 (information form): P' = P - g P phi phi^T P / (1 + g phi^T P phi)
    Pn = [[Pm[i][j] - keep * g * Pphi[i] * Pphi[j] / s for j in range(k)] for i in range(k)]
    # Eq. 4 with P': th+ = th + g P' phi e  (= g P phi e / s)
    thn = [thr[i] + keep * g * Pphi[i] * en / s for i in range(k)]
    grow = math.exp(p["alpha"] * h)
    # bounded-gain forgetting: P' <- e^{alpha h} P' - h (alpha/p_max) P'^2, i.e.
    # Eq. 6 plus -(alpha/p_max) P^2, so that P <= p_max I in every direction
    # (plain forgetting winds P up along weakly excited directions, e.g. theta -> c theta
    # under a single sine, and a later plant jump then throws theta_hat along them)
    beta = p["alpha"] / p["p_max"]
    P2 = [[_sum([Pn[i][m] * Pn[m][j] for m in range(k)]) for j in range(k)] for i in range(k)]
    Pnext = ops.vcat([(Pn[i][j] * grow - h * beta * P2[i][j]) * keep + Pm[i][j] * (1.0 - keep)
                      for i in range(k) for j in range(k)])
    return ops.vcat(thn), Pnext, en * ys


def _sum(terms):
    """Left-to-right sum (the order of the paper-plant's explicit sums: same numbers)."""
    acc = terms[0]
    for t in terms[1:]:
        acc = acc + t
    return acc


def _inv2(a, b, c, d):
    """Inverse of [[a, b], [c, d]] as nested lists."""
    det = a * d - b * c
    return [[d / det, -b / det], [-c / det, a / det]]


BOX_EPS = 1e-12       # the box of project_box / box_inside, widened by this (normalized units)


def project_box(th, P, lo, hi, ops):
    """P-weighted projection of the estimate onto a box (generic over ``ops``).

    ``argmin_{lo <= t <= hi} (t - th)^T P^-1 (t - th)`` for each column, exact:
    the 26 active sets (each coordinate free, at its lower or at its upper
    bound, not all free) are enumerated. For active set ``A`` (coordinates at
    bounds ``c_A``, ``d_A = c_A - th_A``) and free set ``F`` the restricted
    minimizer is ``t_F = th_F + P_FA P_AA^-1 d_A`` (conditioning of a Gaussian:
    no inverse of the possibly ill-conditioned ``P`` itself, only of ``P_AA``) with
    cost ``d_A^T P_AA^-1 d_A``; the optimum is the cheapest candidate whose
    ``t_F`` lies in the box (the optimum's own active set gives a feasible
    candidate, every feasible candidate is a point of the box). Inside the box
    ``th`` is returned unchanged. Fixed operation count: the same expression
    in numpy and casadi (the smooth op set blends the comparisons; the cost
    comparison is scale-free, ``J_c / (J_c + J_best) < 1/2``).

    Parameters
    ----------
    th : (3, B) estimates; P : (9, B) row-major covariance (same units);
    lo, hi : 3 floats each (same units).
    """
    if len(lo) != 3:
        return _project_box_general(th, P, lo, hi, ops)
    t = [th[i:i + 1] for i in range(3)]
    Pm = [[P[3 * i + j:3 * i + j + 1] for j in range(3)] for i in range(3)]
    eps = BOX_EPS

    def in_box(v, i):
        return ops.lt(lo[i] - eps, v) * ops.lt(v, hi[i] + eps)

    inside = box_inside(th, lo, hi, ops)
    zero = 0.0 * t[0]
    best = list(t)
    bestJ = ops.where(inside, zero, zero + 1e300)
    # 3x3 inverse (adjugate) for the corner candidates
    a = Pm
    c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1]
    c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2]
    c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0]
    det = a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02
    inv3 = [[c00, a[0][2] * a[2][1] - a[0][1] * a[2][2], a[0][1] * a[1][2] - a[0][2] * a[1][1]],
            [c01, a[0][0] * a[2][2] - a[0][2] * a[2][0], a[0][2] * a[1][0] - a[0][0] * a[1][2]],
            [c02, a[0][1] * a[2][0] - a[0][0] * a[2][1], a[0][0] * a[1][1] - a[0][1] * a[1][0]]]
    inv3 = [[inv3[i][j] / det for j in range(3)] for i in range(3)]
    invs = {}
    for A in ((0,), (1,), (2,), (0, 1), (0, 2), (1, 2), (0, 1, 2)):
        if len(A) == 1:
            invs[A] = [[1.0 / Pm[A[0]][A[0]]]]
        elif len(A) == 2:
            i, j = A
            invs[A] = _inv2(Pm[i][i], Pm[i][j], Pm[j][i], Pm[j][j])
        else:
            invs[A] = inv3
        Ainv = invs[A]
        F = [f for f in range(3) if f not in A]
        for bnds in itertools.product(*[(lo[i], hi[i]) for i in A]):
            d = [bnds[k] - t[i] for k, i in enumerate(A)]
            v = [sum(Ainv[k][m] * d[m] for m in range(len(A))) for k in range(len(A))]      # P_AA^-1 d_A
            J = sum(d[k] * v[k] for k in range(len(A)))
            cand = [None] * 3
            feas = 1.0
            for k, i in enumerate(A):
                cand[i] = zero + bnds[k]
            for f in F:
                cand[f] = t[f] + sum(Pm[f][i] * v[k] for k, i in enumerate(A))
                feas = feas * in_box(cand[f], f)
            take = feas * ops.lt((J + 1e-300) / (J + bestJ + 2e-300), 0.5)
            best = [ops.where(take, cand[i], best[i]) for i in range(3)]
            bestJ = ops.where(take, J, bestJ)
    # inside the box the estimate itself, whatever a candidate's rounding (a cost J within
    # [-2e-300, -1e-300) would pass the cost test against bestJ = 0): the compiled step skips the
    # candidates of a group of scenarios all inside (sim/codegen.py), which this makes exact
    return ops.vcat([ops.where(inside, t[i], best[i]) for i in range(3)])


def box_inside(th, lo, hi, ops):
    """Indicator (1 / 0 per column) of estimates ``th`` (k, B) strictly inside the box ``lo < th < hi``
    widened by :data:`BOX_EPS`, where :func:`project_box` returns ``th`` itself."""
    out = 1.0
    for i in range(len(lo)):
        v = th[i:i + 1]
        out = out * (ops.lt(lo[i] - BOX_EPS, v) * ops.lt(v, hi[i] + BOX_EPS))
    return out


def project_segment(th, P, a, v, q_lo, q_hi, ops):
    """P-weighted projection of the estimate onto a segment ``a + v q``, ``q_lo <= q <= q_hi``
    (normalized units; ``[mrac] projection = "physical"``: the image of a one-parameter plant
    box, :meth:`~workbench.sim.plant.PlantClass.segment`):

        q* = clip(w^T (th - a) / (w^T v), q_lo, q_hi),   P w = v,

    the minimizer of ``(t - th)^T P^-1 (t - th)`` over the segment (a convex quadratic in the one
    number ``q``, clipped to its interval), i.e. the estimate conditioned on the plant family. One
    linear solve with ``P`` (Gaussian elimination without pivoting, :func:`_spd_solve`) instead of
    the ``3^k - 1`` active sets of :func:`project_box`: 9 coefficients cost ~300 operations, not
    ~20 000 candidate solves. Every step's estimate is then a plant of the family.

    Parameters
    ----------
    th : (k, B); P : (k^2, B) row-major covariance; a, v : k floats; q_lo < q_hi.
    """
    k = len(a)
    t = [th[i:i + 1] for i in range(k)]
    Pm = [[P[k * i + j:k * i + j + 1] for j in range(k)] for i in range(k)]
    w = _spd_solve(Pm, list(v))
    num = _sum([w[i] * (t[i] - a[i]) for i in range(k)])
    den = _sum([w[i] * v[i] for i in range(k)])
    q = ops.sat(num / den, q_lo, q_hi)
    return ops.vcat([a[i] + v[i] * q for i in range(k)])


def _spd_solve(a, b):
    """``x`` with ``a x = b`` for a small symmetric positive definite ``a`` (nested lists),
    Gaussian elimination without pivoting (the pivots are Schur complements' diagonals, all
    positive); generic over the op sets."""
    k = len(a)
    w = [list(a[i]) + [b[i]] for i in range(k)]
    for c in range(k):
        for r in range(c + 1, k):
            f = w[r][c] / w[c][c]
            w[r] = [w[r][j] - f * w[c][j] if j > c else w[r][j] for j in range(k + 1)]
    x = [None] * k
    for r in range(k - 1, -1, -1):
        acc = w[r][k]
        for j in range(r + 1, k):
            acc = acc - w[r][j] * x[j]
        x[r] = acc / w[r][r]
    return x


def _spd_inverse(a):
    """Inverse of a small symmetric positive definite matrix (nested lists of entries) by
    Gauss-Jordan elimination without pivoting (stable for SPD: the pivots are the Schur
    complements' diagonals, all positive); generic over the op sets."""
    k = len(a)
    w = [list(a[i]) + [1.0 if i == j else 0.0 for j in range(k)] for i in range(k)]
    for c in range(k):
        piv = w[c][c]
        w[c] = [v / piv for v in w[c]]
        for r in range(k):
            if r != c:
                f = w[r][c]
                w[r] = [w[r][j] - f * w[c][j] for j in range(2 * k)]
    return [row[k:] for row in w]


def _project_box_general(th, P, lo, hi, ops):
    """:func:`project_box` for any number ``k`` of parameters: the ``3^k - 1`` active sets
    enumerated the same way (``P_AA^-1`` by :func:`_spd_inverse`)."""
    k = len(lo)
    t = [th[i:i + 1] for i in range(k)]
    Pm = [[P[k * i + j:k * i + j + 1] for j in range(k)] for i in range(k)]
    eps = BOX_EPS

    def in_box(v, i):
        return ops.lt(lo[i] - eps, v) * ops.lt(v, hi[i] + eps)

    inside = box_inside(th, lo, hi, ops)
    zero = 0.0 * t[0]
    best = list(t)
    bestJ = ops.where(inside, zero, zero + 1e300)
    for size in range(1, k + 1):
        for A in itertools.combinations(range(k), size):
            Ainv = _spd_inverse([[Pm[i][j] for j in A] for i in A])
            F = [f for f in range(k) if f not in A]
            for bnds in itertools.product(*[(lo[i], hi[i]) for i in A]):
                d = [bnds[q] - t[i] for q, i in enumerate(A)]
                v = [_sum([Ainv[q][r] * d[r] for r in range(size)]) for q in range(size)]
                J = _sum([d[q] * v[q] for q in range(size)])
                cand = [None] * k
                feas = 1.0
                for q, i in enumerate(A):
                    cand[i] = zero + bnds[q]
                for f in F:
                    cand[f] = t[f] + _sum([Pm[f][i] * v[q] for q, i in enumerate(A)])
                    feas = feas * in_box(cand[f], f)
                take = feas * ops.lt((J + 1e-300) / (J + bestJ + 2e-300), 0.5)
                best = [ops.where(take, cand[i], best[i]) for i in range(k)]
                bestJ = ops.where(take, J, bestJ)
    return ops.vcat([ops.where(inside, t[i], best[i]) for i in range(k)])      # (project_box)


# ---------------------------------------------------------------------------
# RST: the Diophantine solve and the ZOH blocks are workbench.sim.rst (one definition for
# numpy and the compiled simulator); here the numpy tools around them (robust check, the
# linear map in G_m of the relaxed tuning model, closed-loop polynomials for tests)
# ---------------------------------------------------------------------------
def design_polynomials(design):
    """The design's fixed RST polynomials (coefficients high first).

    Returns
    -------
    (num(G_f), den(G_f), A_m, B_m)
        ``den(G_f)`` is also the observer polynomial ``A_o``; ``A_m`` and ``B_m``
        are the denominator and numerator of the reference model ``G_m`` (Eq. 9).
    """
    st = rst_structure(design)
    return (np.array(st.gnum), np.array(st.gden), np.array(st.Am), np.array(st.Bm))


def _big_arrays(theta, design):
    """``A`` (B, n_A + 1) and ``B`` (B, deg B + 1) of ``G_big`` per row of ``theta``."""
    st = rst_structure(design)
    th = np.atleast_2d(np.asarray(theta, float))
    A, Bg = big_polynomials([th[:, i] for i in range(st.n_theta)], st)
    nb = th.shape[0]
    return (np.stack([np.broadcast_to(np.asarray(a, float), (nb,)) for a in A], axis=1),
            np.stack([np.broadcast_to(np.asarray(b, float), (nb,)) for b in Bg], axis=1))


def _sylvester(th, design):
    """The Sylvester matrix of :func:`~workbench.sim.rst.rst_design` (``(B, N, N)``, numpy),
    ``rhs0 = -(A s^n_R)[1:]`` (the right-hand side is ``rhs0 + (A_m A_o)[1:]``) and the sign/size
    guard."""
    st = rst_structure(design)
    A, Bg = _big_arrays(th, design)
    nb, N, nR, nA = th.shape[0], st.n_Ac, st.n_R, st.n_A

    def shifted(poly, m):               # poly * s^m as N + 1 coefficients (s^N .. s^0)
        out = np.zeros((nb, N + 1))
        out[:, N + 1 - poly.shape[1] - m:N + 1 - m] = poly
        return out

    M = np.zeros((nb, N + 1, N))
    for i in range(nR):
        M[:, :, i] = shifted(A, nR - 1 - i)
    for j in range(nA):
        M[:, :, nR + j] = shifted(Bg, nA - 1 - j)
    b0 = th[:, st.i_b0]
    ok = np.all(np.isfinite(th), axis=1) & (np.sign(b0) == np.sign(st.b0_nom)) & (np.abs(b0) >= st.b_min)
    return M[:, 1:, :], -shifted(A, nR)[:, 1:], ok


def rst_robust(R, S, theta_hat, design, box, n_grid=7, margin=0.2):
    """Robust-stability check of RST controllers (``[supervisor] robust_check``).

    Below the plant's resonance only the DC gain is identifiable, so the estimate is
    least certain along ``theta -> c theta`` (module docstring). Each row's RST
    (solved at ``theta_hat``) is checked against the plants ``c theta_hat`` for
    ``n_grid`` values of ``c`` spanning the segment of that line inside ``box``
    (one ``(lo, hi)`` per parameter, absolute, or one such box per row, ``(B, n_theta, 2)``;
    c = 1 always included): the continuous
    closed-loop polynomial ``A_big(c theta) R + B_big(c theta) S`` must have all roots in
    ``Re s < -margin`` (rad/s; the nominal closed loop ``A_m A_o`` has its slowest pole at -1).

    Returns
    -------
    ok : (B,) bool
    """
    th = np.atleast_2d(np.asarray(theta_hat, float))
    nb, nt = th.shape
    bx = np.asarray(box, float)
    bx = bx if bx.ndim == 3 else bx[None, :, :]         # one box for every row, or one per row
    with np.errstate(divide="ignore", invalid="ignore"):
        r1, r2 = bx[:, :, 0] / th, bx[:, :, 1] / th
    clo = np.max(np.minimum(r1, r2), axis=1)
    chi = np.min(np.maximum(r1, r2), axis=1)
    clo, chi = np.minimum(clo, 1.0), np.maximum(chi, 1.0)          # outside the box: still check c = 1
    cs = np.concatenate([clo[:, None] + (chi - clo)[:, None] * np.linspace(0, 1, n_grid)[None, :],
                         np.ones((nb, 1))], axis=1)                 # (B, n)
    thc = (cs[:, :, None] * th[:, None, :]).reshape(-1, nt)
    A, Bg = _big_arrays(thc, design)
    Rr = np.repeat(np.asarray(R, float), cs.shape[1], axis=0)
    Sr = np.repeat(np.asarray(S, float), cs.shape[1], axis=0)
    deg = A.shape[1] + Rr.shape[1] - 2
    ch = np.zeros((thc.shape[0], deg + 1))
    for i in range(A.shape[1]):
        for j in range(Rr.shape[1]):
            ch[:, i + j] += A[:, i] * Rr[:, j]
    for i in range(Bg.shape[1]):
        for j in range(Sr.shape[1]):
            ch[:, deg + 1 - (Bg.shape[1] - i) - (Sr.shape[1] - j) + 1] += Bg[:, i] * Sr[:, j]
    ok = np.all(np.isfinite(ch), axis=1) & (ch[:, 0] != 0)
    chn = np.where(ok[:, None], ch, 1.0)
    # roots in scaled time s = w0 sigma (coefficients span many decades), companion eigenvalues
    w0 = 1000.0
    k = np.arange(deg, -1, -1)
    cc = chn * (w0 ** k)[None, :] / w0 ** deg
    cc = cc / cc[:, :1]
    comp = np.zeros((cc.shape[0], deg, deg))
    comp[:, 0, :] = -cc[:, 1:]
    comp[:, 1:, :-1] = np.eye(deg - 1)
    re = np.max(np.linalg.eigvals(comp).real, axis=1) * w0
    good = ok & (re < -margin)
    return np.all(good.reshape(nb, cs.shape[1]), axis=1)


def rst_linear_map(theta, design):
    """The Diophantine solve as a linear map of the reference model's coefficients, for
    differentiation in ``G_m`` (the relaxed tuning model):
    ``x = [r_1 .. r_nR, s_(nA-1) .. s_0] = W (rhs0 + (A_m A_o)[1:])``, ``T = B_m / B_p(0)``.

    ``theta`` is numeric (the RST is re-solved outside the loop step, from
    the estimates of the run); only ``A_m``, ``B_m`` may be symbolic (see
    :func:`rst_from_map`). Rows where the guard of
    :func:`~workbench.sim.rst.rst_design` trips have NaN in ``W``.

    Returns
    -------
    W : (B, N, N), rhs0 : (B, N), b : (B,) (``B_p(0)``), ok : (B,) bool
    """
    th = np.atleast_2d(np.asarray(theta, float))
    M, rhs0, ok = _sylvester(th, design)
    _, _, _, ok_full = rst_solve(th, design)
    ok = ok & ok_full
    W = np.full(M.shape, np.nan)
    if ok.any():
        # x = cs^-1 Ms^-1 rs^-1 rhs (the equilibrated system of rst_design)
        Mo = M[ok]
        rs = np.linalg.norm(Mo, axis=2, keepdims=True)
        Mr = Mo / rs
        cs = np.linalg.norm(Mr, axis=1, keepdims=True)
        W[ok] = np.linalg.inv(Mr / cs) / cs.transpose(0, 2, 1) / rs.transpose(0, 2, 1)
    return W, rhs0, th[:, rst_structure(design).i_b0].copy(), ok


def rst_from_map(W, rhs0, b, Am, Bm, Ao, ops, n=3):
    """``R, S, T`` of one scenario from :func:`rst_linear_map`'s data and the
    reference model's coefficients ``A_m`` (monic), ``B_m`` (Eq. 9) and ``A_o = den(G_f)``;
    ``W, rhs0, b`` numeric, ``Am, Bm`` numbers or casadi symbols (``ops``: any op set with
    ``mv``/``vcat``); ``n`` the plant order (``R`` has degree ``deg A_m - n``).

    Returns lists ``R`` (monic), ``S``, ``T`` (len(Bm)) of scalars."""
    Ac = polymul(list(Am), list(Ao))                          # A_m A_o
    N = len(rhs0)
    rhs = ops.vcat([Ac[1 + i] + rhs0[i] for i in range(N)])
    x = ops.mv(W, rhs)
    nR = len(Am) - 1 - n
    R = [1.0] + [x[i] for i in range(nR)]
    S = [x[i] for i in range(nR, N)]
    T = [c / b for c in Bm]                                   # T = B_m / B_p(0)
    return R, S, T


def closed_loop_polys(theta, R, S, T, design):
    """Continuous closed loop ``x_r / r = B_p T A_o / (A R + B S)`` (for tests)."""
    st = rst_structure(design)
    A, Bg = _big_arrays(theta, design)
    A, Bg = A[0], Bg[0]
    Bp = np.atleast_2d(theta)[0, st.n - st.n_int:st.i_b0 + 1]
    num = np.polymul(np.polymul(Bp, T), st.gden)
    den = np.polyadd(np.polymul(A, R), np.polymul(Bg, np.asarray(S)))
    return num, den


_W0 = W0


def ccf(num, den):
    """Controllable canonical realization of ``num/den`` in scaled time ``s = w0 sigma``.

    Parameters
    ----------
    num, den : (B, m) and (B, n + 1) arrays
        Numerator and denominator coefficients (highest power first) of ``B``
        transfer functions; ``m <= n + 1``.

    Returns
    -------
    A, B, C, D : (B, n, n), (B, n, 1), (B, 1, n), (B, 1, 1) arrays
        The continuous realizations; the states are scaled by ``w0`` so that
        the coefficients of a fast ``den`` stay of order one.
    """
    nb, nd = den.shape
    n = nd - 1
    k = np.arange(nd)[::-1]                      # powers n..0
    dsc = den * (_W0 ** k.astype(float))[None, :] / _W0 ** n
    numf = np.zeros((nb, nd))
    numf[:, nd - num.shape[1]:] = num
    nsc = numf * (_W0 ** k.astype(float))[None, :] / _W0 ** n
    D = nsc[:, 0]
    rest = nsc[:, 1:] - D[:, None] * dsc[:, 1:]
    A = np.zeros((nb, n, n))
    A[:, :-1, 1:] = np.eye(n - 1)
    A[:, -1, :] = -dsc[:, 1:][:, ::-1]
    Bv = np.zeros((nb, n, 1))
    Bv[:, -1, 0] = 1.0
    C = rest[:, ::-1][:, None, :]
    return _W0 * A, _W0 * Bv, C, D[:, None, None]
