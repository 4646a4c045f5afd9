"""Critical points of the arc-length continuation: folds and bifurcations located between two
path points, the critical modes, and the switch onto a bifurcating branch.

A fold of the control is a zero of the fold indicator (dp/ds under pressure control, dV/ds
under volume control), located by the Illinois (regula falsi) method on the arc σ of
corrected points between the two ends; a bifurcation is a change of the negative count
without a fold, located by bisection on the count.  The critical modes are the eigenvectors
of J nearest 0 (SLEPc shift-and-invert, MUMPS LU); a branch switch restarts the path at
the critical point along one of them, with the arc equation ⟨(d, 0), X − X*⟩ = ds.
"""
from __future__ import annotations

from slepc4py import SLEPc

from fem_shells.solvers.errors import SolverError


class CriticalPoints:
    """Location, critical modes and branch switching of
    :class:`~fem_shells.solvers.continuation.ArcLengthContinuation` (a base class: it corrects
    points with the continuation's corrector and restores its last point)."""

    def _at(self, sigma, base=None):
        """Corrected point at arc σ from the previous point: the state is left there; returns
        (fold indicator, PathPoint).  The predictor starts from ``base`` (a converged point
        between, a dict w, tw, p, tp, sigma: its state, unit tangent and arc from the previous
        point; default the previous point itself) along its tangent, by σ − base["sigma"], and
        the new tangent is oriented by base's."""
        prev = self._prev
        base = base or {"w": prev["w"], "tw": prev["tw"], "p": prev["p"], "tp": prev["tp"], "sigma": 0.0}
        base["w"].copy(self.w0)
        base["tw"].copy(self.tw)
        self.p0, self.tp = base["p"], base["tp"]
        self._anchor_orbit()
        its = self._correct(sigma - base["sigma"])
        self._tangent(base["tw"], base["tp"])
        self.arclength = prev["arclength"] + sigma
        pt = self._point(its)
        return self.fold_indicator(pt), pt

    def locate(self, kind: str, tol=1e-7, max_evaluations=60, of=None):
        """Locate the critical point between the previous and the last point.

        kind "fold": the zero of the fold indicator (dp/ds, or dV/ds under volume
        control; ``of`` = "pressure" or "volume" names the other: the maximum of p along a
        volume-controlled path is the zero of dp/ds) by the Illinois (regula falsi) method;
        "bifurcation": the change of the
        negative count by bisection (:meth:`_locate_bifurcation`).  ``tol``:
        bracket width in arc length.  Returns (PathPoint at the critical point, its state
        copy, tangent copy, t_p); the continuation is left at the last point as before.
        ``extra``: "bracket" (its final width) and "evaluations" (points corrected)."""
        if kind == "bifurcation":
            return self._locate_bifurcation(tol, max_evaluations)
        indicator = {None: self.fold_indicator, "pressure": lambda pt: pt.dp_ds, "volume": lambda pt: pt.dv_ds}[of]
        snap = self._snapshot()
        last = self.last
        a, b = 0.0, last.ds
        ga, gb = indicator(self._prev["point"]), indicator(last)
        best = (b, last)
        current = None
        side = 0
        evaluations = 0
        for _ in range(max_evaluations):
            if b - a <= tol:
                break
            m = (a * gb - b * ga) / (gb - ga)
            if not a < m < b:
                m = 0.5 * (a + b)
            m, pt = self._at_or_near(a, b, m)
            evaluations += 1
            current = m
            if pt is None:
                break
            best = (m, pt)
            gm = indicator(pt)
            if abs(gm) <= 1e-12:
                break
            if (gm > 0) == (ga > 0):
                a, ga = m, gm
                if side == -1:
                    gb *= 0.5
                side = -1
            else:
                b, gb = m, gm
                if side == +1:
                    ga *= 0.5
                side = +1
        sigma, pt = best
        if sigma != current:     # leave the state at the reported point
            _, pt = self._at(sigma)
            evaluations += 1
        state, tangent, tp = self.p.state_vector.copy(), self.tw.copy(), self.tp
        pt.extra.update(bracket=b - a, evaluations=evaluations)
        self._restore_snapshot(snap)
        return pt, state, tangent, tp

    def _at_or_near(self, a, b, m, bases=None):
        """The corrected point at arc m in (a, b), or, where Newton fails there (at a
        bifurcation the extended Jacobian is singular too and Newton's basin shrinks to
        nothing close to it), at 0.35 or 0.65 of the bracket: (arc, PathPoint), or (None, None)
        if all three fail.  ``bases``: the bracket ends as :meth:`_at` bases (the nearer one
        predicts); default: predict from the previous point."""
        for m in (m, a + 0.35 * (b - a), a + 0.65 * (b - a)):
            base = bases and min(bases, key=lambda e: abs(e["sigma"] - m))
            try:
                return m, self._at(m, base)[1]
            except SolverError:
                pass
        return None, None

    def _locate_bifurcation(self, tol, max_evaluations):
        """The bifurcation between the previous point (negative count n_a) and the last, by
        bisection on the count (a point with count n_a is before it) to a bracket of ``tol``.
        Each corrector predicts from the nearer bracket end, so its predictor error shrinks
        with the bracket; the count, not the eigenvalues of J nearest 0, decides the side
        (docs/theory.md, "Critical points").  The reported point is the bracket's far end, past
        the crossing; its ``extra["interpolated"]`` is the linear interpolation of the crossing
        between the bracket's ends by the eigenvalue of J crossing 0 (error O(bracket²))."""
        snap = self._snapshot()
        prev, last = self._prev["point"], self.last
        n_a = prev.negative(self.control)
        lo = {"w": self._prev["w"].copy(), "tw": self._prev["tw"].copy(), "p": self._prev["p"],
              "tp": self._prev["tp"], "sigma": 0.0, "point": prev}
        hi = {"w": snap["w"].copy(), "tw": snap["tw"].copy(), "p": snap["p"], "tp": snap["tp"],
              "sigma": last.ds, "point": last}
        evaluations = 0
        for _ in range(max_evaluations):
            if hi["sigma"] - lo["sigma"] <= tol:
                break
            m, pt = self._at_or_near(lo["sigma"], hi["sigma"], 0.5 * (lo["sigma"] + hi["sigma"]), bases=(lo, hi))
            evaluations += 1
            if pt is None:
                break
            new = {"w": self.p.state_vector.copy(), "tw": self.tw.copy(), "p": pt.pressure,
                   "tp": self.tp, "sigma": m, "point": pt}
            before = pt.negative(self.control) == n_a
            old = lo if before else hi
            old["w"].destroy()
            old["tw"].destroy()
            lo, hi = (new, hi) if before else (lo, new)
        pa, pt = lo["point"], hi["point"]
        # the bracket ends are regular points; the eigenvalue of J crossing 0 is linear in
        # the arc there: interpolate its zero (error O(bracket²))
        ga = min(self.critical_modes(lo["w"], 1, vectors=False)[0])
        kb = max(pt.negative(self.control) - n_a, 1)
        gb = min(self.critical_modes(hi["w"], kb + 1, vectors=False)[0])
        if ga > 0 > gb:
            t = ga / (ga - gb)
            pt.extra["interpolated"] = {"arclength": pa.arclength + t * (pt.arclength - pa.arclength),
                                        "pressure": pa.pressure + t * (pt.pressure - pa.pressure),
                                        "volume_ratio": pa.volume_ratio + t * (pt.volume_ratio - pa.volume_ratio),
                                        "eigenvalues": [ga, gb]}
        pt.extra.update(bracket=hi["sigma"] - lo["sigma"], evaluations=evaluations)
        lo["w"].destroy()
        lo["tw"].destroy()
        self._restore_snapshot(snap)
        return pt, hi["w"], hi["tw"], hi["tp"]

    def critical_modes(self, state, count, tol=1e-10, vectors=True):
        """The ``count`` eigenvectors of J nearest 0 at ``state`` (SLEPc shift-and-invert, MUMPS):
        the critical modes of a bifurcation.  Returns (eigenvalues, list of Vecs); the problem is
        left at the last point."""
        snap = self._snapshot()
        state.copy(self.p.state_vector)
        self.p.update_ghosts()
        self.p.assemble_jacobian(self.J)
        eps = SLEPc.EPS().create(self.comm)
        eps.setOperators(self.J)
        eps.setProblemType(SLEPc.EPS.ProblemType.HEP)
        eps.setDimensions(nev=count)
        eps.setTarget(0.0)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTolerances(tol=tol, max_it=500)
        st = eps.getST()
        st.setType("sinvert")
        st.setShift(0.0)
        ksp = st.getKSP()
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        eps.solve()
        values, out = [], []
        for i in range(min(eps.getConverged(), count)):
            v = self.J.createVecRight()
            values.append(eps.getEigenpair(i, v).real)
            if vectors:
                out.append(v)
            else:
                v.destroy()
        eps.destroy()
        self._J_fresh = True
        self._restore_snapshot(snap)
        return values, out

    def switch_branch(self, state, pressure, direction, direction_p=0.0) -> None:
        """Restart the path at ``state`` (at ``pressure``) along (``direction``, ``direction_p``)
        (a Vec in the state layout, e.g. a critical mode, and a load change): the next step's
        predictor is X* + ds t, t = (d, d_p)/|(d, d_p)|, and its arc equation ⟨t, X − X*⟩ = ds."""
        state.copy(self.w0)
        self.p0 = float(pressure)
        self._anchor_orbit()
        direction.copy(self.tw)
        nrm = self.norm(self.tw, direction_p)
        self.tw.scale(1.0 / nrm)
        self.tp = direction_p / nrm
        self._restore_last()

    def fold_indicator(self, point) -> float:
        """dp/ds under pressure control, dV/ds under volume control, of a PathPoint."""
        return point.dp_ds if self.control == "pressure" else point.dv_ds
