"""The RST controller of the MRAC (Sec. 4, Fig. 6) for a plant of any order: the Diophantine
equation of the general degree, its guard, and the ZOH realizations of the two controller
halves, written ONCE, generic over the operation sets of :mod:`workbench.sim.ops`.

The same functions run batched on numpy arrays (the engine's re-solves, :func:`rst_solve`,
:func:`rst_blocks`) and on casadi symbols, traced into the function the compiled simulator
generates as C for its own re-solves (:func:`resolve_function`): one definition of the
re-solve, evaluated by two back ends that differ only by rounding.

Plant class (:class:`RSTStructure`): ``G_p = B_p/A_p`` with ``A_p = s^n + a_1 s^(n-1) + ... +
a_n`` of which the last ``n_int`` coefficients are known zeros (free integrators), and
``B_p = b_0 s^m + ... + b_m``; the estimated parameters are
``theta = [a_1 .. a_(n - n_int), b_0 .. b_m]`` (the paper: ``n = 3``, ``n_int = 1``, ``m = 0``:
``theta = [a1, a2, b]``). With ``G_f = num_f/den_f`` (Eq. 8), ``G_big = G_f G_p = B/A``,
``A = A_p den_f`` (degree ``n_A = n + deg den_f``), ``B = B_p num_f``.

Diophantine equation: ``A R + B S = A_m A_o`` with ``A_o = den_f`` (the observer cancels
``G_f``'s poles), ``R`` monic of degree ``n_R = deg(A_m A_o) - n_A``, ``S`` of degree
``n_A - 1``: ``deg(A_m A_o)`` equations in as many unknowns (a Sylvester system), uniquely
solvable when ``A`` and ``B`` are coprime. The closed loop from ``r`` to the plant output is
``B_p T / A_m``; ``T = B_m / B_p(0)`` gives ``G_m B_p(s)/B_p(0)`` (``G_m`` itself when the plant
has no zeros, Eq. 9: ``T = B_m / b``; the zeros are kept, not cancelled, so a non-minimum-phase
plant is allowed).

Solve: the Sylvester matrix is equilibrated (rows, then columns: its coefficients span ~15
decades), factored by modified Gram-Schmidt with the right-hand side as an extra column
(backward stable for the solution, Bjorck 1967; no pivoting, so no data-dependent branch to
trace), and back-substituted. Guard (as before): the RST update is refused (the previous
controller kept, the supervisor forced to H-infinity) when an estimate is not finite, when
``B_p(0)`` has the wrong sign or ``|B_p(0)| < b_min_fraction |B_p,nom(0)|``, or when the
equilibrated matrix's condition number ``||R_q||_F ||R_q^-1||_F`` (within a factor
``sqrt(n)`` of the 2-norm one) is not below :data:`COND_MAX`; for a plant with zeros also
when ``R`` is not Hurwitz (:func:`hurwitz`).

ZOH: each half (``T/R`` from ``r``, ``-S/R`` from ``y_f``) in controllable canonical form in
scaled time ``s = W0 sigma``, discretized by ``expm([[A, B], [0, 0]] h)`` by scaling and
squaring with an order-16 Taylor polynomial; the number of squarings (the smallest ``q >= 0``
with max row sum ``/ 2^q <= 1/2``) is counted by comparisons, so the numpy and casadi
evaluations choose the same ``q`` and a traced function needs no data-dependent loop
(:data:`MAX_SQUARINGS` squarings, each applied where ``i < q``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.sim.ops import NUMPY, CasadiOps, exact_trace
from workbench.sim.plant import plant_class

__all__ = ["W0", "COND_MAX", "MAX_SQUARINGS", "RSTStructure", "rst_structure", "rst_design", "rst_zoh",
           "rst_solve", "rst_blocks", "resolve_function", "polymul", "big_polynomials", "hurwitz"]

W0 = 1000.0          # time scaling of the controller realizations (rad/s)
COND_MAX = 1e12      # the Diophantine guard's condition bound
MAX_SQUARINGS = 16   # expm's squarings at most: max row sum < 2^15 (an R of roots up to ~1e7 rad/s at h = 5e-4)


@dataclass(frozen=True)
class RSTStructure:
    """The constants of the RST design of one design (plant class, G_f, G_m, guard)."""

    n: int                    # plant order
    m: int                    # plant zeros
    n_int: int                # known zero trailing coefficients of A_p (free integrators)
    gnum: tuple               # num(G_f), high first
    gden: tuple               # den(G_f) = A_o, high first
    Am: tuple                 # den(G_m), high first (monic after normalization)
    Bm: tuple                 # num(G_m), high first
    b0_nom: float             # nominal B_p(0) (the guard's sign and size reference)
    b_min: float              # b_min_fraction |b0_nom|
    theta_nom: tuple          # the nominal estimate (what a tripped row computes with)
    n_w: int = 0              # estimated coefficients of a measured disturbance's B_d (after B_p's; unused here)

    @property
    def i_b0(self):
        """The index of ``B_p(0)`` in the estimate."""
        return self.n - self.n_int + self.m

    @property
    def n_theta(self):
        return self.n - self.n_int + self.m + 1 + self.n_w

    @property
    def n_A(self):
        return self.n + len(self.gden) - 1

    @property
    def n_Ac(self):
        return len(self.Am) - 1 + len(self.gden) - 1

    @property
    def n_R(self):
        return self.n_Ac - self.n_A

    @property
    def n_T(self):
        return len(self.Bm)


def _monic(c):
    c = np.asarray(c, float)
    return c / c[0]


def rst_structure(design) -> RSTStructure:
    """The :class:`RSTStructure` of a design (cached on the design object's id)."""
    key = id(design)
    hit = _STRUCT.get(key)
    if hit is not None and hit[0] is design:
        return hit[1]
    pl = design.plant
    pc = plant_class(pl)
    n, m, n_int = pc.orders
    gf = design.G_f
    gnum, gden = np.atleast_1d(np.asarray(gf.num, float)), np.atleast_1d(np.asarray(gf.den, float))
    gnum, gden = gnum / gden[0], gden / gden[0]
    Am = np.asarray(design.mrac.G_m.den, float)
    Bm = np.asarray(design.mrac.G_m.num, float) / Am[0]
    Am = Am / Am[0]
    th = pc.coefficients(pl.theta)
    b0 = float(th[pc.i_b0])
    st = RSTStructure(n=n, m=m, n_int=n_int, gnum=tuple(gnum), gden=tuple(gden), Am=tuple(Am), Bm=tuple(Bm),
                      b0_nom=b0, b_min=float(design.mrac.b_min_fraction) * abs(b0),
                      theta_nom=tuple(float(v) for v in th), n_w=pc.n_w)
    _STRUCT[key] = (design, st)
    return st


_STRUCT: dict = {}


def polymul(a, b):
    """Product of two coefficient sequences (highest power first) whose entries may be floats,
    numpy arrays of a batch or casadi scalars."""
    out = [0.0] * (len(a) + len(b) - 1)
    for i, ai in enumerate(a):
        for j, bj in enumerate(b):
            out[i + j] = out[i + j] + ai * bj
    return out


def big_polynomials(th, st: RSTStructure):
    """``A = A_p den_f`` and ``B = B_p num_f`` (coefficient lists, highest first) of
    ``G_big`` for the estimate entries ``th`` (``st.n_theta`` floats, batch arrays or symbols)."""
    na = st.n - st.n_int
    Ap = [1.0] + [th[i] for i in range(na)] + [0.0] * st.n_int
    Bp = [th[na + j] for j in range(st.m + 1)]
    return polymul(Ap, list(st.gden)), polymul(Bp, list(st.gnum))


def rst_design(th, st: RSTStructure, ops=NUMPY, h=None):
    """R, S, T and the guard of one estimate (generic over ``ops``).

    Parameters
    ----------
    th : sequence of ``st.n_theta`` entries (floats, ``(B,)`` arrays of a batch, or casadi
        scalars) — the estimate ``[a_1 .. a_(n - n_int), b_0 .. b_m]``.
    h : the step the controller will be discretized at (then the guard also checks
        :func:`zoh_fits`), or None.

    Returns
    -------
    R, S, T : lists of entries (highest power first; ``R`` monic of degree ``n_R``, ``S`` of
        degree ``n_A - 1``, ``T`` of ``len(B_m)`` coefficients)
    ok : indicator (1 where the guard passes; where it trips ``R, S, T`` are those of the
        nominal plant, finite, and must not be used)

    Notes
    -----
    ``A R + B S = A_m A_o``: unknowns ``x = [r_1 .. r_nR, s_(nA-1) .. s_0]``, equations the
    coefficients of ``s^(N-1) .. s^0`` (``N = deg A_m A_o``); the ``r_i`` column is ``A s^(nR-i)``,
    the ``s_(nA-1-j)`` column ``B s^(nA-1-j)``, the right-hand side ``(A_m A_o - A s^nR)[1:]``.
    """
    nt = st.n_theta
    b0 = th[st.i_b0]
    sgn = 1.0 if st.b0_nom > 0 else -1.0
    ok = ops.le(st.b_min, sgn * b0) * ops.lt(0.0, sgn * b0)
    for i in range(nt):
        ok = ok * ops.lt(ops.abs(th[i]), np.inf)          # finite (NaN compares false)
    # a tripped row computes with the nominal plant: finite numbers, never used
    nom = st.theta_nom
    ths = [ops.where(ok, th[i], nom[i]) for i in range(nt)]
    A, Bg = big_polynomials(ths, st)
    N, nR, nA = st.n_Ac, st.n_R, st.n_A
    Ac = polymul(list(st.Am), list(st.gden))
    zero = 0.0 * ths[0]

    def col(poly, shift):            # poly * s^shift as N rows (s^(N-1) .. s^0)
        full = [zero] * (N + 1 - len(poly) - shift) + list(poly) + [zero] * shift
        return full[1:]

    cols = [col(A, nR - 1 - i) for i in range(nR)] + [col(Bg, nA - 1 - j) for j in range(nA)]
    As = col(A, nR)
    rhs = [Ac[1 + i] - As[i] for i in range(N)]
    M = [[cols[j][i] for j in range(N)] for i in range(N)]
    # equilibration: rows, then columns
    rs = [ops.sqrt(_sumsq(M[i])) for i in range(N)]
    M = [[M[i][j] / rs[i] for j in range(N)] for i in range(N)]
    y = [rhs[i] / rs[i] for i in range(N)]
    cs = [ops.sqrt(_sumsq([M[i][j] for i in range(N)])) for j in range(N)]
    M = [[M[i][j] / cs[j] for j in range(N)] for i in range(N)]
    # modified Gram-Schmidt on [M | y]: M = Q Rq, y <- Q^T y
    a = [[M[i][j] for i in range(N)] for j in range(N)]       # columns
    Rq = [[zero] * N for _ in range(N)]
    for k in range(N):
        rkk = ops.sqrt(_sumsq(a[k]))
        Rq[k][k] = rkk
        q = [a[k][i] / rkk for i in range(N)]
        for j in range(k + 1, N):
            rkj = _dot(q, a[j])
            Rq[k][j] = rkj
            a[j] = [a[j][i] - rkj * q[i] for i in range(N)]
        qty_k = _dot(q, y)
        y = [y[i] - qty_k * q[i] for i in range(N)]
        Rq[k].append(qty_k)
    qty = [Rq[k][N] for k in range(N)]
    x = [zero] * N
    for i in range(N - 1, -1, -1):
        acc = qty[i]
        for j in range(i + 1, N):
            acc = acc - Rq[i][j] * x[j]
        x[i] = acc / Rq[i][i]
    # condition: ||Rq||_F ||Rq^-1||_F (Rq^-1 column by column, back substitution)
    inv2 = zero
    for c in range(N):
        z = [zero] * (c + 1)
        z[c] = 1.0 / Rq[c][c]
        for i in range(c - 1, -1, -1):
            z[i] = -_dot([Rq[i][j] for j in range(i + 1, c + 1)], z[i + 1:]) / Rq[i][i]
        inv2 = inv2 + _sumsq(z)
    nrm2 = zero
    for i in range(N):
        nrm2 = nrm2 + _sumsq(Rq[i][i:N])
    cond = ops.sqrt(nrm2 * inv2)
    ok = ok * ops.lt(cond, COND_MAX)
    x = [x[j] / cs[j] for j in range(N)]
    R = [1.0 + zero] + x[:nR]
    S = x[nR:]
    ok = ok * zoh_fits(R, h, ops) if h is not None else ok
    if st.m:
        # a plant with zeros: the estimated zeros may lie anywhere (near the poles, in Re s > 0), and R
        # is then often unstable; while the MRAC is latent C_L1 = T/R and C_L2 = -S/R run open loop
        # and overflow (u_M ~ 1e298 within 2 s measured). Refused like an ill-posed solve. Not applied
        # to zero-free plants: the paper's scheme has no such guard (its numbers stay the same).
        ok = ok * hurwitz(R, ops)
    T = [c / ths[st.i_b0] for c in st.Bm]                   # T = B_m / B_p(0)
    return R, S, T, ok


def hurwitz(c, ops=NUMPY):
    """Indicator that the polynomial ``c`` (entries, highest power first, ``c[0] > 0``) has every
    root in ``Re s < 0``: the Routh array's first column is positive (a fixed number of
    operations for a fixed degree, so it traces; a zero pivot gives inf/NaN and compares false).

    Notes
    -----
    Rows ``r_0 = (c_0, c_2, ..)``, ``r_1 = (c_1, c_3, ..)``, ``r_(k+1)[j] = (r_k[0] r_(k-1)[j+1] -
    r_(k-1)[0] r_k[j+1]) / r_k[0]``; Hurwitz iff all ``deg c + 1`` first entries are positive.
    """
    n = len(c) - 1
    c = [np.float64(v) if isinstance(v, (int, float)) else v for v in c]    # plain floats: inf, not an error
    zero = 0.0 * c[-1]
    width = n // 2 + 1
    r0 = [c[i] if i < len(c) else zero for i in range(0, 2 * width, 2)]
    r1 = [c[i] if i < len(c) else zero for i in range(1, 2 * width + 1, 2)]
    ok = ops.lt(0.0, r0[0]) * ops.lt(0.0, r1[0]) if n >= 1 else ops.lt(0.0, r0[0])
    for _ in range(n - 1):
        r2 = [(r1[0] * r0[j + 1] - r0[0] * r1[j + 1]) / r1[0] for j in range(width - 1)] + [zero]
        ok = ok * ops.lt(0.0, r2[0])
        r0, r1 = r1, r2
    return ok


def _sumsq(v):
    acc = v[0] * v[0]
    for e in v[1:]:
        acc = acc + e * e
    return acc


def _dot(a, b):
    if not a:
        return 0.0
    acc = a[0] * b[0]
    for u, w in zip(a[1:], b[1:]):
        acc = acc + u * w
    return acc


def _ccf_output(num, den):
    """``(C, D)`` of the controllable canonical realization of ``num/den`` (entry lists,
    ``len(num) <= len(den)``) in scaled time ``s = W0 sigma``; ``C`` an entry list."""
    nd = len(den)
    n = nd - 1
    scale = [W0 ** float(k) / W0 ** n for k in range(nd - 1, -1, -1)]      # powers n..0
    dsc = [den[i] * scale[i] for i in range(nd)]
    zero = 0.0 * den[-1]
    numf = [zero] * (nd - len(num)) + list(num)
    nsc = [numf[i] * scale[i] for i in range(nd)]
    D = nsc[0]
    rest = [nsc[i] - D * dsc[i] for i in range(1, nd)]
    return rest[::-1], D


def _zoh_rows(den, h):
    """The rows of ``[[A, B], [0, 0]] h`` of the controllable canonical form of ``1/den`` (scaled
    time, as :func:`_ccf_output`): ``A`` the companion matrix, ``B = W0 e_n``. Both halves of
    the RST controller share their denominator ``R``, hence this matrix and its exponential."""
    nd = len(den)
    n = nd - 1
    scale = [W0 ** float(k) / W0 ** n for k in range(nd - 1, -1, -1)]
    dsc = [den[i] * scale[i] for i in range(nd)]
    zero = 0.0 * den[-1]
    rows = [[zero + (W0 * h if j == i + 1 else 0.0) for j in range(n)] + [zero] for i in range(n - 1)]
    rows.append([(-W0 * dsc[nd - 1 - j]) * h for j in range(n)] + [zero + W0 * h])
    rows.append([zero] * (n + 1))
    return rows


def _row_norm(rows, ops):
    """Max row sum of ``|entries|`` (expm's scaling norm)."""
    nrm = None
    for row in rows:
        r = ops.abs(row[0])
        for e in row[1:]:
            r = r + ops.abs(e)
        nrm = r if nrm is None else ops.max(nrm, r)
    return nrm


def zoh_fits(R, h, ops=NUMPY):
    """Indicator that :func:`rst_zoh`'s counted squarings cover ``R``'s realization (its max row
    sum is below ``2^(MAX_SQUARINGS - 1)``); part of the guard of :func:`rst_design`."""
    return ops.lt(_row_norm(_zoh_rows(R, h), ops), 2.0 ** (MAX_SQUARINGS - 1))


def _expm_zoh(rows, ops, squarings=None):
    """``(Phi, Gamma)`` = the blocks of ``expm`` of the ZOH matrix ``rows`` as ops matrices."""
    n = len(rows) - 1
    zero = 0.0 * rows[-1][-1]
    if squarings is None:
        nrm = _row_norm(rows, ops)
        # q = #{s < MAX_SQUARINGS : nrm > 2^(s-1)}, and 2^q, by comparisons (exact powers of two)
        q, sc = zero, 1.0 + zero
        for s in range(MAX_SQUARINGS):
            c = ops.lt(2.0 ** (s - 1), nrm)
            q = q + c
            sc = sc * (1.0 + c)
    else:
        q, sc = None, 2.0 ** int(squarings) + zero
    M = ops.mscale(ops.mat(rows), sc)
    eye = ops.mat([[zero + (1.0 if i == j else 0.0) for j in range(n + 1)] for i in range(n + 1)])
    E, term = eye, eye
    for k in range(1, 17):
        term = ops.mscale(ops.mm(term, M), k + zero)
        E = E + term
    if q is None:
        for _ in range(int(squarings)):
            E = ops.mm(E, E)
    else:
        for i in range(ops.squarings_bound(q, MAX_SQUARINGS)):
            E = ops.mwhere(ops.lt(float(i), q), ops.mm(E, E), E)
    return ops.sub(E, 0, n, 0, n), ops.sub(E, 0, n, n, n + 1)


def rst_zoh(R, S, T, h, ops=NUMPY, squarings=None):
    """Discretized ``C_L1 = T/R`` (input r, output u_L1) and ``C_L2 = -S/R`` (input y_f, output
    u_L2) of entry lists (generic over ``ops``): ``((P1, G1, C1, D1), (P2, G2, C2, D2))``, the
    matrices as ops matrices (numpy: ``(B, r, c)``); ``P1 = P2``, ``G1 = G2`` (one denominator).
    ``squarings`` (a pair) fixes expm's squarings instead of counting them (the relaxed tuning
    model, differentiable in ``G_m``)."""
    rows = _zoh_rows(R, h)
    Phi, Gam = _expm_zoh(rows, ops, None if squarings is None else max(squarings))
    out = []
    for num in (T, [-c for c in S]):
        C, D = _ccf_output(num, R)
        out.append((Phi, Gam, ops.mat([C]), ops.mat([[D]])))
    return tuple(out)


def rst_solve(theta, design, h=None):
    """Solve ``A R + B S = A_m A_o`` for each row of ``theta`` (numpy, batched; :func:`rst_design`).

    Returns
    -------
    R : (B, n_R + 1) monic, S : (B, n_A), T : (B, len(B_m)), ok : (B,) bool
        Coefficients highest power first; rows where the guard trips are NaN.
    """
    st = rst_structure(design)
    th = np.atleast_2d(np.asarray(theta, float))
    with np.errstate(all="ignore"):
        R, S, T, ok = rst_design([th[:, i] for i in range(th.shape[1])], st, NUMPY, h)
    ok = np.asarray(ok, float) > 0.5
    nb = th.shape[0]
    R, S, T = (np.stack([np.broadcast_to(np.asarray(c, float), (nb,)) for c in P], axis=1) for P in (R, S, T))
    for a in (R, S, T):
        a[~ok] = np.nan
    return R, S, T, ok


def rst_blocks(R, S, T, h, ops=None, squarings=None):
    """Discretized ``C_L1 = T/R`` and ``C_L2 = -S/R`` (:func:`rst_zoh`), batched over the rows of the
    coefficient arrays ``R, S, T`` (numpy), or of ONE scenario's coefficient lists with a casadi
    op set (``squarings`` a pair, :func:`~workbench.sim.linear.expm_squarings`)."""
    if ops is not None and getattr(ops, "name", "numpy") != "numpy":
        return rst_zoh(list(R), list(S), list(T), h, ops, squarings)
    R, S, T = (np.atleast_2d(np.asarray(a, float)) for a in (R, S, T))
    with np.errstate(all="ignore"):
        return rst_zoh([R[:, i] for i in range(R.shape[1])], [S[:, i] for i in range(S.shape[1])],
                       [T[:, i] for i in range(T.shape[1])], h, NUMPY, squarings)


def resolve_function(design, h):
    """casadi Function ``rst_resolve(theta) -> out`` of one row's re-solve, traced from
    :func:`rst_design` and :func:`rst_zoh` (the compiled simulator generates it as C):
    ``out = [ok, R, S, T, g1, P1, G1, C1, P2, G2, C2, D2]`` (matrices column-major, the order
    of the packed per-chunk parameters)."""
    import casadi as ca  # heavy; only the compiled path traces

    st = rst_structure(design)
    ops = CasadiOps()
    # traced operation by operation (no casadi simplification), so it rounds as rst_solve does
    with exact_trace():
        th = ca.SX.sym("theta", st.n_theta)
        R, S, T, ok = rst_design([th[i] for i in range(st.n_theta)], st, ops, h)
        (P1, G1, C1, _), (P2, G2, C2, D2) = rst_zoh(R, S, T, h, ops)
        g1 = ca.mtimes(C1, G1)
        out = ca.vertcat(ok, *R, *S, *T, g1, ca.vec(P1), ca.vec(G1), ca.vec(C1), ca.vec(P2),
                         ca.vec(G2), ca.vec(C2), D2)
        return ca.Function("rst_resolve", [th], [out], ["theta"], ["out"])
