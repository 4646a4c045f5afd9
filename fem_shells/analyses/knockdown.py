"""The knockdown of a shell: where its loading path under pressure control first loses stability.

An imperfect shell loaded by a growing pressure from rest follows one branch until the
first critical point on it, a limit point (fold: dp/ds = 0, the pressure's maximum) or a
bifurcation (the negative count of the tangent changes), where it buckles.  Its pressure
p_max over the classical p_c = 4√(κY)/R² is the knockdown factor κ_d = p_max/p_c (Koiter;
Hutchinson, Proc. R. Soc. A 2016).  For the perfect sphere the first critical point is the
bifurcation of the uniform branch (the `onset = "path"` of the buckling analysis).

:func:`knockdown` traces the path (``analyses.path.PathTracer``, file stem ``knockdown``:
knockdown.csv, knockdown.xdmf, checkpoints) from the current equilibrium, p increasing,
stops one point past the first critical point it locates, and reports it.
"""
from __future__ import annotations

from fem_shells.analyses.path import PathTracer


def knockdown_settings(section: dict) -> dict:
    """The tracer settings of ``[analysis.knockdown]``: a pressure-increasing path without
    switching, ending at ``until_pressure_ratio`` p_c when no critical point comes first; a
    corrector not converged in 2·target + 2 iterations is cut (outside Newton's quadratic
    basin, iterating on to 20 costs more than the halved step)."""
    return {"ds": section["ds"], "ds_min": 1e-6 * section["ds"], "ds_max": section["ds_max"],
            "target_iterations": section["target_iterations"], "max_steps": section["max_steps"],
            "max_it": 2 * section["target_iterations"] + 2,
            "until_pressure": 0.0, "until_volume_ratio": 0.0, "direction": "increasing", "switch": False,
            "switch_ds": section["ds"], "locate_tol": section["locate_tol"]}


def knockdown(model, section: dict, out, pressure_scale: float, petsc_options=None, xdmf=True, log=None,
              progress=None, resume=False) -> dict:
    """The first critical point of ``model``'s pressure-controlled path from its current state.

    Returns results.json["knockdown"]: ``found``; ``pressure``, ``ratio`` = p_max/p_c, ``type``
    ("fold" or "bifurcation"), ``l`` and ``l_fraction`` (the dominant spherical-harmonic degree of
    the mode taking over: the path's tangent at a fold, the critical eigenvectors at a
    bifurcation), ``multiplicity``, ``volume_ratio`` (V/V0 of the imperfect shell's own rest
    volume) of the first critical point; ``stop`` (why the path ended: "critical_point",
    "until_pressure", "max_steps"); ``points`` (the path's records) and ``critical_point`` (the
    path's full entry)."""
    settings = knockdown_settings(section)
    limit = section["until_pressure_ratio"] * pressure_scale
    holder = {}

    def stop(point):
        if holder["tracer"].critical:
            return "critical_point"
        return "until_pressure" if point.pressure >= limit else None

    tracer = PathTracer(model, settings, out, control="pressure", pressure_scale=pressure_scale,
                        petsc_options=petsc_options, xdmf=xdmf, results=None, log=log, progress=progress,
                        stop=stop, name="knockdown")
    holder["tracer"] = tracer
    try:
        summary = tracer.run(resume=resume)
    finally:
        tracer.destroy()
    out = {"found": bool(summary["critical_points"]), "stop": summary["stop"], "points": summary["points"]}
    if summary["critical_points"]:
        first = summary["critical_points"][0]
        out.update(pressure=first["pressure"], ratio=first["pressure_ratio"], type=first["type"], l=first["l"],
                   l_fraction=first["l_fraction"], multiplicity=first["multiplicity"],
                   volume_ratio=first["volume_ratio"], critical_point=first)
    return out
