"""C code of the loop, compiled once per loop structure and cached on disk.

:func:`library` turns the casadi trace of :func:`~workbench.sim.step.loop_step`
(:func:`~workbench.sim.compiled.symbolic_step`) into a shared library: casadi's
code generator writes the step as straight-line C, :data:`DRIVER` adds the loop
that runs it over whole RST chunks for every scenario of a batch (and on over the
following chunks while nothing needs Python: no re-solve, no plant jump, no
divergence, see :class:`~workbench.sim.compiled.CompiledRunner`), and the system
C compiler builds it.

The library is cached under :func:`workbench.artefacts.user_cache_dir` ``/sim``,
named by the SHA-256 of everything that determines it: the generated C source
(which holds the loop's sizes, options and constants), casadi's version, the
compiler's path, size and modification time, and :data:`FLAGS`. A second run with
the same loop loads the library without compiling. It is built under a temporary
name in the cache folder and renamed (atomic on POSIX): Dask workers compiling the
same hash at once each rename a complete library, and a reader never loads half of
one.

Without a C compiler (or when compiling fails) :func:`library` returns None with a
reason, and the caller falls back to casadi's virtual machine.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import platform
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from workbench.artefacts import user_cache_dir
from workbench.sim.mrac import W0, design_polynomials

__all__ = ["FLAGS", "find_compiler", "library", "library_by_fingerprint", "remember_fingerprint", "source",
           "cache_folder"]

# -ffp-contract=off: no fused multiply-add, so every product and sum is rounded on its own as in
# casadi's virtual machine (the library computes the VM's numbers, bit for bit, and the golden
# simulate outputs stay); no -ffast-math for the same reason; no -march=native so that a cache
# folder shared by the machines of a cluster holds libraries each of them can load.
FLAGS = ("-O3", "-ffp-contract=off", "-fPIC", "-shared")

# The RST re-solve in C (see :func:`source`): the operations of workbench.sim.mrac.rst_solve,
# rst_blocks (ccf + linear.zoh + linear.expm_small) and step.Loop.params in numpy's order, the
# matrix products and the linear solve by the very BLAS/LAPACK routines numpy calls for them
# (cblas_dgemm per 4x4 product, dgesv on the Fortran-ordered equilibrated Sylvester matrix),
# reached through pointers set by wb_set_blas: the same numbers as the numpy re-solve, bit for
# bit (checked when the library is loaded, workbench.sim.compiled.resolve_selfcheck). numpy's
# condition number (an SVD) only decides the guard; here the Frobenius bounds
# ||M|| ||M^-1|| / 7 <= cond_2 <= ||M|| ||M^-1|| decide it, and a row between the bounds goes
# back to Python (so does a row whose guard verdict changes: the engine records that event).
RESOLVE = r"""
#include <math.h>
#include <stdlib.h>
typedef void (*wb_gemm_t)(int, int, int, long long, long long, long long, double, const double*,
                          long long, const double*, long long, double, double*, long long);
typedef void (*wb_gesv_t)(long long*, long long*, double*, long long*, long long*, double*,
                          long long*, long long*);
static wb_gemm_t wb_gemm = 0;
static wb_gesv_t wb_gesv = 0;
CASADI_SYMBOL_EXPORT void wb_set_blas(void* gemm, void* gesv) { wb_gemm = (wb_gemm_t)gemm; wb_gesv = (wb_gesv_t)gesv; }

#define WB_NT %(nT)d
#define WB_NRST (8 + WB_NT)
static const double WB_GD0 = %(gd0)s, WB_GD1 = %(gd1)s, WB_GN0 = %(gn0)s, WB_BNOM = %(bnom)s;
static const double WB_BMIN = %(bmin)s, WB_H = %(h)s, WB_W0 = %(w0)s, WB_WN = %(wn)s;
static const double WB_WK[4] = {%(wk)s};
static const double WB_AC[7] = {%(ac)s};
static const double WB_BM[WB_NT] = {%(bm)s};

static void wb_mm4(const double* a, const double* b, double* c)
{ wb_gemm(101, 111, 111, 4, 4, 4, 1.0, a, 4, b, 4, 0.0, c, 4); }

/* linear.expm_small of one row-major 4x4 (the batched branch: each matrix scaled by its own norm) */
static void wb_expm4(const double* M, double* E)
{
  double nrm = 0.0, A[16], term[16], t2[16];
  for (int i = 0; i < 4; i++) {
    double r = fabs(M[4 * i]);
    for (int j = 1; j < 4; j++) r = r + fabs(M[4 * i + j]);
    if (i == 0) nrm = r;
    else if (!isnan(nrm) && (isnan(r) || r > nrm)) nrm = r;
  }
  long sq = 0;
  if (nrm > 0) { sq = (long)ceil(log2(nrm)) + 1; if (sq < 0) sq = 0; }
  double sc = ldexp(1.0, (int)sq);
  for (int i = 0; i < 16; i++) { A[i] = M[i] / sc; E[i] = term[i] = (i %% 5 == 0) ? 1.0 : 0.0; }
  for (int k = 1; k < 17; k++) {
    wb_mm4(term, A, t2);
    for (int i = 0; i < 16; i++) { term[i] = t2[i] / (double)k; E[i] = E[i] + term[i]; }
  }
  for (long i = 0; i < sq; i++) { wb_mm4(E, E, t2); memcpy(E, t2, sizeof t2); }
}

/* mrac.ccf of one scenario (3 states, scaled time) and linear.zoh: Phi (3x3 row-major), Gam (3) */
static void wb_block(const double* num, int nnum, const double* den, double* Phi, double* Gam,
                     double* C, double* D)
{
  double dsc[4], numf[4] = {0.0, 0.0, 0.0, 0.0}, nsc[4], Ac[9] = {0, 1.0, 0, 0, 0, 1.0, 0, 0, 0};
  double Bv[3] = {0.0, 0.0, 1.0}, M[16], E[16];
  for (int i = 0; i < 4; i++) dsc[i] = den[i] * WB_WK[i] / WB_WN;
  for (int i = 0; i < nnum; i++) numf[4 - nnum + i] = num[i];
  for (int i = 0; i < 4; i++) nsc[i] = numf[i] * WB_WK[i] / WB_WN;
  *D = nsc[0];
  double rest[3];
  for (int j = 0; j < 3; j++) rest[j] = nsc[j + 1] - *D * dsc[j + 1];
  Ac[6] = -dsc[3]; Ac[7] = -dsc[2]; Ac[8] = -dsc[1];
  C[0] = rest[2]; C[1] = rest[1]; C[2] = rest[0];
  for (int i = 0; i < 16; i++) M[i] = 0.0;
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) M[4 * i + j] = (WB_W0 * Ac[3 * i + j]) * WB_H;
    M[4 * i + 3] = (WB_W0 * Bv[i]) * WB_H;
  }
  wb_expm4(M, E);
  for (int i = 0; i < 3; i++) { for (int j = 0; j < 3; j++) Phi[3 * i + j] = E[4 * i + j]; Gam[i] = E[4 * i + 3]; }
}

/* ||inv(M)||_F of a 7x7 by Gauss-Jordan with partial pivoting (a bound, not a result) */
static double wb_invnorm7(const double* Ms)
{
  double a[7][14];
  for (int i = 0; i < 7; i++) for (int j = 0; j < 14; j++) a[i][j] = j < 7 ? Ms[7 * i + j] : (j - 7 == i);
  for (int c = 0; c < 7; c++) {
    int piv = c;
    for (int r = c + 1; r < 7; r++) if (fabs(a[r][c]) > fabs(a[piv][c])) piv = r;
    if (!(a[piv][c] != 0.0)) return INFINITY;
    if (piv != c) for (int j = 0; j < 14; j++) { double t = a[c][j]; a[c][j] = a[piv][j]; a[piv][j] = t; }
    double d = a[c][c];
    for (int j = 0; j < 14; j++) a[c][j] /= d;
    for (int r = 0; r < 7; r++) if (r != c) {
      double f = a[r][c];
      if (f != 0.0) for (int j = 0; j < 14; j++) a[r][j] -= f * a[c][j];
    }
  }
  double s = 0.0;
  for (int i = 0; i < 7; i++) for (int j = 7; j < 14; j++) s += a[i][j] * a[i][j];
  return sqrt(s);
}

/* One row's re-solve: 1 solved (rst, the RST coefficients R S T, and the row's fields of the packed
   parameters p written), 0 the guard trips (nothing written), -1 undecided (back to Python). */
static int wb_resolve(const double* th, double* rst, double* p)
{
  double a1 = th[0], a2 = th[1], b = th[2];
  if (!(isfinite(a1) && isfinite(a2) && isfinite(b))) return 0;
  int sb = (b > 0) - (b < 0), sn = (WB_BNOM > 0) - (WB_BNOM < 0);
  if (sb != sn || !(fabs(b) >= WB_BMIN)) return 0;
  double Ap[4] = {1.0, a1, a2, 0.0}, A[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
  for (int i = 0; i < 4; i++) A[i] = A[i] + Ap[i] * WB_GD0;
  for (int i = 0; i < 4; i++) A[i + 1] = A[i + 1] + Ap[i] * WB_GD1;
  double Bg = b * WB_GN0, M[49], rhs[7], rs[7], cs[7], Ms[49], F = 0.0;
  for (int i = 0; i < 49; i++) M[i] = 0.0;
  for (int c = 0; c < 3; c++) for (int i = 0; i < 5; i++) M[7 * (i + c) + c] = A[i];
  for (int j = 0; j < 4; j++) M[7 * (3 + j) + 3 + j] = Bg;
  for (int i = 0; i < 7; i++) rhs[i] = WB_AC[i] + -(i < 4 ? A[i + 1] : 0.0);
  for (int r = 0; r < 7; r++) {
    double s = M[7 * r] * M[7 * r];
    for (int j = 1; j < 7; j++) s = s + M[7 * r + j] * M[7 * r + j];
    rs[r] = sqrt(s);
    for (int j = 0; j < 7; j++) Ms[7 * r + j] = M[7 * r + j] / rs[r];
  }
  for (int j = 0; j < 7; j++) {
    double s = Ms[j] * Ms[j];
    for (int r = 1; r < 7; r++) s = s + Ms[7 * r + j] * Ms[7 * r + j];
    cs[j] = sqrt(s);
  }
  for (int r = 0; r < 7; r++) for (int j = 0; j < 7; j++) { Ms[7 * r + j] = Ms[7 * r + j] / cs[j]; F += Ms[7 * r + j] * Ms[7 * r + j]; }
  double bound = sqrt(F) * wb_invnorm7(Ms);
  if (isnan(bound)) return -1;
  if (!(bound < 0.5e12)) return (bound / 7.0 > 2e12) ? 0 : -1;
  double af[49], x[7];
  long long n = 7, nrhs = 1, ld = 7, ipiv[7], info = 0;
  for (int r = 0; r < 7; r++) { x[r] = rhs[r] / rs[r]; for (int j = 0; j < 7; j++) af[r + 7 * j] = Ms[7 * r + j]; }
  wb_gesv(&n, &nrhs, af, &ld, ipiv, x, &ld, &info);
  if (info != 0) return -1;
  for (int j = 0; j < 7; j++) x[j] = x[j] / cs[j];
  double R[4] = {1.0, x[0], x[1], x[2]}, S[4] = {x[3], x[4], x[5], x[6]}, mS[4], T[WB_NT];
  for (int i = 0; i < WB_NT; i++) T[i] = WB_BM[i] / b;
  for (int i = 0; i < 4; i++) mS[i] = -S[i];
  for (int i = 0; i < 4; i++) { rst[i] = R[i]; rst[4 + i] = S[i]; }
  for (int i = 0; i < WB_NT; i++) rst[8 + i] = T[i];
  double P1[9], G1[3], C1[3], D1, P2[9], G2[3], C2[3], D2;
  wb_block(T, WB_NT, R, P1, G1, C1, &D1);
  wb_block(mS, 4, R, P2, G2, C2, &D2);
  /* Loop.params: g1 = C1 G1 (numpy's einsum sums the three products as (p0 + p2) + p1) */
  p[%(o_g1)d] = (C1[0] * G1[0] + C1[2] * G1[2]) + C1[1] * G1[1];
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) { p[%(o_P1)d + 3 * j + i] = P1[3 * i + j]; p[%(o_P2)d + 3 * j + i] = P2[3 * i + j]; }
    p[%(o_G1)d + i] = G1[i]; p[%(o_C1)d + i] = C1[i]; p[%(o_G2)d + i] = G2[i]; p[%(o_C2)d + i] = C2[i];
  }
  p[%(o_D2)d] = D2;
  return 1;
}

/* test entry: the re-solve of n rows (verdict per row) */
CASADI_SYMBOL_EXPORT void wb_resolve_rows(long n, const double* th, double* rst, double* p, long* verdict)
{ for (long b = 0; b < n; b++) verdict[b] = wb_resolve(th + 3 * b, rst + WB_NRST * b, p + %(np)d * b); }
"""

# The chunk driver (C). The casadi-generated `loop_step(arg, res, iw, w, mem)` and its lane
# version `wb_step_lanes` precede it. Layouts: S (B, NS) state rows per scenario; X (NX, B) the
# address of each exogenous signal (N steps) of each scenario; P (B, NP) packed per-chunk parameters; O (NO, B, N) recorded outputs or NULL;
# thsol (B, 3) the estimates the RST controllers were solved at; ts (3) the nominal theta; jump
# (n_chunks) 1 where a plant jumps; with resolve != 0 the RST re-solves happen here: rst (B, NRST)
# the RST coefficients, thrst (B, 3) the estimates they were solved at (guarded rows keep theirs;
# read-only without resolve, and needed whenever log is given), log (n_chunks, B, NP + 3) or NULL:
# each chunk's parameter rows and thrst as it starts; orow (NO) the row of O (n_out rows) each
# output goes to (-1: not recorded). Indices are checked on entry: an out-of-range call returns a
# negative status (CompiledRunner raises RuntimeError), it never writes outside the buffers.
DRIVER = r"""
static const long WB_FIN[] = {%(fin)s};

static void wb_chunk_rows(long B, long N, long k0, long k1, long b0, double* S, const double* const* X,
                          const double* P, double* O, const long* orow)
{
  double x[%(nx)d], sn[%(ns)d], o[%(no)d], w[%(sz_w)d];
  casadi_int iw[%(sz_iw)d];
  const casadi_real* arg[3];
  casadi_real* res[2];
  for (long b = b0; b < B; b++) {
    double* s = S + b * %(ns)d;
    arg[0] = s; arg[1] = x; arg[2] = P + b * %(np)d; res[0] = sn; res[1] = o;
    for (long k = k0; k < k1; k++) {
      for (int j = 0; j < %(nx)d; j++) x[j] = X[j * B + b][k];
      loop_step(arg, res, iw, w, 0);
      memcpy(s, sn, sizeof sn);
      if (O) for (int j = 0; j < %(no)d; j++) if (orow[j] >= 0) O[(orow[j] * B + b) * N + k] = o[j];
    }
  }
}

static void wb_chunk_lanes(long B, long N, long k0, long k1, long g, double* S, const double* const* X,
                           const double* P, double* O, const long* orow)
{
  double sl[%(ns)d * WB_W], sn[%(ns)d * WB_W], xl[%(nx)d * WB_W], pl[%(np)d * WB_W], ol[%(no)d * WB_W];
  for (int l = 0; l < WB_W; l++) {
    for (int j = 0; j < %(ns)d; j++) sl[j * WB_W + l] = S[(g + l) * %(ns)d + j];
    for (int j = 0; j < %(np)d; j++) pl[j * WB_W + l] = P[(g + l) * %(np)d + j];
  }
  for (long k = k0; k < k1; k++) {
    for (int j = 0; j < %(nx)d; j++) for (int l = 0; l < WB_W; l++) xl[j * WB_W + l] = X[j * B + g + l][k];
    wb_step_lanes(sl, xl, pl, sn, ol);
    memcpy(sl, sn, sizeof sn);
    if (O) for (int j = 0; j < %(no)d; j++) if (orow[j] >= 0)
      for (int l = 0; l < WB_W; l++) O[(orow[j] * B + g + l) * N + k] = ol[j * WB_W + l];
  }
  for (int l = 0; l < WB_W; l++) for (int j = 0; j < %(ns)d; j++) S[(g + l) * %(ns)d + j] = sl[j * WB_W + l];
}

/* the sizes the caller's buffers must have: ns, nx, np, no, nrst */
CASADI_SYMBOL_EXPORT void wb_sizes(long* out)
{ out[0] = %(ns)d; out[1] = %(nx)d; out[2] = %(np)d; out[3] = %(no)d; out[4] = WB_NRST; }

/* Returns the number of chunks run, or a negative error status (nothing stepped): WB_EARGS an index
   out of range (c0, max_chunks, bounds not nondecreasing within [0, N], an orow beyond the n_out rows
   of O), WB_ENULL a buffer the call needs is NULL (thrst is read whenever log is given, and written
   with rst when resolve is set), WB_ENOMEM no memory for the re-solve rows. */
#define WB_EARGS (-1)
#define WB_ENULL (-2)
#define WB_ENOMEM (-3)
CASADI_SYMBOL_EXPORT long wb_run(long B, long N, const long* bounds, long n_chunks, long c0,
                                 long max_chunks, double* S, const double* const* X, double* P,
                                 double* O, double* thsol, const double* ts, double rel,
                                 double limit, const unsigned char* jump, long resolve, double* rst,
                                 double* thrst, double* log, long* n_resolved, const long* orow, long n_out)
{
  long c = c0, done = 0, nres = 0;
  if (n_resolved) *n_resolved = 0;
  if (B < 1 || N < 1 || n_chunks < 1 || c0 < 0 || c0 >= n_chunks || max_chunks < 1) return WB_EARGS;
  if (!bounds || !S || !X || !P || !thsol || !ts || !jump || !orow) return WB_ENULL;
  if ((log && !thrst) || (resolve && (!rst || !thrst))) return WB_ENULL;
  if (bounds[0] < 0 || bounds[n_chunks] > N) return WB_EARGS;
  for (long i = 0; i < n_chunks; i++) if (bounds[i + 1] < bounds[i]) return WB_EARGS;
  if (O) for (int j = 0; j < %(no)d; j++) if (orow[j] < -1 || orow[j] >= n_out) return WB_EARGS;
  for (long i = 0; i < %(nx)d * B; i++) if (!X[i]) return WB_ENULL;
  /* verdict is written at every trigger test, with or without the re-solve here */
  long* verdict = (long*)malloc(sizeof(long) * B);
  double* tmp = resolve ? (double*)malloc(sizeof(double) * B * (%(np)d + WB_NRST + 4)) : 0;
  if (!verdict || (resolve && !tmp)) { free(tmp); free(verdict); return WB_ENOMEM; }
  for (;;) {
    long k0 = bounds[c], k1 = bounds[c + 1];
    if (log) for (long b = 0; b < B; b++) {
      double* row = log + (c * B + b) * (%(np)d + 3);
      memcpy(row, P + b * %(np)d, sizeof(double) * %(np)d);
      memcpy(row + %(np)d, thrst + 3 * b, sizeof(double) * 3);
    }
    long g = 0;
    if (B >= WB_W) for (; g + WB_W <= B; g += WB_W) wb_chunk_lanes(B, N, k0, k1, g, S, X, P, O, orow);
    wb_chunk_rows(B, N, k0, k1, g, S, X, P, O, orow);
    c++; done++;
    if (c >= n_chunks || done >= max_chunks || jump[c]) break;
    int stop = 0;
    for (long b = 0; b < B && !stop; b++) {
      const double* s = S + b * %(ns)d;
      /* the engine's divergence check: non-finite xp, th, xK, xC1 or |x_r| beyond the limit */
      for (unsigned j = 0; j < sizeof WB_FIN / sizeof WB_FIN[0]; j++) if (!isfinite(s[WB_FIN[j]])) stop = 1;
      if (fabs(s[%(xp)d]) > limit) stop = 1;
    }
    if (stop) break;
    /* the engine's re-solve trigger, the same operations in the same order */
    for (long b = 0; b < B && !stop; b++) {
      const double* s = S + b * %(ns)d;
      int trig = 0;
      for (int j = 0; j < 3; j++)
        if (fabs(s[%(th)d + j] * ts[j] - thsol[b * 3 + j]) / fabs(ts[j]) > rel) trig = 1;
      verdict[b] = -2;                 /* not triggered */
      if (!trig) continue;
      if (!resolve) { stop = 1; break; }
      double* th = tmp + b * (%(np)d + WB_NRST + 4);
      for (int j = 0; j < 3; j++) th[j] = s[%(th)d + j] * ts[j];
      memcpy(th + 3 + WB_NRST, P + b * %(np)d, sizeof(double) * %(np)d);
      verdict[b] = wb_resolve(th, th + 3, th + 3 + WB_NRST);
      /* undecided, or the guard verdict changes (an event): the engine re-solves this boundary */
      if (verdict[b] < 0 || (verdict[b] == 1) != (P[b * %(np)d + %(o_guard)d] > 0.5)) stop = 1;
    }
    if (stop) break;
    if (resolve) for (long b = 0; b < B; b++) {
      if (verdict[b] == -2) continue;
      double* th = tmp + b * (%(np)d + WB_NRST + 4);
      memcpy(thsol + 3 * b, th, sizeof(double) * 3);
      if (verdict[b] == 1) {
        memcpy(thrst + 3 * b, th, sizeof(double) * 3);
        memcpy(rst + WB_NRST * b, th + 3, sizeof(double) * WB_NRST);
        memcpy(P + b * %(np)d, th + 3 + WB_NRST, sizeof(double) * %(np)d);
      }
      nres++;
    }
  }
  free(tmp); free(verdict);
  if (n_resolved) *n_resolved = nres;
  return done;
}
"""

# The lane version of casadi's step: the same statements on GCC/clang vector types of WB_W
# doubles (one scenario per lane), so that each lane computes the scalar step's numbers: +, -, *, /
# are the same IEEE operations lane by lane (no contraction: -ffp-contract=off), comparisons and
# selections are masks, fmin/fmax compare-and-select with fmin/fmax's NaN rule (the sign of a zero
# result of a (+0, -0) pair aside), other functions run lane by lane. Compiled for AVX2 and the
# baseline (target_clones: the loader picks), so one cached library serves every x86-64 machine.
# A statement the rewrite does not know leaves the scalar step to run the lanes one by one.
LANE_HEAD = r"""
#include <string.h>
#define WB_W 4
typedef double wb_v __attribute__((vector_size(32)));
typedef long long wb_m __attribute__((vector_size(32)));
typedef double wb_vu __attribute__((vector_size(32), aligned(8)));
#define WB_LD(p) (*(const wb_vu*)(p))
#define WB_ST(p, v) (*(wb_vu*)(p) = (v))
#define WB_ONE ((wb_v){1.0, 1.0, 1.0, 1.0})
#define WB_SPLAT(c) ((wb_v){c, c, c, c})
#define WB_SEL(m, a, b) ((wb_v)(((wb_m)(a) & (m)) | ((wb_m)(b) & ~(m))))
#define WB_MASKED(m, a) ((wb_v)((wb_m)(a) & (m)))
#define WB_IF0(c, a) WB_MASKED((c) != 0.0, a)
#define WB_B(m) WB_MASKED(m, WB_ONE)
#define WB_MAX(x, y) WB_SEL((y) != (y), x, WB_SEL((x) > (y), x, y))
#define WB_MIN(x, y) WB_SEL((y) != (y), x, WB_SEL((x) < (y), x, y))
#define WB_FABS(x) ((wb_v)((wb_m)(x) & ~(wb_m){(long long)1 << 63, (long long)1 << 63, (long long)1 << 63, (long long)1 << 63}))
#define WB_MAP(f, x) ({ wb_v _r, _x = (x); for (int _l = 0; _l < WB_W; _l++) _r[_l] = f(_x[_l]); _r; })
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
__attribute__((target_clones("avx2", "default")))
#endif
static void wb_step_lanes(const double* restrict s_in, const double* restrict x_in, const double* restrict p_in,
                          double* restrict s_out, double* restrict o_out)
{
"""

# the statements casadi prints for the operations of an exact-ops trace, and their lane forms
_A = r"(a\d+)"
_LANE_RULES = [
    (re.compile(rf"\({_A}\?{_A}:0\)"), r"WB_IF0(\1, \2)"),
    (re.compile(rf"\(!{_A}\)"), r"WB_B(\1 == 0.0)"),
    (re.compile(rf"\({_A}(<=|<|==|!=){_A}\)"), r"WB_B(\1 \2 \3)"),
    (re.compile(rf"\({_A}&&{_A}\)"), r"WB_B((\1 != 0.0) & (\2 != 0.0))"),
    (re.compile(rf"\({_A}\|\|{_A}\)"), r"WB_B((\1 != 0.0) | (\2 != 0.0))"),
    (re.compile(rf"casadi_fmax\({_A},{_A}\)"), r"WB_MAX(\1, \2)"),
    (re.compile(rf"casadi_fmin\({_A},{_A}\)"), r"WB_MIN(\1, \2)"),
    (re.compile(rf"casadi_fabs\({_A}\)"), r"WB_FABS(\1)"),
    (re.compile(rf"casadi_sq\({_A}\)"), r"(\1*\1)"),
    (re.compile(rf"\b(sqrt|floor|ceil|exp|log|sin|cos|tan|tanh|atan|round)\({_A}\)"), r"WB_MAP(\1, \2)"),
]
_LANE_PLAIN = re.compile(rf"{_A}=(?:\({_A}[-+*/]{_A}\)|\(-{_A}\)|\((?:2\.|1\.)[*/]{_A}\)|{_A}|WB_\w+\(.*\)|\({_A}\*{_A}\));")
_LANE_CONST = re.compile(rf"{_A}=(-?(?:\d+\.?\d*(?:e[-+]?\d+)?|\.\d+(?:e[-+]?\d+)?|inf|nan|INFINITY|NAN));")


def _lane_body(dump: str):
    """The statements of casadi's ``casadi_f0`` (the step) rewritten for :data:`LANE_HEAD`, or None
    when a statement is not one the rewrite knows."""
    a = dump.index("static int casadi_f0(")
    body = dump[dump.index("{", a) + 1:dump.index("\n}\n", a)].replace("  return 0;\n", "").replace(
        "  return 0;", "")
    ins = {"0": "s_in", "1": "x_in", "2": "p_in"}
    outs = {"0": "s_out", "1": "o_out"}
    body = re.sub(r"^  casadi_real ", "  wb_v ", body, flags=re.M)
    body = re.sub(r"^  (a\d+)=arg\[(\d)\]\? arg\[\d\]\[(\d+)\] : 0;$",
                  lambda m: f"  {m[1]}=WB_LD({ins[m[2]]}+{m[3]}*WB_W);", body, flags=re.M)
    body = re.sub(r"^  if \(res\[(\d)\]!=0\) res\[\d\]\[(\d+)\]=(a\d+);$",
                  lambda m: f"  WB_ST({outs[m[1]]}+{m[2]}*WB_W, {m[3]});", body, flags=re.M)
    body = re.sub(r"^  " + _LANE_CONST.pattern[:-1] + ";$", r"  \1=WB_SPLAT(\2);", body, flags=re.M)
    for rx, rep in _LANE_RULES:
        body = rx.sub(rep, body)
    ok = re.compile(r"  (?:wb_v a\d+(?:, a\d+)*;|" + _LANE_PLAIN.pattern + r"|WB_ST\((?:s_out|o_out)\+\d+\*WB_W, a\d+\);)")
    for ln in body.splitlines():
        if ln.strip() and not ok.fullmatch(ln):
            return None
    return body


# without the rewrite: the scalar step, lane by lane (the same numbers, no vector speed)
LANE_SCALAR = r"""
#define WB_W 4
static void wb_step_lanes(const double* restrict s_in, const double* restrict x_in, const double* restrict p_in,
                          double* restrict s_out, double* restrict o_out)
{
  double s[%(ns)d], x[%(nx)d], p[%(np)d], sn[%(ns)d], o[%(no)d], w[%(sz_w)d];
  casadi_int iw[%(sz_iw)d];
  const casadi_real* arg[3] = {s, x, p};
  casadi_real* res[2] = {sn, o};
  for (int l = 0; l < WB_W; l++) {
    for (int j = 0; j < %(ns)d; j++) s[j] = s_in[j * WB_W + l];
    for (int j = 0; j < %(nx)d; j++) x[j] = x_in[j * WB_W + l];
    for (int j = 0; j < %(np)d; j++) p[j] = p_in[j * WB_W + l];
    loop_step(arg, res, iw, w, 0);
    for (int j = 0; j < %(ns)d; j++) s_out[j * WB_W + l] = sn[j];
    for (int j = 0; j < %(no)d; j++) o_out[j * WB_W + l] = o[j];
  }
}
"""


def find_compiler():
    """Path of the C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH; None if none."""
    for name in filter(None, (os.environ.get("CC"), "cc", "gcc", "clang")):
        path = shutil.which(name)
        if path:
            return path
    return None


def cache_folder() -> Path:
    """Where the compiled libraries are kept."""
    return user_cache_dir() / "sim"


def _hex(v) -> str:
    """A double as an exact C literal."""
    v = float(v)
    return float.hex(v) if math.isfinite(v) else ("INFINITY" if v > 0 else "-INFINITY") if not math.isnan(v) else "NAN"


def resolve_constants(L):
    """The design's constants of the RST re-solve for the C code, or None when the loop's RST
    structure is not the one the C re-solve is written for (first-order G_f, T of at most 4
    coefficients); the engine then re-solves in numpy."""
    gnum, gden, Am, Bm = design_polynomials(L.design)
    if len(gnum) != 1 or len(gden) != 2 or not 1 <= len(Bm) <= 4 or len(Am) != 7:
        return None
    Ac = np.polymul(Am, gden)                 # rst_solve's A_m A_o (A_o = den(G_f))
    bnom = L.design.plant.b
    n = 3
    wk = [W0 ** float(k) for k in range(n, -1, -1)]
    return {"nT": len(Bm), "gd0": _hex(gden[0]), "gd1": _hex(gden[1]), "gn0": _hex(gnum[0]), "bnom": _hex(bnom),
            "bmin": _hex(L.design.mrac.b_min_fraction * abs(bnom)), "h": _hex(L.h), "w0": _hex(W0),
            "wn": _hex(W0 ** n), "wk": ", ".join(map(_hex, wk)), "ac": ", ".join(_hex(v) for v in Ac[1:]),
            "bm": ", ".join(map(_hex, Bm))}


def source(F, L, offsets) -> str:
    """C source of the step function ``F`` (casadi), its lane version, the RST re-solve and the
    chunk driver for loop ``L``; ``offsets``: each per-chunk parameter's offset in the packed row
    (:func:`workbench.sim.compiled.param_offsets`)."""
    import casadi as ca  # heavy; only the compiled path needs it

    cg = ca.CodeGenerator("wb_loop", {"with_header": False, "casadi_real": "double",
                                      "casadi_int": "long long int"})
    cg.add(F)
    dump = cg.dump()
    off, i = {}, 0
    for k, n in L.sizes.items():
        off[k] = (i, n)
        i += n
    fin = [off[k][0] + j for k in ("xp", "th", "xK", "xC1") for j in range(off[k][1])]
    poff = offsets
    fmt = {"fin": ", ".join(map(str, fin)) or "0", "ns": F.nnz_in(0), "nx": F.nnz_in(1),
           "np": F.nnz_in(2), "no": F.nnz_out(1), "sz_w": F.sz_w() + 1, "sz_iw": F.sz_iw() + 1,
           "xp": off["xp"][0], "th": off["th"][0], **{"o_" + k: v for k, v in poff.items()}}
    consts = resolve_constants(L)
    rs = RESOLVE % {**fmt, **consts} if consts is not None else (
        "#define WB_NRST 11\nstatic int wb_resolve(const double* th, double* rst, double* p) { return -1; }\n"
        "CASADI_SYMBOL_EXPORT void wb_set_blas(void* g, void* s) {}\n"
        "CASADI_SYMBOL_EXPORT void wb_resolve_rows(long n, const double* th, double* rst, double* p, long* v)"
        " { for (long b = 0; b < n; b++) v[b] = -1; }\n#include <stdlib.h>\n")
    body = _lane_body(dump)
    lanes = LANE_HEAD + body + "\n}\n" if body is not None else "#include <string.h>\n" + LANE_SCALAR % fmt
    return dump + lanes + rs + DRIVER % fmt


def _key(src: str, cc: str) -> str:
    import casadi as ca  # heavy; only the compiled path needs it

    st = os.stat(cc)
    ident = "\n".join([src, ca.__version__, cc, str(st.st_size), str(st.st_mtime_ns), " ".join(FLAGS),
                       platform.machine(), platform.system()])
    return hashlib.sha256(ident.encode()).hexdigest()[:32]


_LOADED: dict = {}


def library(F, L, offsets):
    """The compiled library of loop ``L`` (step function ``F``), built on a cache miss.

    Returns
    -------
    (ctypes.CDLL or None, str)
        The library and its path, or None and why not (no compiler, compiler error).
    """
    cc = find_compiler()
    if cc is None:
        return None, "no C compiler found ($CC, cc, gcc, clang)"
    src = source(F, L, offsets)
    key = _key(src, cc)
    if key in _LOADED:
        return _LOADED[key]
    folder = cache_folder()
    target = folder / f"loop_{key}.so"
    if not target.exists():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as tmp:
                c_file = Path(tmp) / "loop.c"
                c_file.write_text(src)
                so = Path(tmp) / "loop.so"
                p = subprocess.run([cc, *FLAGS, "-o", str(so), str(c_file), "-lm"], capture_output=True,
                                   text=True, timeout=300)
                if p.returncode != 0:
                    return None, f"{cc} failed: {p.stderr.strip().splitlines()[-1] if p.stderr.strip() else p.returncode}"
                os.replace(so, target)       # atomic: concurrent builders each rename a whole library
        except (OSError, subprocess.SubprocessError) as exc:
            return None, f"could not build the simulator library in {folder}: {exc}"
    return _load(target, key)


def _load(target, key):
    """The library at ``target`` loaded and its entry points typed (once per process)."""
    if key in _LOADED:
        return _LOADED[key]
    lib = ctypes.CDLL(str(target))
    fn = lib.wb_run
    dp, lp = ctypes.c_void_p, ctypes.c_long
    fn.argtypes = [lp, lp, dp, lp, lp, lp, dp, dp, dp, dp, dp, dp, ctypes.c_double, ctypes.c_double, dp,
                   lp, dp, dp, dp, dp, dp, lp]
    fn.restype = lp
    lib.wb_sizes.argtypes = [dp]
    lib.wb_sizes.restype = None
    lib.wb_resolve_rows.argtypes = [lp, dp, dp, dp, dp]
    lib.wb_resolve_rows.restype = None
    lib.wb_set_blas.argtypes = [dp, dp]
    lib.wb_set_blas.restype = None
    _LOADED[key] = (lib, str(target))
    return _LOADED[key]


def library_by_fingerprint(fp):
    """The library recorded for loop fingerprint ``fp`` (:func:`remember_fingerprint`), loaded,
    or None when none is recorded or its file is gone: the caller then traces and builds. Without
    a C compiler also None: the backend is the same whatever the cache holds (the VM, with its
    notice)."""
    if find_compiler() is None:
        return None
    index = cache_folder() / "index" / fp
    try:
        name = index.read_text().strip()
    except OSError:
        return None
    target = cache_folder() / name
    if not (name.startswith("loop_") and name.endswith(".so") and target.exists()):
        return None
    return _load(target, name[len("loop_"):-len(".so")])


def remember_fingerprint(fp, path):
    """Record that loop fingerprint ``fp`` has the library at ``path`` (atomic; best effort: a
    read-only cache only costs the next run a trace)."""
    folder = cache_folder() / "index"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{fp}.{os.getpid()}"
        tmp.write_text(Path(path).name)
        os.replace(tmp, folder / fp)
    except OSError:
        pass
