"""C code of the loop, compiled once per loop structure and cached on disk.

:func:`library` turns the casadi trace of :func:`~workbench.sim.step.loop_step`
(:func:`~workbench.sim.compiled.symbolic_step`) into a shared library: casadi's
code generator writes the step as straight-line C, :data:`DRIVER` adds the loop
that runs it over whole RST chunks for every scenario of a batch (and on over the
following chunks while nothing needs Python: no re-solve, no plant jump, no
divergence, see :class:`~workbench.sim.compiled.CompiledRunner`), and the system
C compiler builds it.

The step is generated as two functions when it has a deferred block
(:meth:`~workbench.sim.ops.NumpyOps.deferred`: the box projection of ``[mrac] projection =
"box"``, about half of the step's operations, whose value is the estimate itself inside the box):
the step without it and the block (:func:`~workbench.sim.compiled.split_step`). The driver steps
the lane groups a few at a time, and runs the block only for the scenarios whose indicator says
it is needed, packed four at a time from any of those groups; the others get ``x + 0``, the value
of the whole trace there. The numbers are the whole trace's, bit for bit
(``tests/sim/test_compiled.py``).

The library is cached under :func:`workbench.artefacts.user_cache_dir` ``/sim``,
named by the SHA-256 of everything that determines it: the generated C source
(which holds the loop's sizes, options and constants), casadi's version, the
compiler's path, size and modification time, and :data:`FLAGS`. A second run with
the same loop loads the library without compiling. It is built under a temporary
name in the cache folder and renamed (atomic on POSIX): Dask workers compiling the
same hash at once each rename a complete library, and a reader never loads half of
one. :func:`build_lock` serializes the trace and build of one loop across processes (where
the platform has ``fcntl``): the tuning job's two workers start on the same candidate and
would otherwise each trace and compile its library (~3 CPU-s).

Without a C compiler (or when compiling fails) :func:`library` returns None with a
reason, and the caller falls back to casadi's virtual machine.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import platform
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from workbench.artefacts import user_cache_dir
from workbench.sim.rst import resolve_function, rst_structure

__all__ = ["FLAGS", "ROB_CALLBACK", "find_compiler", "library", "library_by_fingerprint", "remember_fingerprint", "source",
           "cache_folder"]

# -ffp-contract=off: no fused multiply-add, so every product and sum is rounded on its own as in
# casadi's virtual machine (the step's numbers are the VM's, and the lanes' those of the scalar
# step, bit for bit); no -ffast-math for the same reason. Of its parts only the two that change no
# value: -fno-math-errno (sqrt inlined without the errno path) and -fno-trapping-math (comparisons
# and selections may run on both branches; nothing traps by default), ~2 % of the step's time. No
# -march=native so that a cache folder shared by the machines of a cluster holds libraries each
# of them can load.
FLAGS = ("-O3", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math", "-fPIC", "-shared")

# The glue of the RST re-solve: the numbers come from `rst_resolve`, casadi's C of the trace of
# workbench.sim.rst (rst_design + rst_zoh, the definition the numpy engine evaluates too,
# workbench.sim.rst.resolve_function); this only moves them into the driver's buffers.
RESOLVE = r"""
#include <stdlib.h>
#define WB_NTH %(nth)d
#define WB_NRST %(nrst)d
#define WB_NFLD %(nfld)d

/* One row's re-solve: 1 solved (rst, the RST coefficients R S T, and the row's fields of the packed
   parameters p written), 0 the guard trips (nothing written). */
static int wb_resolve(const double* th, double* rst, double* p)
{
  double out[1 + WB_NRST + WB_NFLD], w[%(rs_w)d];
  casadi_int iw[%(rs_iw)d];
  const casadi_real* arg[1] = {th};
  casadi_real* res[1] = {out};
  rst_resolve(arg, res, iw, w, 0);
  if (!(out[0] > 0.5)) return 0;
  memcpy(rst, out + 1, sizeof(double) * WB_NRST);
  p[%(o_g1)d] = out[1 + WB_NRST];
  /* P1, G1, C1, P2, G2, C2, D2: consecutive in the packed row (compiled.par_shapes) */
  memcpy(p + %(o_P1)d, out + 2 + WB_NRST, sizeof(double) * (WB_NFLD - 1));
  return 1;
}

/* test entry: the re-solve of n rows (verdict per row) */
CASADI_SYMBOL_EXPORT void wb_resolve_rows(long n, const double* th, double* rst, double* p, long* verdict)
{ for (long b = 0; b < n; b++) verdict[b] = wb_resolve(th + WB_NTH * b, rst + WB_NRST * b, p + %(np)d * b); }
"""

# The chunk driver (C). The casadi-generated `loop_step(arg, res, iw, w, mem)` and its lane
# version `wb_step_lanes` precede it. Layouts: S (B, NS) state rows per scenario; X (NX, B) the
# address of each exogenous signal (N steps) of each scenario; P (B, NP) packed per-chunk parameters; O (NO, B, N) recorded outputs or NULL;
# thsol (B, NTH) the estimates the RST controllers were solved at; ts (NTH) the nominal theta; jump
# (n_chunks) 1 where a plant jumps; with resolve != 0 the RST re-solves happen here: rst (B, NRST)
# the RST coefficients, thrst (B, NTH) the estimates they were solved at (guarded rows keep theirs;
# read-only without resolve, and needed whenever log is given), log (n_chunks, B, NP + NTH) or NULL:
# each chunk's parameter rows and thrst as it starts; orow (NO) the row of O (n_out rows) each
# output goes to (-1: not recorded). Indices are checked on entry: an out-of-range call returns a
# negative status (CompiledRunner raises RuntimeError), it never writes outside the buffers.
DRIVER = r"""
static const long WB_FIN[] = {%(fin)s};

static void wb_chunk_rows(long B, long N, long k0, long k1, long b0, double* S, const double* const* X,
                          const double* P, double* O, const long* orow)
{
  double x[%(nx)d], sn[%(ns)d], o[%(no)d], w[%(sz_w)d], bin[WB_NBIN], same[1], bv[WB_NBLK];
  casadi_int iw[%(sz_iw)d];
  const casadi_real* arg[3];
  casadi_real* res[4];
  const casadi_real* barg[1] = {bin};
  casadi_real* bres[1] = {bv};
  (void)barg; (void)bres;
  for (long b = b0; b < B; b++) {
    double* s = S + b * %(ns)d;
    arg[0] = s; arg[1] = x; arg[2] = P + b * %(np)d; res[0] = sn; res[1] = o; res[2] = bin; res[3] = same;
    for (long k = k0; k < k1; k++) {
      for (int j = 0; j < %(nx)d; j++) x[j] = X[j * B + b][k];
      loop_step(arg, res, iw, w, 0);
#if WB_NBLK
      /* the deferred block (compiled.split_step): its value x + 0 where its indicator says so */
      if (same[0] > 0.5) { for (int q = 0; q < WB_NBLK; q++) sn[WB_SLOT[q]] = sn[WB_SLOT[q]] + 0.0; }
      else { wb_block(barg, bres, iw, w, 0); for (int q = 0; q < WB_NBLK; q++) sn[WB_SLOT[q]] = bv[q]; }
#endif
      memcpy(s, sn, sizeof sn);
      if (O) for (int j = 0; j < %(no)d; j++) if (orow[j] >= 0) O[(orow[j] * B + b) * N + k] = o[j];
    }
  }
}

/* The G groups of WB_W scenarios (rows 0 .. G WB_W - 1) through steps k0 .. k1, step by step for all
   groups: the lanes whose deferred block is needed (its indicator 0) are packed WB_W at a time from
   any groups and the block runs on the pack (each lane's numbers are its own whatever the packing).
   sl (G NS WB_W), pl (G NP WB_W): the caller's work buffers. */
static void wb_chunk_groups(long B, long N, long k0, long k1, long G, double* S, const double* const* X,
                            const double* P, double* O, const long* orow, double* sl, double* pl)
{
  /* WB_GG groups at a time, WB_KK steps at a time: their signals copied in and their outputs out
     in runs of consecutive samples (one sample of every row's signals a step is too many streams
     for the prefetcher and too many pages for the TLB) */
  /* (several groups at once only to fill the deferred block's packs: one at a time keeps a group's
     state in the first-level cache) */
  enum { NS = %(ns)d, NP = %(np)d, NX = %(nx)d, NO = %(no)d, WB_GG = WB_NBLK ? 8 : 1, WB_KK = 16 };
  static __thread double xs[WB_KK * WB_GG * NX * WB_W], os[WB_KK * WB_GG * NO * WB_W];
  double sn[NS * WB_W], bl[WB_NBIN * WB_W], ql[WB_W];
  double pin[WB_NBIN * WB_W], pout[WB_NBLK * WB_W + 1];
  long who[WB_W];
  int npk = 0;
  (void)pin; (void)pout; (void)who; (void)npk;
  for (long g = 0; g < G; g++) for (int l = 0; l < WB_W; l++) {
    long b = g * WB_W + l;
    for (int j = 0; j < NS; j++) sl[(g * NS + j) * WB_W + l] = S[b * NS + j];
    for (int j = 0; j < NP; j++) pl[(g * NP + j) * WB_W + l] = P[b * NP + j];
  }
  for (long g0 = 0; g0 < G; g0 += WB_GG) {
    long g1 = g0 + WB_GG < G ? g0 + WB_GG : G;
    for (long kk = k0; kk < k1; kk += WB_KK) {
      long nk = k1 - kk < WB_KK ? k1 - kk : WB_KK;
      for (long g = g0; g < g1; g++) for (int j = 0; j < NX; j++) for (int l = 0; l < WB_W; l++) {
        const double* src = X[j * B + g * WB_W + l] + kk;
        double* dst = xs + ((g - g0) * NX + j) * WB_W + l;
        for (long t = 0; t < nk; t++) dst[t * WB_GG * NX * WB_W] = src[t];
      }
      for (long t = 0; t < nk; t++) {
        for (long g = g0; g < g1; g++) {
          double* s = sl + g * NS * WB_W;
          wb_step_lanes(s, xs + (t * WB_GG + g - g0) * NX * WB_W, pl + g * NP * WB_W, sn,
                        os + (t * WB_GG + g - g0) * NO * WB_W, bl, ql);
          memcpy(s, sn, sizeof sn);
#if WB_NBLK
          /* the deferred block (compiled.split_step): x + 0 where its indicator says so, else packed */
          for (int l = 0; l < WB_W; l++) {
            if (ql[l] > 0.5) {
              for (int q = 0; q < WB_NBLK; q++) s[WB_SLOT[q] * WB_W + l] = s[WB_SLOT[q] * WB_W + l] + 0.0;
              continue;
            }
            for (int j = 0; j < WB_NBIN; j++) pin[j * WB_W + npk] = bl[j * WB_W + l];
            who[npk++] = g * WB_W + l;
            if (npk == WB_W) {
              wb_block_lanes(pin, pout);
              for (int m = 0; m < WB_W; m++) for (int q = 0; q < WB_NBLK; q++)
                sl[((who[m] / WB_W) * NS + WB_SLOT[q]) * WB_W + who[m] %% WB_W] = pout[q * WB_W + m];
              npk = 0;
            }
          }
#endif
        }
#if WB_NBLK
        if (npk) {
          /* a partial pack: its empty lanes repeat the first one (their values are not used) */
          for (int m = npk; m < WB_W; m++) for (int j = 0; j < WB_NBIN; j++) pin[j * WB_W + m] = pin[j * WB_W];
          wb_block_lanes(pin, pout);
          for (int m = 0; m < npk; m++) for (int q = 0; q < WB_NBLK; q++)
            sl[((who[m] / WB_W) * NS + WB_SLOT[q]) * WB_W + who[m] %% WB_W] = pout[q * WB_W + m];
          npk = 0;
        }
#endif
      }
      if (O) for (long g = g0; g < g1; g++) for (int j = 0; j < NO; j++) if (orow[j] >= 0)
        for (int l = 0; l < WB_W; l++) {
          double* dst = O + (orow[j] * B + g * WB_W + l) * N + kk;
          const double* src = os + ((g - g0) * NO + j) * WB_W + l;
          for (long t = 0; t < nk; t++) dst[t] = src[t * WB_GG * NO * WB_W];
        }
    }
  }
  for (long g = 0; g < G; g++) for (int l = 0; l < WB_W; l++)
    for (int j = 0; j < NS; j++) S[(g * WB_W + l) * NS + j] = sl[(g * NS + j) * WB_W + l];
}

/* the sizes the caller's buffers must have: ns, nx, np, no, nrst, nth */
CASADI_SYMBOL_EXPORT void wb_sizes(long* out)
{ out[0] = %(ns)d; out[1] = %(nx)d; out[2] = %(np)d; out[3] = %(no)d; out[4] = WB_NRST; out[5] = WB_NTH; }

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
                                 double* thrst, double* log, long* n_resolved, const long* orow, long n_out,
                                 double max_step, double gh_thr, double h_step,
                                 double (*rob_cb)(long, const double*, const double*), double* robv,
                                 double* stale)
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
  double* tmp = resolve ? (double*)malloc(sizeof(double) * B * (%(np)d + WB_NRST + WB_NTH)) : 0;
  /* the lane groups' state and parameter rows */
  long G = B / WB_W;
  double* sl = G ? (double*)malloc(sizeof(double) * (size_t)G * (%(ns)d + %(np)d) * WB_W) : 0;
  double* pl = sl ? sl + (size_t)G * %(ns)d * WB_W : 0;
  if (!verdict || (resolve && !tmp) || (G && !sl)) { free(sl); free(tmp); free(verdict); return WB_ENOMEM; }
  for (;;) {
    long k0 = bounds[c], k1 = bounds[c + 1];
    if (log) for (long b = 0; b < B; b++) {
      double* row = log + (c * B + b) * (%(np)d + WB_NTH);
      memcpy(row, P + b * %(np)d, sizeof(double) * %(np)d);
      memcpy(row + %(np)d, thrst + WB_NTH * b, sizeof(double) * WB_NTH);
    }
    if (G) wb_chunk_groups(B, N, k0, k1, G, S, X, P, O, orow, sl, pl);
    wb_chunk_rows(B, N, k0, k1, G * WB_W, S, X, P, O, orow);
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
      for (int j = 0; j < WB_NTH; j++)
        if (fabs(s[%(th)d + j] * ts[j] - thsol[b * WB_NTH + j]) / fabs(ts[j]) > rel) trig = 1;
      verdict[b] = -2;                 /* not triggered */
      if (!trig) continue;
      if (!resolve) { stop = 1; break; }
      double* th = tmp + b * (%(np)d + WB_NRST + WB_NTH);
      for (int j = 0; j < WB_NTH; j++) th[j] = s[%(th)d + j] * ts[j];
      /* [mrac] rst_max_step (max_step > 0): under MRAC an estimate that moved more than that is not
         applied, and the next chunk's hold flag makes the supervisor fall back (the engine's rule) */
      if (max_step > 0 && s[%(sigma)d] > 0.5) {
        int fast = 0;
        for (int j = 0; j < WB_NTH; j++) if (fabs(th[j] - thsol[b * WB_NTH + j]) / fabs(ts[j]) > max_step) fast = 1;
        if (fast) { verdict[b] = -3; continue; }
      }
      /* gh_thr > 0: the engine evaluates the guard's robust check of a re-solved row (sim/engine.py
         _fresh_rob); a row whose guard could engage before this run ends (time degraded g_h, up by
         h_step a step, beyond gh_thr) would read it: the engine re-solves it (with rob_cb the
         library asks for the check itself, below) */
      if (gh_thr > 0 && %(gh)d >= 0 && !rob_cb) {
        long kend = bounds[c0 + max_chunks < n_chunks ? c0 + max_chunks : n_chunks];
        if (s[%(gh)d] + (double)(kend - bounds[c] + 1) * h_step > gh_thr) { stop = 1; break; }
      }
      memcpy(th + WB_NTH + WB_NRST, P + b * %(np)d, sizeof(double) * %(np)d);
      verdict[b] = wb_resolve(th, th + WB_NTH, th + WB_NTH + WB_NRST);
    }
    if (stop) break;
    /* a row whose guard verdict changes (an event): applied here like the others (so that a
       scenario's run does not depend on the batch beside it), then the engine records it */
    int event = 0;
    if (resolve) for (long b = 0; b < B; b++) {
      if (verdict[b] == -2 || verdict[b] == -3) continue;
      double* th = tmp + b * (%(np)d + WB_NRST + WB_NTH);
      memcpy(thsol + WB_NTH * b, th, sizeof(double) * WB_NTH);
      if (verdict[b] == 1) {
        memcpy(thrst + WB_NTH * b, th, sizeof(double) * WB_NTH);
        memcpy(rst + WB_NRST * b, th + WB_NTH, sizeof(double) * WB_NRST);
        memcpy(P + b * %(np)d, th + WB_NTH + WB_NRST, sizeof(double) * %(np)d);
      }
      if ((verdict[b] == 1) != (P[b * %(np)d + %(o_guard)d] > 0.5)) {
        P[b * %(np)d + %(o_guard)d] = verdict[b] == 1 ? 1.0 : 0.0;
        event = 1;
      }
      nres++;
    }
    /* each boundary decides the hold of the chunk after it: set for the rows held above, cleared for
       every other row (after the re-solved rows' copies, which carry the finished chunk's flag) */
    if (resolve && max_step > 0) for (long b = 0; b < B; b++) P[b * %(np)d + %(o_hold)d] = verdict[b] == -3 ? 1.0 : 0.0;
    /* rob_cb: the robust check of each row whose RST has none yet (stale: re-solved here or before),
       asked for (the engine's function of the row's estimate and RST, _fresh_rob's) at the boundary
       before the first chunk in which its guard could read it (g_h + (chunk's steps + 1) h_step
       beyond gh_thr), written into its parameters; robv: each row's verdict asked for in this run,
       NaN again once the row is re-solved after it */
    if (resolve && rob_cb && gh_thr > 0 && %(gh)d >= 0 && stale) for (long b = 0; b < B; b++) {
      if (verdict[b] == 1) stale[b] = 1.0;
      if ((verdict[b] == 1 || verdict[b] == 0) && robv) robv[b] = NAN;
      if (!(stale[b] > 0.5)) continue;
      if (S[b * %(ns)d + %(gh)d] + (double)(bounds[c + 1] - bounds[c] + 1) * h_step > gh_thr) {
        double r = rob_cb(b, thrst + WB_NTH * b, rst + WB_NRST * b);
        P[b * %(np)d + %(o_rob)d] = r;
        stale[b] = 0.0;
        if (robv) robv[b] = r;
      }
    }
    if (event) break;
  }
  free(sl); free(tmp); free(verdict);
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
LANE_DEFS = r"""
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
"""

# a lane function's head: compiled for AVX2 and the baseline (the loader picks)
LANE_FN = r"""
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
__attribute__((target_clones("avx2", "default")))
#endif
static void %(name)s(%(params)s)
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


def _lane_body(dump: str, cfun: str, ins: dict, outs: dict):
    """The statements of casadi's ``cfun`` (``casadi_f0``: the step) rewritten for :data:`LANE_DEFS`
    (``ins`` / ``outs``: the lane buffer of each argument / result index), or None when a statement
    is not one the rewrite knows."""
    a = dump.index(f"static int {cfun}(")
    body = dump[dump.index("{", a) + 1:dump.index("\n}\n", a)].replace("  return 0;\n", "").replace(
        "  return 0;", "")
    body = re.sub(r"^  casadi_real ", "  wb_v ", body, flags=re.M)
    body = re.sub(r"^  (a\d+)=arg\[(\d)\]\? arg\[\d\]\[(\d+)\] : 0;$",
                  lambda m: f"  {m[1]}=WB_LD({ins[m[2]]}+{m[3]}*WB_W);", body, flags=re.M)
    body = re.sub(r"^  if \(res\[(\d)\]!=0\) res\[\d\]\[(\d+)\]=(a\d+);$",
                  lambda m: f"  WB_ST({outs[m[1]]}+{m[2]}*WB_W, {m[3]});", body, flags=re.M)
    body = re.sub(r"^  " + _LANE_CONST.pattern[:-1] + ";$", r"  \1=WB_SPLAT(\2);", body, flags=re.M)
    for rx, rep in _LANE_RULES:
        body = rx.sub(rep, body)
    names = "|".join(outs.values())
    ok = re.compile(r"  (?:wb_v a\d+(?:, a\d+)*;|" + _LANE_PLAIN.pattern + rf"|WB_ST\((?:{names})\+\d+\*WB_W, a\d+\);)")
    for ln in body.splitlines():
        if ln.strip() and not ok.fullmatch(ln):
            return None
    return body


def _lane_scalar(name, fun, ins, outs, sz_w, sz_iw):
    """A lane function that runs casadi's ``fun`` lane by lane (the same numbers, no vector speed):
    ``ins`` / ``outs`` the (buffer, length) of each argument / result."""
    params = ", ".join([f"const double* restrict {b}" for b, _ in ins] + [f"double* restrict {b}" for b, _ in outs])
    dec = " ".join(f"double v_{b}[{max(n, 1)}];" for b, n in ins + outs)
    lines = [f"static void {name}({params})", "{", f"  {dec}", f"  double w[{sz_w}];", f"  casadi_int iw[{sz_iw}];",
             "  const casadi_real* arg[] = {" + ", ".join(f"v_{b}" for b, _ in ins) + "};",
             "  casadi_real* res[] = {" + ", ".join(f"v_{b}" for b, _ in outs) + "};",
             "  for (int l = 0; l < WB_W; l++) {"]
    lines += [f"    for (int j = 0; j < {n}; j++) v_{b}[j] = {b}[j * WB_W + l];" for b, n in ins]
    lines += [f"    {fun}(arg, res, iw, w, 0);"]
    lines += [f"    for (int j = 0; j < {n}; j++) {b}[j * WB_W + l] = v_{b}[j];" for b, n in outs]
    lines += ["  }", "}", ""]
    return "\n".join(lines)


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


def _casadi_name(dump: str, name: str) -> str:
    """The ``casadi_fN`` behind the exported function ``name`` of a dump."""
    m = re.search(rf"CASADI_SYMBOL_EXPORT int {name}\(.*?\)\{{\s*return (casadi_f\d+)\(", dump, flags=re.S)
    if m is None:
        raise RuntimeError(f"casadi's generated code has no function {name}")
    return m[1]


def source(step, L, offsets) -> str:
    """C source of the step (:class:`~workbench.sim.compiled.SplitStep`: casadi functions of the step
    and of its deferred block), their lane versions, the RST re-solve and the chunk driver for loop
    ``L``; ``offsets``: each per-chunk parameter's offset in the packed row
    (:func:`workbench.sim.compiled.param_offsets`)."""
    import casadi as ca  # heavy; only the compiled path needs it

    F, Fb = step.main, step.block
    cg = ca.CodeGenerator("wb_loop", {"with_header": False, "casadi_real": "double",
                                      "casadi_int": "long long int"})
    Fr = resolve_function(L.design, L.h)
    cg.add(F)
    cg.add(Fr)
    if Fb is not None:
        cg.add(Fb)
    dump = cg.dump()
    off, i = {}, 0
    for k, n in L.sizes.items():
        off[k] = (i, n)
        i += n
    fin = [off[k][0] + j for k in ("xp", "th", "xK", "xC1") for j in range(off[k][1])]
    poff = offsets
    sz_w = max(F.sz_w(), Fb.sz_w() if Fb is not None else 0) + 1
    sz_iw = max(F.sz_iw(), Fb.sz_iw() if Fb is not None else 0) + 1
    nbin, nblk = (Fb.nnz_in(0), Fb.nnz_out(0)) if Fb is not None else (0, 0)
    fmt = {"fin": ", ".join(map(str, fin)) or "0", "ns": F.nnz_in(0), "nx": F.nnz_in(1),
           "np": F.nnz_in(2), "no": F.nnz_out(1), "sz_w": sz_w, "sz_iw": sz_iw,
           "xp": off["xp"][0], "th": off["th"][0], "sigma": off["sigma"][0],
           "gh": off["g_h"][0] if "g_h" in off else -1, **{"o_" + k: v for k, v in poff.items()}}
    st = rst_structure(L.design)
    nrst = (st.n_R + 1) + st.n_A + st.n_T
    nfld = Fr.nnz_out(0) - 1 - nrst
    rs = RESOLVE % {**fmt, "nth": st.n_theta, "nrst": nrst, "nfld": nfld, "rs_w": Fr.sz_w() + 1,
                    "rs_iw": Fr.sz_iw() + 1}
    # the deferred block's sizes and the rows of the next state it writes (none: WB_NBLK 0)
    blk = (f"#define WB_NBIN {max(nbin, 1)}\n#define WB_NBLK {nblk}\n"
           f"static const int WB_SLOT[] = {{{', '.join(map(str, step.slots)) or '0'}}};\n")
    ins = [("s_in", fmt["ns"]), ("x_in", fmt["nx"]), ("p_in", fmt["np"])]
    outs = [("s_out", fmt["ns"]), ("o_out", fmt["no"]), ("b_out", nbin), ("q_out", 1)]
    funs = [("wb_step_lanes", _casadi_name(dump, "loop_step"), ins, outs)]
    if Fb is not None:
        funs.append(("wb_block_lanes", _casadi_name(dump, "wb_block"), [("b_in", nbin)], [("v_out", nblk)]))
    bodies = [_lane_body(dump, cf, {str(j): b for j, (b, _) in enumerate(i_)}, {str(j): b for j, (b, _) in enumerate(o_)})
              for _, cf, i_, o_ in funs]
    lanes = LANE_DEFS + blk
    for (name, cf, i_, o_), body in zip(funs, bodies):
        if all(bd is not None for bd in bodies):
            params = ", ".join([f"const double* restrict {b}" for b, _ in i_] + [f"double* restrict {b}" for b, _ in o_])
            lanes += LANE_FN % {"name": name, "params": params} + body + "\n}\n"
        else:
            lanes += _lane_scalar(name, cf, i_, o_, sz_w, sz_iw)
    return dump + lanes + rs + DRIVER % fmt


def _key(src: str, cc: str) -> str:
    import casadi as ca  # heavy; only the compiled path needs it

    st = os.stat(cc)
    ident = "\n".join([src, ca.__version__, cc, str(st.st_size), str(st.st_mtime_ns), " ".join(FLAGS),
                       platform.machine(), platform.system()])
    return hashlib.sha256(ident.encode()).hexdigest()[:32]


_LOADED: dict = {}

# wb_run's rob_cb: (row, estimate (n_theta), RST coefficients R|S|T) -> the robust check's verdict 1/0
ROB_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_long, ctypes.POINTER(ctypes.c_double),
                                ctypes.POINTER(ctypes.c_double))


def library(step, L, offsets):
    """The compiled library of loop ``L`` (its step traced, :class:`~workbench.sim.compiled.SplitStep`),
    built on a cache miss.

    Returns
    -------
    (ctypes.CDLL or None, str)
        The library and its path, or None and why not (no compiler, compiler error).
    """
    cc = find_compiler()
    if cc is None:
        return None, "no C compiler found ($CC, cc, gcc, clang)"
    src = source(step, L, offsets)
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
                   lp, dp, dp, dp, dp, dp, lp, ctypes.c_double, ctypes.c_double, ctypes.c_double, ROB_CALLBACK, dp, dp]
    fn.restype = lp
    lib.wb_sizes.argtypes = [dp]
    lib.wb_sizes.restype = None
    lib.wb_resolve_rows.argtypes = [lp, dp, dp, dp, dp]
    lib.wb_resolve_rows.restype = None
    _LOADED[key] = (lib, str(target))
    return _LOADED[key]


@contextlib.contextmanager
def build_lock(fp):
    """An exclusive lock of the cache on loop fingerprint ``fp`` while its library is traced and
    built (``fcntl.flock`` on ``locks/FP``, beside ``index/``, which holds records only;
    released when the block ends, also on an error). Best effort: without ``fcntl`` or a writable cache the block runs unlocked (two
    builders then each rename a whole library, as before)."""
    try:
        import fcntl   # POSIX only: elsewhere concurrent builds stay possible (and safe)
    except ImportError:
        fcntl = None
    fh = None
    if fcntl is not None:
        try:
            folder = cache_folder() / "locks"
            folder.mkdir(parents=True, exist_ok=True)
            fh = open(folder / fp, "a")
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError:
            if fh is not None:
                fh.close()
            fh = None
    try:
        yield
    finally:
        if fh is not None:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()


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
