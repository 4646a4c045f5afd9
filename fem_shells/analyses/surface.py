"""The self-intersection guard: the model has no contact, so a state whose deformed surface
passes through itself is refused, and the last state without one is kept.

Checked at every converged state of the equilibrium's load steps and of the cycle, and at
every candidate landing of a cycle's jump.
"""
from __future__ import annotations

from fem_shells import compat
from fem_shells.physics.shell import model_shape_arrays
from fem_shells.shapes import intersection  # by module: tests replace self_intersections


class SelfIntersectionError(RuntimeError):
    """The deformed surface passes through itself (the model has no contact); ``step``, ``load``."""

    def __init__(self, message, step=None, load=None):
        super().__init__(message)
        self.step, self.load = step, load


class SurfaceGuard:
    """Stops a run whose deformed surface intersects itself, keeping the last good state.

    ``check(step, load)`` after each converged state: the P1 sub-triangulation of the
    deformed mesh (gathered on rank 0) is tested with
    :func:`fem_shells.shapes.intersection.self_intersections`; a clean state is
    remembered, an intersecting one is replaced by the last clean state (state and
    pressure) and :class:`SelfIntersectionError` says where and at which load."""

    def __init__(self, model):
        self.model = model
        self._keep()

    def _keep(self):
        self.good = self.model.snapshot()

    def crossing(self):
        """(number of crossing triangle pairs, a point near the first) of the current state, or None."""
        model = self.model
        points, cells, disp = model_shape_arrays(model)
        found = None
        if model.comm.rank == 0:
            tri = intersection.p1_triangles(cells, compat.geometry_degree(model.mesh))
            pairs = intersection.self_intersections(points + disp, tri)
            if len(pairs):
                where = (points + disp)[tri[pairs[0, 0]]].mean(axis=0)
                found = (len(pairs), [round(float(c), 6) for c in where])
        return model.comm.bcast(found, root=0)

    def restore(self):
        """Put the model back at the last state without intersection."""
        self.model.restore(self.good)

    def check(self, step=None, load=None):
        found = self.crossing()
        if found is None:
            self._keep()
            return
        model = self.model
        state = (float(model.pressure.value), model.volume() / model.reference_volume)
        self.restore()
        raise SelfIntersectionError(
            f"the deformed surface intersects itself at step {step}, load {load:.6g} (p = {state[0]:.6g}, "
            f"V/V0 = {state[1]:.6g}): {found[0]} triangle pairs cross, the first near {found[1]}; the model "
            f"has no contact, so the run stops; the last state without intersection is kept "
            f"(p = {self.good[1]:.6g})", step=step, load=load)
