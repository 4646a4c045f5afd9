"""Linear buckling of the stress-free sphere against the mode-by-mode theory (fem_shells.physics.theory)."""
import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem

from fem_shells import compat
from fem_shells.physics import theory
from fem_shells.analyses.buckling import linear_buckling, tangent_eigenvalues
from fem_shells.mesh import sphere_mesh
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.eigen import block_krylov_levels, generalized_eigen, ldlt_factorisation, ldlt_solve

ROOT = Path(__file__).resolve().parents[1]

#: test meshes: (γ, element size / R)
TEST_MESH = {1e3: 0.15, 1e4: 0.1}


def run(gamma, size, nmodes, radius=1.0, comm=MPI.COMM_WORLD, **kw):
    mesh = sphere_mesh(radius, size * radius, 2, comm=comm)
    par = ShellParameters.from_gamma(gamma, radius=radius)
    model = ShellModel(mesh, par)
    return par, model, linear_buckling(model, nmodes, **kw)


def theory_p(par, l):
    return theory.buckling_pressure_l(l, par.young, par.poisson, par.bending, par.radius)


def test_generalized_eigen_small_pencil():
    """A x = λ B x with B singular and a constrained row: only the finite eigenvalues come out."""
    n = 6
    A = PETSc.Mat().createAIJ([n, n], nnz=1, comm=MPI.COMM_SELF)
    B = PETSc.Mat().createAIJ([n, n], nnz=1, comm=MPI.COMM_SELF)
    a = [2.0, -3.0, 5.0, 1.0, 7.0, 4.0]   # indefinite A
    b = [1.0, -1.0, 0.5, 0.0, 0.0, 2.0]   # singular, indefinite B
    for i in range(n):
        A[i, i] = a[i]
        B[i, i] = b[i]
    A.assemble(); B.assemble()
    res = generalized_eigen(A, B, 4, target=0.0)
    assert np.allclose(np.sort(res.values), np.sort([2.0, 3.0, 10.0, 2.0]), rtol=1e-10)
    assert np.all(np.abs(res.imag) < 1e-10)


def _levels(result):
    return {l: (p, m, f) for p, l, m, f in result.multiplets()}


@functools.lru_cache(maxsize=None)
def sphere_levels(gamma):
    """The theory's lowest four levels of the R = 1 sphere and the FEM's eigen-solve for as many
    modes on the test mesh of ``gamma``: solved once per module, for the tests that read them."""
    par = ShellParameters.from_gamma(gamma)
    expected = theory.buckling_levels(par.young, par.poisson, par.bending, 1.0, nlevels=4)
    return expected, run(gamma, TEST_MESH[gamma], sum(m for _, _, m in expected))


@pytest.mark.parametrize("gamma", [1e3, 1e4])
def test_levels_match_theory(gamma):
    """Lowest four l-levels: p_l within 1% of the formula, multiplicity 2l+1, spread < 1%,
    no l = 0 or 1 among them."""
    expected, (par, model, res) = sphere_levels(gamma)
    assert all(m["l"] >= 2 for m in res.levels)
    got = _levels(res)
    for p_th, l, mult in expected:
        assert l in got, f"level l={l} missing: {res.multiplets()}"
        p, m, frac = got[l]
        assert m == 2 * l + 1
        assert abs(p / p_th - 1) < 0.01
        ps = [x["pressure"] for x in res.levels if x["l"] == l]
        assert (max(ps) - min(ps)) / p < 0.01
        assert frac > 0.95


def test_minimum_at_gamma_1e4():
    """The lowest level: within 1% of the formula's minimum, which is p_c (1 + O(1/sqrt γ)):
    the exact linearisation lies 3.2% below 4 sqrt(κY)/R² at γ = 10^4 (docs/theory.md).
    (R = 1: the lowest of the four levels test_levels_match_theory solved for; any other R
    gives the same levels times 1/R, test_levels_scale_with_radius.)"""
    gamma = 1e4
    expected, (par, model, res) = sphere_levels(gamma)
    p_th = expected[0][0]
    p0 = res.levels[0]["pressure"]
    assert res.levels[0]["l"] in (9, 10)
    assert abs(p0 / p_th - 1) < 0.01
    assert abs(p0 / par.critical_pressure - 1) < 4.5 / math.sqrt(gamma)


def test_levels_scale_with_radius():
    """At fixed γ and Y the problem has one length, R: on the R = 1 mesh scaled by R (meshes of
    size h R are, to 1e-15 R, tests/test_mesh.py), κ = Y R²/γ and every level is p_l(1)/R
    (p_c = 4Y/(R√γ)), the same l, to the eigen-solve's accuracy (1e-8: far above round-off)."""
    unit = run(1e3, 0.3, 11)[2]
    scaled = run(1e3, 0.3, 11, radius=0.62)[2]
    assert [m["l"] for m in scaled.levels] == [m["l"] for m in unit.levels]
    assert [0.62 * m["pressure"] for m in scaled.levels] == pytest.approx([m["pressure"] for m in unit.levels],
                                                                         rel=1e-8)


#: eigenvalue error order of [P2]³ × HHJ1 on P2 geometry (docs/theory.md, "Convergence order of
#: the buckling pressures"): O(h^(2k)) from the elements (k = 2, the square of the energy-norm
#: order h^k) plus O(h^(k_g+1)) from the P2 geometry (k_g = 2): between 3 and 4 = 2k
EXPECTED_RATE = (3.0, 4.0)


def test_convergence_rate():
    """Error of the lowest level (l = 5, γ = 10³) vs h = 0.4, 0.3, 0.2: the fitted rate lies
    in the theory's range [k_g + 1, 2k] = [3, 4], with 0.3 of slack for the coarse meshes;
    errors fall monotonically."""
    gamma, sizes = 1e3, [0.4, 0.3, 0.2]
    errs = []
    for h in sizes:
        par, model, res = run(gamma, h, 11)
        lv = res.levels[0]
        errs.append(abs(lv["pressure"] / theory_p(par, lv["l"]) - 1))
    rate = np.polyfit(np.log(sizes), np.log(errs), 1)[0]
    assert errs == sorted(errs, reverse=True)
    low, high = EXPECTED_RATE
    assert low - 0.3 < rate < high + 0.3, (rate, errs)


def test_tangent_eigenvalues_positive_at_rest():
    par, model, _ = run(1e3, 0.3, 0)
    vals, res = tangent_eigenvalues(model, 4)
    assert len(vals) >= 4 and np.all(vals > 0)


@pytest.mark.mpi
def test_mpi_agrees(run_mpi, tmp_path):
    script = tmp_path / "b.py"
    out = tmp_path / "b.json"
    script.write_text(f"""
import json
from mpi4py import MPI
import sys; sys.path.insert(0, {str(ROOT)!r})
from tests.test_buckling import run
from fem_shells.analyses.buckling import linear_buckling
par, model, res = run(1e3, 0.3, 11)
vol = linear_buckling(model, 11, control="volume")
if MPI.COMM_WORLD.rank == 0:
    json.dump([[m["pressure"] for m in r.levels] for r in (res, vol)], open({str(out)!r}, "w"))
""")
    proc = run_mpi([script])
    assert proc.returncode == 0, proc.stderr[-3000:]
    par_p, par_v = json.loads(out.read_text())
    par, model, res = run(1e3, 0.3, 11, comm=MPI.COMM_SELF)
    ser = [m["pressure"] for m in res.levels]
    assert np.allclose(par_p, ser, rtol=1e-6)
    assert np.allclose(par_v, ser, rtol=1e-6)  # volume-bordered pencil, distributed


def test_volume_control_keeps_the_volume_and_the_l_ge_2_levels():
    """Bordered by g = dV/dw, the modes are volume preserving (gᵀx ≈ 0) and, since
    ∫w dA = 0 for l ≥ 2, the levels are those of pressure control."""
    par, model, free = run(1e3, 0.3, 11)
    bordered = linear_buckling(model, 11, control="volume")
    assert [m["l"] for m in bordered.levels] == [m["l"] for m in free.levels] == [5] * 11
    # rel 3e-8 (was 1e-8 before the g' border): on the discrete sphere g' = V''z is parallel
    # to g only up to the mesh, and the border now carries it
    assert [m["pressure"] for m in bordered.levels] == pytest.approx([m["pressure"] for m in free.levels],
                                                                      rel=3e-8)
    g = model.assemble_dvolume(bcs=[])  # the modes' rigid parts were removed: use the unpinned dV/dw
    for u in bordered.raw_modes:
        x = dolfinx.fem.Function(model.space)
        x.x.array[model.u_space[2]] = u.x.array
        # the border keeps (g + Δp g')ᵀx = 0, the volume at the perturbed state; g' ∥ g on the
        # sphere up to the mesh, so gᵀx is ~2e-6 |g||x| (the unbordered modes: ~6e-5)
        assert abs(compat.petsc_vec(x).dot(g)) < 1e-5 * g.norm() * compat.petsc_vec(x).norm()
    with pytest.raises(ValueError, match="control"):
        linear_buckling(model, 1, control="temperature")


def test_buckling_refuses_a_state_that_is_not_an_equilibrium():
    """Flat rest curvature: the rest sphere is not an equilibrium (bending pulls it in)."""
    mesh = sphere_mesh(1.0, 0.4, 2)
    model = ShellModel(mesh, ShellParameters.from_gamma(1e3, rest_curvature="flat"))
    with pytest.raises(ValueError, match="not an equilibrium"):
        linear_buckling(model, 11)


@pytest.mark.parametrize("rest, p_ratio", [("sphere", 0.5), ("flat", 0.0)])
def test_levels_about_prestressed_states_match_theory(rest, p_ratio):
    """About the uniform equilibrium at p0 (p0 = p_c/2 for the stress-free sphere; p0 = 0 for
    flat rest curvature, whose p = 0 state is a shrunk, prestressed sphere) the l = 5 level
    is the theory's p_l linearised about that state, within 1%."""
    from fem_shells.solvers.newton import solve_equilibrium

    par = ShellParameters.from_gamma(1e3, rest_curvature=rest)
    model = ShellModel(sphere_mesh(1.0, 0.3, 2), par)
    p0 = p_ratio * par.critical_pressure
    solve_equilibrium(model, pressure=p0, steps=2)
    res = linear_buckling(model, 11)
    p5 = theory.buckling_pressure_l(5, par.young, par.poisson, par.bending, 1.0, rest_curvature=rest,
                                    pressure=p0)
    assert [m["l"] for m in res.levels] == [5] * 11
    assert [m["pressure"] for m in res.levels] == pytest.approx([p5] * 11, rel=0.01)
    if rest == "sphere":  # the prestress matters: the level moved away from its p0 = 0 value
        assert abs(p5 / theory_p(par, 5) - 1) > 0.01


def test_last_multiplet_is_completed():
    """Asking for 7 modes of the l = 5 level about a given shift (0.85 p_c: the general,
    "lean" way) returns all 11: the edge count (LDLᵀ inertia just above the 7th) finds 11
    levels below it, so the solve is repeated with the margin."""
    par = ShellParameters.from_gamma(1e3)
    par, model, res = run(1e3, 0.3, 7, target=0.85 * par.critical_pressure)
    assert [m["l"] for m in res.levels] == [5] * 11 and res.levels[-1]["multiplicity"] == 11
    first, second = res.solve["eigensolves"]
    assert first["mode"] == "lean" and first["nev"] == 7
    assert first["levels_below_edge"] == 11 > first["found_below_edge"]
    assert second["mode"] == "margin" and second["nev"] > 11 and "edge" not in second


def test_a_whole_multiplet_takes_one_lean_solve():
    """Asking for the 11 modes of the l = 5 level about a given shift: one solve of nev = 11,
    and its edge count (the levels below 1 % above the last) is the 11 it found."""
    par = ShellParameters.from_gamma(1e3)
    par, model, res = run(1e3, 0.3, 11, target=0.85 * par.critical_pressure)
    assert [m["l"] for m in res.levels] == [5] * 11
    only, = res.solve["eigensolves"]
    assert only["mode"] == "lean"
    assert only["nev"] == 11 and only["levels_below_edge"] == only["found_below_edge"] == 11


@pytest.mark.parametrize("size, nmodes, edge_counted", [(0.25, 11, False), (0.3, 7, True)])
def test_the_uniform_sphere_is_solved_about_a_shift_above_its_multiplet(size, nmodes, edge_counted):
    """The stress-free sphere: the theory's l = 5 level at γ = 10³ (11 modes) lies 6 % below
    the next, so the shift goes 1.5 % above it and the inertia of its one factorisation
    counts the 11 levels below: one solve, all 11 found, even when 7 are asked. At h = 0.25
    the last level's edge (+1 %) is below the shift: nothing more. At h = 0.3 the mesh puts
    the levels 0.7 % above the theory's, past it: one numeric refactorisation there counts 11."""
    par, model, res = run(1e3, size, nmodes)
    (p5, l, mult), = theory.buckling_levels(par.young, par.poisson, par.bending, nlevels=1)
    assert (l, mult) == (5, 11)
    assert [m["l"] for m in res.levels] == [5] * 11
    only, = res.solve["eigensolves"]
    assert only["mode"] == "gap" and only["nev"] == 11
    assert only["shift"] == pytest.approx(1.015 * p5, rel=1e-12)
    assert only["levels_below_shift"] == only["found_below_shift"] == 11
    assert ("edge" in only) == edge_counted
    if edge_counted:
        assert only["levels_below_edge"] == only["found_below_edge"] == 11


def test_a_failed_solve_above_the_multiplet_falls_back_to_the_general_way(monkeypatch):
    """If the solve about the shift above the multiplet raises (here: made to), the levels
    come from the lean solve about the shift below them, and the record says so."""
    from fem_shells.analyses import buckling as ab
    from fem_shells.solvers.errors import SolverError

    calls = []

    def failing_first(*args, **kw):
        calls.append(kw["target"])
        if len(calls) == 1:
            raise SolverError("eigensolver: made to fail")
        return generalized_eigen(*args, **kw)

    monkeypatch.setattr(ab, "generalized_eigen", failing_first)
    par, model, res = run(1e3, 0.3, 11)
    gap, lean = res.solve["eigensolves"]
    assert gap["mode"] == "gap" and "made to fail" in gap["failed"]
    assert lean["mode"] == "lean" and lean["levels_below_edge"] == lean["found_below_edge"] == 11
    assert calls[1] < calls[0]          # the second shift lies below the levels, the first above
    assert [m["l"] for m in res.levels] == [5] * 11


def test_a_shell_that_is_not_the_uniform_sphere_takes_the_general_way():
    """A rest metric with ω ≠ 0 (here a constant ω = 0.01, the rest sphere scaled by e^ω: a
    prestress) is not the theory's case: no shift above the multiplet, the lean solve."""
    import dolfinx.fem as fem
    from fem_shells.analyses.buckling import _is_uniform_sphere
    from fem_shells.solvers.newton import solve_equilibrium

    par = ShellParameters.from_gamma(1e3)
    mesh = sphere_mesh(1.0, 0.3, 2)
    model = ShellModel(mesh, par)
    assert _is_uniform_sphere(model)
    model.set_displacement(lambda x: np.vstack([0.01 * x[0] * (1 + x[2]), 0 * x[1], 0 * x[2]]))
    assert not _is_uniform_sphere(model)   # a state that is not uniform
    scaled = ShellModel(mesh, par, omega=fem.Constant(mesh, PETSc.ScalarType(0.01)))
    assert not _is_uniform_sphere(scaled)
    solve_equilibrium(scaled, pressure=0.0, steps=1)
    res = linear_buckling(scaled, 5)
    assert res.solve["eigensolves"][0]["mode"] == "lean"


def test_the_automatic_shift_lies_below_the_lowest_level_at_small_gamma():
    """At γ = 10² the lowest level (l = 2, 0.68 p_c) lies far below p_c: the shift is 0.95 of
    the theory's level, not of p_c, so no level lies below it and the first solve stands."""
    par, model, res = run(1e2, 0.4, 5)
    (p2, l, mult), = theory.buckling_levels(par.young, par.poisson, par.bending, nlevels=1)
    assert l == 2 and p2 < 0.7 * par.critical_pressure
    only, = res.solve["eigensolves"]
    assert only["shift"] == pytest.approx(0.95 * p2, rel=1e-12) and only["levels_below_shift"] == 0
    assert [m["l"] for m in res.levels] == [2] * 5


def _diagonal_pencil(n: int = 200, a=None):
    """(A, B, a): A = diag(a), by default with n unevenly spaced a from 1 (n = 200: up to 3.5),
    B = I, so the λ are a."""
    a = 1.0 + np.arange(n) * 0.01 * (1 + 0.3 * np.sin(np.arange(n))) if a is None else np.asarray(a)
    n = len(a)
    A = PETSc.Mat().createAIJ([n, n], nnz=1, comm=MPI.COMM_SELF)
    B = PETSc.Mat().createAIJ([n, n], nnz=1, comm=MPI.COMM_SELF)
    for i in range(n):
        A[i, i] = a[i]
        B[i, i] = 1.0
    A.assemble(); B.assemble()
    return A, B, a


def test_generalized_eigen_reports_too_few_converged_pairs_and_the_inertia():
    """Too few converged pairs raise SolverError naming the count; with symmetric=True the
    LDLᵀ inertia of A - σB counts the eigenvalues below the shift (B = I: those < σ)."""
    from fem_shells.solvers.errors import SolverError

    A, B, a = _diagonal_pencil()
    with pytest.raises(SolverError, match=r"of 40 eigenpairs converged"):
        generalized_eigen(A, B, 40, target=0.0, ncv=41, max_it=1)
    res = generalized_eigen(A, B, 5, target=1.1, symmetric=True, same_pattern=True,
                            count_below=lambda values: values[-1] + 0.5)
    assert res.shift_inertia[0] == int(np.sum(a < 1.1))
    assert np.allclose(res.values, np.sort(a[np.argsort(np.abs(a - 1.1))[:5]]), rtol=1e-10)
    assert np.all(res.backward_errors < 1e-12)
    # the edge count: the shift-and-invert matrix refactored at s, its inertia the λ below s
    s_edge, inertia = res.edge_inertia
    assert s_edge == pytest.approx(res.values[-1] + 0.5)
    assert inertia[0] == int(np.sum(a < s_edge)) > 5 and inertia[2] == int(np.sum(a > s_edge))
    A.destroy(); B.destroy()


def _factorisations(run):
    """(numeric, symbolic) MUMPS LDLᵀ factorisations that ``run()`` performs (PETSc's log)."""
    PETSc.Log.begin()
    events = [PETSc.Log.Event(name) for name in ("MatCholFctrNum", "MatCholFctrSym")]
    before = [e.getPerfInfo()["count"] for e in events]
    result = run()
    return result, tuple(e.getPerfInfo()["count"] - b for e, b in zip(events, before))


def test_a_factorised_matrix_serves_the_solve_about_zero_without_a_second_factorisation():
    """A KSP whose LDLᵀ of A is done already is the shift-and-invert's solver about 0: no
    factorisation in the eigen-solve, the same eigenvalues as one that factorises A itself; about
    any other shift, or with another operator, it is refused."""
    A, B, a = _diagonal_pencil()
    plain, counts_plain = _factorisations(lambda: generalized_eigen(A, B, 5, target=0.0, symmetric=True))
    assert counts_plain == (1, 1)   # the count sees a factorisation
    with ldlt_factorisation(A) as ldlt:
        assert ldlt.inertia() == (0, 0, len(a))   # factorised here
        reused, counts = _factorisations(
            lambda: generalized_eigen(A, B, 5, target=0.0, symmetric=True, factorised=ldlt.ksp))
        with pytest.raises(ValueError, match="shift 0 only"):
            generalized_eigen(A, B, 5, target=0.5, symmetric=True, factorised=ldlt.ksp)
        with pytest.raises(ValueError, match="operator is A"):
            generalized_eigen(B, A, 5, target=0.0, symmetric=True, factorised=ldlt.ksp)
    assert counts == (0, 0)
    assert reused.values == pytest.approx(np.sort(a)[:5], rel=1e-10)
    assert reused.values == pytest.approx(plain.values, rel=1e-12)
    assert reused.shift_inertia == plain.shift_inertia == (0, 0, len(a))
    A.destroy(); B.destroy()


def test_block_krylov_estimates_the_lowest_levels_from_a_factorisation():
    """The probe of linear_buckling: block Krylov on A⁻¹B with the LDLᵀ of A, multi-RHS solves.
    A = diag(1, …, 5, then 195 values in [20, 40]), B = I: the 5 lowest λ are isolated, θ = 1/λ
    at least 4× the rest, so the estimates converge geometrically; it stops when they change by
    less than its rtol = 2e-3 from one block to the next, and they are then that close to the λ,
    after far fewer right-hand sides than n."""
    n = 200
    A, B, a = _diagonal_pencil(a=np.concatenate([np.arange(1.0, 6.0), np.linspace(20.0, 40.0, n - 5)]))
    with ldlt_factorisation(A) as ldlt:
        ldlt.inertia()
        estimates, solved = block_krylov_levels(ldlt.ksp.getPC().getFactorMatrix(), B, 5)
    assert estimates[:5] == pytest.approx(a[:5], rel=2e-3)
    assert estimates[5] > 15.0 and solved < n / 4
    A.destroy(); B.destroy()


def test_the_solve_about_zero_takes_the_z_solves_factorisation():
    """linear_buckling about Δp = 0 (the path onset's and an unstable base's shift) factorises the
    tangent K once: the LDLᵀ that solves K z = -dV/dw (and counts the base's inertia) is the
    shift-and-invert's solver too. Its levels are the automatic shift's (the l = 5 multiplet)."""
    par = ShellParameters.from_gamma(1e3)
    model = ShellModel(sphere_mesh(1.0, 0.3, 2), par)
    about0, counts = _factorisations(lambda: linear_buckling(model, 11, target=0.0))
    assert counts == (1, 1)
    only, = about0.solve["eigensolves"]
    assert only["mode"] == "margin" and only["shift"] == 0.0
    gap, counts_gap = _factorisations(lambda: linear_buckling(model, 11))
    assert counts_gap[0] >= 2   # the z solve's, then the shift's own (and the edge count's)
    assert [m["pressure"] for m in about0.levels] == pytest.approx([m["pressure"] for m in gap.levels], rel=1e-8)
    assert [m["l"] for m in about0.levels] == [5] * 11


def test_below_first_asks_every_eigenvalue_the_shift_counts_below_it():
    """With ``below_first`` the solve asks as many pairs as the inertia counts below the shift
    and ranks those first: all of them come out, the farthest below included, where the
    nearest-shift ranking takes the ones just above instead (B = I: the λ are A's diagonal)."""
    A, B, a = _diagonal_pencil()
    target = np.float64(1.1)   # a NumPy scalar, as a caller computes one, ranks as a float does
    below = np.sort(a[a < target])
    assert len(below) > 3 and np.min(a[a > target]) - target < target - below[0]
    nearest = generalized_eigen(A, B, len(below), target=target, symmetric=True, same_pattern=True)
    assert np.max(nearest.values) > target          # the nearest ranking trades the lowest away
    res = generalized_eigen(A, B, 3, target=target, symmetric=True, same_pattern=True,
                            below_first=lambda inertia: inertia[0])
    assert np.allclose(res.values, below, rtol=1e-10)
    A.destroy(); B.destroy()


@pytest.fixture(scope="module")
def icosahedral_shell():
    """(parameters, model) of an icosahedral shell at rest: 12 disclinations of charge +1,
    core a = 0.15, γ = 10³, flat rest curvature, h = 0.3 (linear_buckling leaves its state as it is)."""
    from fem_shells.analyses import metric as am
    from fem_shells.analyses.defects import ramp_rest_metric
    from fem_shells.physics.defects import layout_disclinations

    d = layout_disclinations("icosahedral")
    mesh = sphere_mesh(1.0, 0.3, 2, refine_points=[x.position for x in d], core_size=0.075, node_points=True)
    par = ShellParameters.from_gamma(1e3, rest_curvature="flat")
    model = ShellModel(mesh, par, omega=am.rest_conformal_factor(mesh, d, 0.15, 1.0, "fem"))
    ramp_rest_metric(model, d, steps=2, branch="outward")
    return par, model


def test_the_levels_of_a_defected_shell_take_one_solve_about_a_probed_shift(icosahedral_shell):
    """An icosahedral shell (12 disclinations, core a = 0.15, γ = 10³, flat rest curvature):
    its levels lie near 0.5 p_c, far below the automatic shift (0.95 of the uniform sphere's
    lowest level). No theory places them, so the z solve's factorisation estimates them first
    (block Krylov on K⁻¹B, the probe), to within 2 % (the triplet and the quadruplet lie 6 %
    apart); the shift goes 1.5 % above the 5th estimate and its inertia counts the 7 levels below
    it (the triplet and the whole quadruplet): one solve of nev 7, no refactorisation. About the
    automatic shift, given as target (no probe), the inertia counts every level below it and
    one solve asks them all, ranked below the shift first. Both give the levels of the slow,
    safe solve about Δp = 0 with the margin. By icosahedral symmetry the lowest come as a
    triplet (l = 3: T2u) and a quadruplet (l = 4: Gg), dimensions of irreducible
    representations of I_h."""
    par, model = icosahedral_shell
    res = linear_buckling(model, 5)
    probe = res.solve["shift_probe"]
    only, = res.solve["eigensolves"]
    assert probe["estimates"] == pytest.approx([m["pressure"] for m in res.levels[:5]], rel=2e-2)
    assert only["mode"] == "lean" and only["shift"] == probe["shift"] < probe["automatic_shift"]
    assert only["found_below_shift"] == only["levels_below_shift"] == only["nev"] == 7 and "edge" not in only
    automatic = linear_buckling(model, 5, target=probe["automatic_shift"])
    below, = automatic.solve["eigensolves"]
    assert automatic.solve["shift_probe"] is None and below["levels_below_shift"] > 7
    assert below["found_below_shift"] == below["levels_below_shift"] == below["nev"] and "edge" not in below
    safe = linear_buckling(model, 5, target=0.0, extra=20)
    assert safe.solve["eigensolves"][0]["mode"] == "margin"
    for other in (automatic, safe):
        assert [m["pressure"] for m in res.levels] == pytest.approx([m["pressure"] for m in other.levels], rel=1e-8)
    assert [(m["l"], m["multiplicity"]) for m in res.levels] == [(3, 3)] * 3 + [(4, 4)] * 4
    assert res.levels[-1]["pressure"] < 0.6 * par.critical_pressure < below["shift"]
    # a shift at 2 p_c lies above more levels than are worth asking (4 (nmodes + extra) = 80,
    # extra = 2 γ^{1/4} + 3 = 15): the count before the solve sends it about Δp = 0 at once
    capped = linear_buckling(model, 5, target=2.0 * par.critical_pressure)
    skipped, margin = capped.solve["eigensolves"]
    assert skipped["levels_below_shift"] > 4 * (5 + 15) and "skipped" in skipped
    assert "iterations" not in skipped and margin["mode"] == "margin" and margin["shift"] == 0.0
    assert [m["pressure"] for m in capped.levels] == pytest.approx([m["pressure"] for m in res.levels], rel=1e-8)


def test_a_probe_that_fails_leaves_the_automatic_shift(icosahedral_shell, monkeypatch):
    """If the probe raises (here: made to), the solve goes about the automatic shift, as with no
    probe, the record says why, and the levels are the same."""
    from fem_shells.analyses import buckling as ab

    def failing(*args, **kw):
        raise np.linalg.LinAlgError("made to fail")

    par, model = icosahedral_shell
    probed = linear_buckling(model, 5)
    monkeypatch.setattr(ab, "block_krylov_levels", failing)
    res = linear_buckling(model, 5)
    probe = res.solve["shift_probe"]
    assert "made to fail" in probe["failed"] and probe["shift"] == probe["automatic_shift"]
    only, = res.solve["eigensolves"]
    assert only["shift"] == probe["automatic_shift"] and only["levels_below_shift"] > 7
    assert [m["pressure"] for m in res.levels] == pytest.approx([m["pressure"] for m in probed.levels], rel=1e-8)


def test_levels_below_a_shift_that_do_not_converge_send_the_solve_about_zero(icosahedral_shell):
    """The icosahedral shell of the test above with a shift at 1.3 p_c: some 50 levels lie below
    it (fewer than the cap of 80), the lowest of them far from the shift amid the dense band near
    p_c, and Krylov–Schur does not converge them all within ``BELOW_FIRST_RESTARTS``. The failed
    solve is recorded and the levels come from the solve about Δp = 0, equal to those of the
    automatic shift."""
    from fem_shells.analyses import buckling as ab

    par, model = icosahedral_shell
    far = linear_buckling(model, 5, target=1.3 * par.critical_pressure)
    failed, margin = far.solve["eigensolves"]
    assert failed["mode"] == "lean" and 4 * (5 + 15) >= failed["levels_below_shift"] > 5 + 15
    assert f"after {ab.BELOW_FIRST_RESTARTS} iterations" in failed["failed"]
    assert margin["mode"] == "margin" and margin["shift"] == 0.0
    near = linear_buckling(model, 5)
    assert [m["pressure"] for m in far.levels] == pytest.approx([m["pressure"] for m in near.levels], rel=1e-8)
    assert [(m["l"], m["multiplicity"]) for m in far.levels] == [(3, 3)] * 3 + [(4, 4)] * 4


def test_base_state_negative_count():
    """The negative count of the base state (MUMPS LDLᵀ inertia minus the σ block): 0 at the
    stable rest state of the stress-free sphere, 2l+1 on the uniform branch just past its
    first bifurcation (the whole l multiplet), where the pencil returns Δp < 0."""
    from fem_shells.solvers.newton import solve_equilibrium

    par, model, res = run(1e2, 0.4, 5)
    assert res.solve["negative_count"] == 0
    p_star, l, mult = theory.uniform_bifurcation_levels(par.young, par.poisson, par.bending, nlevels=1)[0]
    solve_equilibrium(model, volume_ratio=theory.uniform_equilibrium_stretch(
        1.03 * p_star, par.young, par.poisson, par.bending) ** 3, steps=2)
    past = linear_buckling(model, mult, above_pressure=0.0, target=0.0)
    assert past.solve["negative_count"] == mult
    assert min(m["pressure"] for m in past.levels) < past.pressure0


@pytest.mark.parametrize("gamma, size, control", [
    (1e3, 0.2, "pressure"),
    pytest.param(1e3, 0.2, "volume", marks=pytest.mark.slow),
    pytest.param(1e4, 0.1, "pressure", marks=pytest.mark.slow),
])
def test_path_onset_is_the_exact_bifurcation_of_the_uniform_branch(gamma, size, control):
    """onset = "path" (re-linearised about the equilibrium at the estimate) lands on the exact
    bifurcation p*_l of the uniform branch (theory.uniform_bifurcation_levels, det H(λ(p), p) = 0)
    within 0.2%, with its l; the linearised onset about the rest state is theory's p_l
    (0.2%), so the FEM shows the gap p*/p_l - 1 ≈ 2(1-ν)/√γ. The base state is stable at
    rest, and the model is put back at it."""
    from fem_shells.analyses.buckling import buckling_onset

    par = ShellParameters.from_gamma(gamma)
    model = ShellModel(sphere_mesh(1.0, size, 2), par)
    (p_star, l, mult), = theory.uniform_bifurcation_levels(par.young, par.poisson, par.bending, nlevels=1)
    (p_lin, l_lin, _), = theory.buckling_levels(par.young, par.poisson, par.bending, nlevels=1)
    path = buckling_onset(model, mult, control=control)
    onset = path.levels[0]
    its = path.solve["iterations"]
    assert onset["l"] == l == l_lin
    assert onset["pressure"] == pytest.approx(p_star, rel=2e-3)
    lin = its[0]["critical_pressure"]     # the first step is the linearised onset about the rest state
    assert lin == pytest.approx(p_lin, rel=2e-3)
    assert onset["pressure"] / lin - 1 > 0.5 * (p_star / p_lin - 1)   # the gap is there, ≈ 2(1-ν)/√γ
    assert its[0]["negative_count"] == 0 and len(its) <= 12
    assert abs(its[-1]["critical_pressure"] - its[-1]["pressure"]) <= 1e-4 * onset["pressure"]
    assert float(model.pressure.value) == 0.0 and model.volume() == pytest.approx(model.reference_volume,
                                                                                  rel=1e-12)


def test_volume_border_keeps_the_path_derivative():
    """Volume-controlled pencil on a non-spherical base state (conformal factor
    ω = 0.1 P2(cos θ): prestressed, not a sphere at p = 0): the border of B̂ = -dA/dp is
    -g', g' = V''z, and equals the central difference of dV/dw between the equilibria
    solved at p0 ± δ; g' is not parallel to g (so the old border, 0, was not a rescaling);
    and the lowest critical pressures equal those of the pencil built entirely from those
    two solved equilibria (A(p0 ± δ) bordered by their own g), to 2e-7."""
    from fem_shells.analyses import buckling as ab
    from fem_shells.solvers.newton import solve_equilibrium

    mesh = sphere_mesh(1.0, 0.4, 2)
    par = ShellParameters.from_gamma(1e2)
    V = compat.lagrange_space(mesh, 2)
    omega = dolfinx.fem.Function(V)
    omega.interpolate(lambda x: 0.1 * (1.5 * x[2] ** 2 - 0.5))
    model = ShellModel(mesh, par, omega=omega)
    solve_equilibrium(model, pressure=0.0, steps=1)
    res = ab.linear_buckling(model, 4, control="volume")

    # g' and the bordered B̂ as linear_buckling builds them
    K, g = model.assemble_jacobian(), model.assemble_dvolume()
    z = dolfinx.fem.Function(model.space)
    ldlt_solve(K, -g, compat.petsc_vec(z))
    B, dg = ab._dK_dp_central_difference(model, z, 1e-5)
    A0, Bhat = ab._bordered_by_volume(K, B, g, dg)
    e = Bhat.createVecRight()
    e.set(0.0)
    n = K.getSize()[0]
    if e.getOwnershipRange()[1] == n + 1:
        e.setValue(n, 1.0)
    e.assemble()
    border = Bhat.createVecLeft()
    Bhat.mult(e, border)
    border = _restrict_copy(border, K)
    # the same from equilibria solved at p0 ± δ
    delta = 1e-3 * par.critical_pressure
    x0 = compat.petsc_vec(model.state).copy()
    solved = []
    for s in (+1.0, -1.0):
        x0.copy(compat.petsc_vec(model.state))
        model.state.x.scatter_forward()
        model.pressure.value = 0.0
        solve_equilibrium(model, pressure=s * delta, steps=1)
        Ks, gs = model.assemble_jacobian(), model.assemble_dvolume()
        solved.append((ab._bordered_by_volume(Ks, Ks, gs, gs)[0], gs))
    x0.copy(compat.petsc_vec(model.state))
    model.state.x.scatter_forward()
    model.pressure.value = 0.0
    dg_fd = solved[0][1].copy()
    dg_fd.axpy(-1.0, solved[1][1])
    dg_fd.scale(1 / (2 * delta))
    diff = border.copy()
    diff.axpy(1.0, dg_fd)                     # border = -g'
    assert diff.norm() < 1e-3 * dg_fd.norm()
    perp = dg.copy()
    perp.axpy(-dg.dot(g) / g.dot(g), g)
    assert perp.norm() > 1e-2 * dg.norm()     # non-spherical: g' has a part ⊥ g
    B_fd = solved[1][0].copy()
    B_fd.axpy(-1.0, solved[0][0], PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    B_fd.scale(1 / (2 * delta))               # -(A(+) - A(-))/(2δ)
    fd = generalized_eigen(A0, B_fd, 8, target=res.levels[0]["pressure"], filter=lambda lam: lam > 0)
    got = [m["pressure"] for m in res.levels[:2]]
    assert got == pytest.approx(list(fd.values[:2]), rel=2e-7)


def _restrict_copy(v, K):
    x = K.createVecRight()
    x.array[:] = v.getArray(readonly=True)[: x.getLocalSize()]
    return x
