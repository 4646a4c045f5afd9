"""The stress-free sphere along its path: stability counts and the first bifurcation.

Numbers fixed independently of the continuation code:
- the negative count of the tangent by MUMPS LDLᵀ inertia equals the count of
  negative eigenvalues from SLEPc's dense LAPACK solver, and at the rest state
  it is exactly the number of σ dofs (the HHJ σ block is negative definite);
- the path up to the first critical point is the uniform solution
  φ = λ(p) X (theory.uniform_equilibrium_stretch, a 1-d root);
- the first critical point is the uniform branch's instability: its pressure agrees (to
  the mesh error) with the exact bifurcation of the uniform branch, det H_l(λ(p), p) = 0
  of the harmonic Hessian of the energy (theory.harmonic_energy_matrix), with the same l;
  as a bifurcation, also with the linear buckling of the FEM model re-linearised just
  below it; as a fold (the meshed sphere is imperfect), below that level.
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from fem_shells import compat
from fem_shells.analyses.path import PathTracer, ShellPathProblem
from fem_shells.mesh import sphere_mesh
from fem_shells.physics import theory
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.continuation import ArcLengthContinuation
from fem_shells.solvers.newton import solve_equilibrium

GAMMA = 1e3


def exact_uniform_bifurcation(params, lmax=12):
    """(p, l): the lowest p where det H_l(λ(p), p) = 0 along the uniform branch, l = 2..lmax."""
    Y, nu, k, R = params.young, params.poisson, params.bending, params.radius

    def det(p, l):
        lam = theory.uniform_equilibrium_stretch(p, Y, nu, k, R)
        return np.linalg.det(theory.harmonic_energy_matrix(l, Y, nu, k, lam, p, R))

    pc = params.critical_pressure
    best = (math.inf, None)
    grid = np.linspace(0.5 * pc, 1.5 * pc, 101)
    for l in range(2, lmax + 1):
        d = [det(p, l) for p in grid]
        for i in range(len(grid) - 1):
            if d[i] > 0 >= d[i + 1]:
                best = min(best, (brentq(det, grid[i], grid[i + 1], args=(l,), xtol=1e-14), l))
                break
    return best


def _dense_negative_count(A):
    """Negative eigenvalues of the symmetric matrix A by SLEPc's dense LAPACK solver."""
    from slepc4py import SLEPc

    eps = SLEPc.EPS().create(A.getComm())
    eps.setOperators(A)
    eps.setType("lapack")
    eps.setProblemType(SLEPc.EPS.ProblemType.HEP)
    n = A.getSize()[0]
    eps.setDimensions(nev=n)
    eps.solve()
    values = np.array([eps.getEigenvalue(i).real for i in range(eps.getConverged())])
    eps.destroy()
    assert len(values) == n
    return int(np.sum(values < 0)), np.min(np.abs(values)) / np.max(np.abs(values))


def test_inertia_matches_slepc_dense_count():
    """MUMPS inertia = SLEPc (LAPACK) negative count: at p = 0 (exactly the σ dofs) and on the
    path past its first critical point (σ dofs + the modes that crossed).  On this coarse mesh
    (h = 0.6) the discrete sphere is imperfect enough that its first critical point is a fold."""
    mesh = sphere_mesh(size=0.6, degree=2)
    params = ShellParameters.from_gamma(GAMMA)
    model = ShellModel(mesh, params)
    prob = ShellPathProblem(model)
    cont = ArcLengthContinuation(prob, pressure_scale=params.critical_pressure, ds=0.15, ds_max=0.15)
    pts = [cont.start()]
    while pts[-1].negative_pressure == 0 and len(pts) < 40:
        pts.append(cont.step())
    assert pts[0].negative_pressure == 0 and pts[-1].negative_pressure > 0
    for pt, state in ((pts[0], None), (pts[-1], compat.petsc_vec(model.state).copy())):
        if state is None:
            compat.petsc_vec(model.state).set(0.0)
            model.state.x.scatter_forward()
            model.pressure.value = 0.0
        else:
            state.copy(compat.petsc_vec(model.state))
            model.state.x.scatter_forward()
            model.pressure.value = pt.pressure
        neg, zero, _ = cont._inertia()
        A = model.assemble_jacobian()
        dense, gap = _dense_negative_count(A)
        A.destroy()
        assert zero == 0 and gap > 1e-12
        assert neg == dense and neg - prob.saddle_negatives == pt.negative_pressure, (neg, dense)
    cont.destroy()


def _sphere_tracer(out, max_steps, switch, stop=None, gamma=GAMMA, size=0.3, control="pressure",
                   until_volume_ratio=0.0, target_iterations=4, bending_model="koiter", ds_max=0.15):
    """The stress-free sphere at ``gamma`` on a mesh of ``size`` and a PathTracer from p = 0 in steps
    of 0.15 p_c (at most ``ds_max``)."""
    mesh = sphere_mesh(size=size, degree=2)
    params = ShellParameters.from_gamma(gamma, bending_model=bending_model)
    model = ShellModel(mesh, params)
    settings = dict(ds=min(0.15, ds_max), ds_min=1e-6, ds_max=ds_max, target_iterations=target_iterations, max_steps=max_steps,
                    until_pressure=0.0, until_volume_ratio=until_volume_ratio, direction="increasing",
                    switch=switch,
                    switch_ds=0.02, locate_tol=1e-3)
    tracer = PathTracer(model, settings, out, control=control, pressure_scale=params.critical_pressure,
                        xdmf=False, stop=stop)
    return model, params, tracer


@pytest.fixture(scope="module", params=[(GAMMA, 0.3), pytest.param((1e4, 0.1), marks=pytest.mark.slow)],
                ids=["gamma1e3", "gamma1e4"])
def sphere_path(request, tmp_path_factory):
    """The path of the stress-free sphere up to its first critical point: γ = 10³ on h = 0.3 (CI),
    γ = 10⁴ on h = 0.1 (six elements per critical wavelength 2πR γ^(-1/4), slow)."""
    gamma, size = request.param

    def first_critical(pt):
        return "critical" if tracer.critical else None

    model, params, tracer = _sphere_tracer(tmp_path_factory.mktemp("sphere_path"), 30, False, first_critical,
                                           gamma=gamma, size=size)
    summary = tracer.run()
    tracer.destroy()
    return model, params, summary


def test_sphere_path_is_uniform_until_the_first_critical_point(sphere_path):
    model, params, summary = sphere_path
    crit = summary["critical_points"][0]
    stable = [p for p in summary["points"] if p["pressure"] < crit["pressure"]]
    assert len(stable) >= 5 and all(p["negative"] == 0 for p in stable)
    for p in stable:
        lam = theory.uniform_equilibrium_stretch(p["pressure"], params.young, params.poisson, params.bending)
        assert abs(p["volume_ratio"] - lam**3) < 2e-5, (p["pressure"], p["volume_ratio"], lam**3)


def test_first_critical_point_is_the_uniform_branch_bifurcation(sphere_path):
    model, params, summary = sphere_path
    crit = summary["critical_points"][0]
    # the meshed sphere is an imperfect one, and an imperfect bifurcation is a fold just below
    # p*: traced in the short steps the continuation's guards take near it, the h = 0.3 mesh
    # shows the fold of p at −2.6e-4 of p* (a longer step used to pass it and read the count's
    # change as a bifurcation at +1.7e-4); either way the critical point is the uniform
    # branch's l = 5 instability at p*, which the lines below check
    assert crit["type"] in ("bifurcation", "fold")
    p_exact, l_exact = exact_uniform_bifurcation(params)
    assert crit["l"] == l_exact
    # measured −2.6e-4 at h = 0.3 (the FEM levels are ~4e-4 above theory at h = 0.15)
    assert abs(crit["pressure"] / p_exact - 1) < 2e-3, (crit["pressure"], p_exact)
    # the located point against the FEM model's own linear buckling re-linearised about the
    # uniform state just below it (Δp = 0.2 % of p: the linearisation error is a small fraction
    # of Δp), solved afresh from the rest state (the located state itself has left the uniform
    # branch by 3.6e-5 in V near the fold)
    from fem_shells.analyses.buckling import linear_buckling

    p0 = 0.998 * crit["pressure"]
    model.state.x.array[:] = 0.0
    model.state.x.scatter_forward()
    solve_equilibrium(model, pressure=p0, steps=4)
    lam = theory.uniform_equilibrium_stretch(p0, params.young, params.poisson, params.bending)
    assert abs(model.volume() / model.reference_volume - lam**3) < 2e-5     # on the uniform branch
    res = linear_buckling(model, 2 * l_exact + 1)
    p_lin = min(m["pressure"] for m in res.levels)
    # the located point is known to within its bracket (arc length >= |Δp|/p_c): 1.5e-3 p_c
    # at γ = 10⁴, where the located point lies 1.1e-3 above the FEM's own level
    tol = max(1e-3 * p_lin, (crit["bracket"] or 0.0) * params.critical_pressure)
    if crit["type"] == "bifurcation":
        assert abs(crit["pressure"] - p_lin) < tol, (crit["pressure"], p_lin, tol)
    else:   # an imperfect bifurcation: the fold comes below the level of the (near-)perfect branch
        assert crit["pressure"] < p_lin + tol, (crit["pressure"], p_lin, tol)   # measured 1.7e-3 below


@pytest.mark.slow
def test_switching_at_the_bifurcation_follows_the_unstable_buckled_branch(tmp_path):
    """After switching along the first critical mode the pressure falls, the branch is unstable
    under pressure control and encloses less volume than the uniform state at the same p."""
    model, params, tracer = _sphere_tracer(tmp_path, 12, True)
    summary = tracer.run()
    tracer.destroy()
    crit = summary["critical_points"][0]
    assert crit["type"] == "bifurcation" and crit.get("switched")
    after = [p for p in summary["points"] if p["branch"] == 1]
    assert len(after) >= 3
    pressures = [p["pressure"] for p in after]
    # the switch starts from the located state just past the bifurcation (its bracket end)
    assert all(b < a for a, b in zip(pressures, pressures[1:])) and pressures[0] < crit["located_pressure"]
    for p in after:
        assert p["negative"] > 0
        lam = theory.uniform_equilibrium_stretch(p["pressure"], params.young, params.poisson, params.bending)
        # below the uniform branch by more than 5 × the FEM's error on it (4e-6 at h = 0.3)
        assert p["volume_ratio"] < lam**3 - 2e-5, (p["pressure"], p["volume_ratio"], lam**3)


@pytest.mark.slow
def test_volume_controlled_path_continues_past_the_switch(tmp_path):
    """Under volume control the first critical point is the same bifurcation (the constraint
    dV·δw = 0 removes only the l = 0 direction, and the first mode is l = 5), the tracer switches
    onto the buckled branch and the path goes on past the switch, without a fold in V within
    14 steps, at pressures below the bifurcation and volumes below the uniform branch's at the
    same pressure.  (A first version also asserted that V decreases along the switched branch;
    it failed: near the bifurcation the buckled branch of the sphere does not run to smaller V.)"""
    model, params, tracer = _sphere_tracer(tmp_path, 14, True, control="volume")
    summary = tracer.run()
    tracer.destroy()
    crit = summary["critical_points"][0]
    p_exact, l_exact = exact_uniform_bifurcation(params)
    assert crit["type"] == "bifurcation" and crit.get("switched") and crit["l"] == l_exact
    assert abs(crit["pressure"] / p_exact - 1) < 2e-3
    assert all(c["type"] != "fold" for c in summary["critical_points"])
    after = [p for p in summary["points"] if p["branch"] == 1]
    assert len(after) >= 5
    for p in after:
        assert p["pressure"] < crit["located_pressure"]
        lam = theory.uniform_equilibrium_stretch(p["pressure"], params.young, params.poisson, params.bending)
        assert p["volume_ratio"] < lam**3 - 2e-5, (p["pressure"], p["volume_ratio"], lam**3)


@pytest.mark.slow
def test_volume_controlled_path_stops_at_the_unsplit_multiplet(tmp_path):
    """Without switching, the path stops at a multiple bifurcation instead of crawling on.

    On h = 0.1 (37 038 dofs) the mesh splits the sphere's l = 5 multiplet by less than the
    count guard's shortest step, so the count jumps by 2l + 1 = 11 in one step; beyond it the
    next multiplet (l = 6 at 0.985 p_c) comes in split fragments and the steps used to fall
    to 2.6e-4 and stay there (the path ran to max_steps).  The bifurcation is the exact one of
    the uniform branch; the stop comes at once, with the reason."""
    model, params, tracer = _sphere_tracer(tmp_path, 24, False, size=0.1, control="volume")
    summary = tracer.run()
    tracer.destroy()
    p_exact, l_exact = exact_uniform_bifurcation(params)
    assert summary["stop"] == "multiple_bifurcation"
    (crit,) = summary["critical_points"]
    assert crit["type"] == "bifurcation" and crit["l"] == l_exact
    assert crit["multiplicity"] == 2 * l_exact + 1
    assert abs(crit["pressure"] / p_exact - 1) < 2e-3, (crit["pressure"], p_exact)
    assert "switch = true" in crit["stop"]
    assert summary["points"][-1]["step"] == crit["step"]


@pytest.mark.slow
def test_switch_at_the_multiplet_follows_the_axisymmetric_dimple_to_0_8(tmp_path):
    """With switch = "axisymmetric" the h = 0.1 sphere leaves its 11-fold l = 5 bifurcation
    along the C∞v ray and follows the dimple branch under volume control to V/V0 = 0.8, its
    axis held by the phase conditions on the two rotations ⊥ z.

    Independent references: the axisymmetric equilibria of the same energy
    (physics/axisymmetric.py, converged to 1e-7): the branch's fold in V and its pressure at
    V/V0 = 0.85 and 0.8 agree to the FEM's mesh error (measured: +3.3e-4 at the fold, +0.13 %
    at 0.85 and 0.8, with 1.8 elements across the rim's width γ^(-1/4) R; tolerance 0.5 %,
    four times that, since the mesh fixes the error's size, not its sign); the pressure
    falls from the first point; the change of shape from the fundamental branch's last point
    before the bifurcation stays axisymmetric about z (m ≠ 0 share of its harmonic power below 1e-3: an exactly axisymmetric field's
    share on this mesh is its interpolation error; the unheld branch drifted to 9.8 % off its
    best axis); every point is an equilibrium up to the force that holds its axis, ‖R‖ ≤
    1e-4 ‖p dV‖ (R re-assembled; ten times below the mesh's error of the pressure), and that
    force is the multipliers' (‖R‖ − ‖Gμ‖ within the corrector's 1e-8)."""
    from fem_shells.physics import axisymmetric

    checks, fundamental = [], []

    def record(pt):
        if tracer.branch == 1:
            residual = model.assemble_residual().norm() / (abs(pt.pressure) * model.assemble_dvolume().norm())
            shift = model.state_vector.copy()
            shift.axpy(-1.0, fundamental[-1])
            checks.append((pt.pressure / params.critical_pressure, pt.volume_ratio, residual,
                           pt.extra["orbit_force"], tracer._symmetry_defect(shift, "C∞v")))
            shift.destroy()
        else:           # the last point of the fundamental branch before the bifurcation
            fundamental[:] = [model.state_vector.copy()]
        return None

    model, params, tracer = _sphere_tracer(tmp_path, 400, "axisymmetric", stop=record, size=0.1, control="volume",
                                           until_volume_ratio=0.8, target_iterations=7, ds_max=0.04)
    summary = tracer.run()
    tracer.destroy()
    assert summary["stop"] == "until_volume_ratio"
    crit = summary["critical_points"][0]
    assert crit["switched"] and crit["switch"] == "C∞v" and crit["multiplicity"] == 11
    pressures = [c[0] for c in checks]
    assert len(checks) >= 10 and all(b < a for a, b in zip(pressures, pressures[1:]))
    assert pressures[0] < crit["pressure_ratio"]
    assert max(c[2] for c in checks) < 1e-4, max(c[2] for c in checks)
    assert max(abs(c[2] - c[3]) for c in checks) < 1e-8
    assert max(c[4] for c in checks) < 1e-3, max(c[4] for c in checks)
    folds = [c for c in summary["critical_points"] if c["type"] == "fold"]
    reference = axisymmetric.dimple_branch(GAMMA, until_volume_ratio=0.8)
    (fold,) = [f for f in reference.folds if f["kind"] == "volume"]
    assert len(folds) == 1
    assert folds[0]["pressure_ratio"] == pytest.approx(fold["p"], rel=5e-3)
    assert folds[0]["volume_ratio"] == pytest.approx(fold["volume_ratio"], abs=1e-3)
    beyond = [(p["volume_ratio"], p["pressure_ratio"]) for p in summary["points"]
              if p["branch"] == 1 and p["pressure_ratio"] < folds[0]["pressure_ratio"]]      # V falls there
    for v in (0.85, 0.8):
        near = sorted(beyond, key=lambda q: abs(q[0] - v))[:3]       # quadratic through the 3 nearest
        fem = np.polyval(np.polyfit([q[0] for q in near], [q[1] for q in near], 2), v)
        assert fem == pytest.approx(axisymmetric.point_at_volume(reference, v)["p"], rel=5e-3)