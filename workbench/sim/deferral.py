"""Which of engage_check's refreshes no step can read before the row's next refresh.

``[supervisor] engage_check`` is refreshed for a row every :data:`~workbench.sim.engage.EVERY_S`
(:meth:`~workbench.sim.engage.EngagePredictor.refresh`): its test (``pay``, ``m2``) for a row under
H-infinity and, with ``abort_predicted``, H-infinity's predicted ratio ``qh`` for every row. Every
row's spectrum (an FFT of 4 s of record) is then due every 0.1 s, but the step reads those numbers
only in these places (:func:`~workbench.sim.supervisor.guard_step`):

* the gate's engagement, at a window end, multiplies ``pay`` into a product with ``confident``
  (the last finished window's ``e_max < e1``);
* the guard's engagement (``fire``) compares ``m2``; it needs ``settled``, H-infinity degraded
  for more than ``guard_settle_s / 5`` (``g_h``, grown by ``h`` a step at most, reset to 0 otherwise);
* ``qh``: under MRAC the abort compares it; under H-infinity it is only latched into ``g_qp``,
  which the abort reads after an engagement.

So for a row under H-infinity the numbers of a refresh are read before the next one only if the
row engages in between. It cannot, through the gate, when no window ends in the interval, or
when the one window end in it finds ``e_max`` (unchanged until then, the state's now) not below
``e1``; nor through the guard while ``g_h`` cannot pass ``guard_settle_s / 5``: with ``g_h = 0``
at the boundary, ``g_h`` after ``n`` steps is at most ``0 + h + ... + h`` (``n`` additions, rounded
as the step rounds them: ``Deferral.reach``). That bound is applied to all steps of the coming
run but its last (0.1 s of 0.5 ms steps from 0 is 0.1 + 7e-17, just past the threshold 0.1); the
last step's ``g_h`` is the state the run ends in, and where it is past the threshold the run is
repeated from its start with the row's numbers (:meth:`Deferral.missed`; rare: H-infinity degraded
on every step of the run). A refresh of such a row is deferred (``refresh(defer=...)``); at each
later stop before the row's next refresh the same bound is applied to the coming run, from the
row's ``g_h`` then, and where it fails the deferred numbers are computed
(:meth:`~workbench.sim.engage.EngagePredictor.evaluate_deferred`, from the inputs kept at the
refresh: the same numbers) before the run. A row that does engage therefore always runs on the
numbers the eager refresh would have given it, and a row that cannot leaves numbers nobody
reads: the run is the eager one bit for bit (``tests/sim/test_deferral.py``).

Not used where the per-chunk parameters are kept (a :class:`~workbench.sim.batch_result.RunSchedule`
replays ``pay`` in the relaxed tuning model).
"""

from __future__ import annotations

import numpy as np

from workbench.sim.engage import EVERY_S

__all__ = ["Deferral"]


class Deferral:
    """The deferral rule of one run (module docstring).

    Parameters
    ----------
    L : the :class:`~workbench.sim.step.Loop` (its ``guard_p``: ``gate``, ``g_settle``, ``e1``,
        ``e_scale``, ``h``).
    win_end : (N,) the window-end indicator of the run's steps (the same for every row).
    bounds : the chunk boundaries (steps).
    """

    def __init__(self, L, win_end, bounds):
        p = L.guard_p
        self.h = float(p["h"])
        self.every = EVERY_S / L.h                       # refresh's own comparison
        self.gate = bool(p["gate"])
        self.sc, self.e1 = p["e_scale"], p["e1"]
        # the guard settles only once g_h passes the smaller of its two thresholds (the step's products)
        self.thr = min(float(p["g_settle"]), 0.2 * p["g_settle"])
        self.bounds = np.asarray(bounds, np.int64)
        self.ends = np.concatenate([[0], np.cumsum(np.asarray(win_end) > 0.5)])   # window ends in [0, k)
        # reach[n]: g_h after n steps from 0, each adding h (the step's s.g_h + h, rounded the same way)
        n = 2 * int(np.ceil(self.every)) + int(np.max(np.diff(self.bounds), initial=1)) + 2
        reach = np.zeros(n + 1)
        for i in range(n):
            reach[i + 1] = reach[i] + self.h
        self.reach = reach
        self.pending = None                              # (B,) rows whose refresh is deferred

    def _quiet(self, k_s, k_e, s):
        """Rows whose guard cannot settle on the steps ``[k_s, k_e - 1)`` (``g_h`` 0 now and
        ``k_e - k_s - 1`` additions of ``h`` not past the threshold); the run's last step is
        checked after it (:meth:`missed`)."""
        n = int(k_e) - int(k_s) - 1
        if n >= self.reach.size:
            return np.zeros(s["g_h"].shape[1], bool)
        return (s["g_h"][0] == 0.0) & (self.reach[max(n, 0)] <= self.thr)

    def defer(self, k0, k_e, sigma, due, s):
        """The due rows (``due`` (B,) bool) at boundary ``k0`` whose refresh may be deferred, the
        coming run ending at ``k_e`` at the latest: under H-infinity, with a guard that cannot
        settle in that run, and no gate engagement possible before the row's next refresh."""
        B = sigma.shape[0]
        if self.pending is None:
            self.pending = np.zeros(B, bool)
        # the row's next refresh: the first boundary at least EVERY_S after this one (or the end)
        i = int(np.searchsorted(self.bounds, k0 + self.every, side="left"))
        k_next = int(self.bounds[min(i, self.bounds.size - 1)])
        n_we = int(self.ends[k_next] - self.ends[int(k0)])
        if n_we == 0:
            gate_shut = np.ones(B, bool)
        elif n_we == 1 and self.gate:
            # confident at that window end reads the state's e_max of now (supervisor.guard_step)
            gate_shut = ~(s["e_max"][0] / self.sc < self.e1 / self.sc)
        else:
            gate_shut = np.zeros(B, bool)
        out = due & (sigma < 0.5) & gate_shut & self._quiet(k0, k_e, s)
        self.pending = (self.pending & ~due) | out
        return out

    def needed(self, k_s, k_e, s):
        """The deferred rows whose numbers the coming run ``[k_s, k_e)`` could read (their guard could
        settle in it); they are no longer pending."""
        if self.pending is None or not self.pending.any():
            return np.zeros(0, np.int64)
        need = self.pending & ~self._quiet(k_s, k_e, s)
        self.pending = self.pending & ~need
        return np.flatnonzero(need)

    def missed(self, s):
        """The deferred rows whose guard could have settled on the last step of the run that ended
        in state ``s`` (its ``g_h``, that step's, past the threshold): the run must be repeated with
        their numbers. They are no longer pending."""
        miss = self.pending & ~(s["g_h"][0] <= self.thr)
        self.pending = self.pending & ~miss
        return np.flatnonzero(miss)
