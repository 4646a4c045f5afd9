"""Shells with a conformal rest metric: exact zero-energy states and the buckling transition.

* A Möbius map of the sphere is conformal, so the rest metric e^{2ω} g with its
  conformal factor is isometric to the round sphere of radius R: the shell
  (`sphere` rest curvature b̄ = H0 ḡ, H0 = 1/R) must relax to zero energy.
  The discrete minimum is the interpolation error of ω and of the isometric
  shape: strains O(h²), energy O(h⁴) — asserted as a fitted rate.
* The icosahedral shell with flat rest curvature at p = 0 (Lidmar, Mirny and
  Nelson, PRE 68, 051910 (2003)): nearly spherical at γ = 20, faceted into an
  icosahedron at γ = 5000 (W_6 within 0.01 of the icosahedron's, from
  fem_shells.shapes.platonic; Q_l vanishing for the l an icosahedron lacks).
"""
import math

import numpy as np
import pytest

import dolfinx

from fem_shells.analyses import metric as am
from fem_shells.analyses.defects import ramp_rest_metric, seed_displacement
from fem_shells.mesh import sphere_mesh
from fem_shells.physics import metric as pm
from fem_shells.physics.defects import layout_disclinations
from fem_shells.physics.shell import ShellModel, ShellParameters
from fem_shells.solvers.newton import solve_parameter_path


def test_mobius_conformal_factor_relaxes_to_zero_energy():
    """ω of a boost of rapidity 0.3: initial energy O(1), relaxed energy → 0 as h⁴."""
    hs, ratios = (0.4, 0.3), []
    for h in hs:
        mesh = sphere_mesh(1.0, h, 2)
        omega = dolfinx.fem.Function(am.scalar_space(mesh))
        omega.interpolate(lambda x: pm.mobius_omega(x.T, (0.3, 0.2, 1.0), 0.3))
        model = ShellModel(mesh, ShellParameters.from_gamma(1e3, rest_curvature="sphere"), omega=omega)
        initial = model.energies()["stretching"]        # σ = 0 at u = 0: the bending part is 0 too
        ramp_rest_metric(model, [], steps=3, branch="none")
        ratios.append(model.energies()["total"] / initial)
    rate = math.log(ratios[0] / ratios[1]) / math.log(hs[0] / hs[1])
    assert initial > 0.1                               # far from stress free before relaxing
    assert ratios[0] < 5e-4 and ratios[1] < 1.5e-4, ratios
    assert rate > 3.0, (ratios, rate)


def _shape_spectrum(model, lmax=10):
    from fem_shells.physics.shell import model_shape_arrays
    from fem_shells.shapes.spectroscopy import spectrum_of_mesh

    points, cells, u = model_shape_arrays(model)
    phi = points + u
    r = np.linalg.norm(phi - phi.mean(axis=0), axis=1)
    asphericity = float(np.mean((r - r.mean()) ** 2) / r.mean() ** 2)
    return asphericity, spectrum_of_mesh(points, cells, u, lmax=lmax, estimator="surface")


@pytest.mark.slow
def test_icosahedral_shell_is_round_at_gamma_20_and_an_icosahedron_at_gamma_5000():
    from fem_shells.shapes.platonic import solid_spectrum

    d = layout_disclinations("icosahedral")
    R, a = 1.0, 0.1
    mesh = sphere_mesh(R, 0.15, 2, refine_points=[x.position for x in d], core_size=0.05, node_points=True)
    omega = am.rest_conformal_factor(mesh, d, a, R, "fem")
    model = ShellModel(mesh, ShellParameters.from_gamma(20.0, rest_curvature="flat"), omega=omega)
    ramp_rest_metric(model, d, steps=2, branch="outward")
    round_asph, round_sp = _shape_spectrum(model)
    # continue in γ: κ = Y R²/γ from γ = 20 to 5000, geometrically
    kappa = model.constants["bending"]
    k0, k1 = 1.0 / 20.0, 1.0 / 5000.0
    solve_parameter_path(model, lambda t: setattr(kappa, "value", k0 ** (1 - t) * k1 ** t), steps=8)
    facet_asph, facet_sp = _shape_spectrum(model)
    ideal = solid_spectrum("icosahedron", "surface", lmax=10)
    assert round_asph < 2e-4 and facet_asph > 10 * round_asph, (round_asph, facet_asph)
    q = np.array(facet_sp["Q"])
    assert q[6] > 10 * max(q[1], q[2], q[3], q[4], q[5], q[7], q[8], q[9])   # icosahedral: l = 6, 10, ...
    assert facet_sp["W"][6] == pytest.approx(ideal["W"][6], abs=0.01)


@pytest.mark.slow
def test_icosahedral_crossover_ends_on_a_coarse_mesh():
    """The test above on the coarsest mesh that resolves the cores (h = 0.3, a = 0.15: 1754
    cells), judged by shapes.classify: spherical at γ = 20 (A below a tenth of the
    icosahedron's), polyhedral (icosahedron) at γ = 5000 with W_6 within 0.01 of the solid's.
    Still over 2 CPU-minutes (ramp + 8 γ steps): slow, not CI-sized."""
    from fem_shells.shapes import classify
    from fem_shells.shapes.platonic import solid_spectrum

    d = layout_disclinations("icosahedral")
    mesh = sphere_mesh(1.0, 0.3, 2, refine_points=[x.position for x in d], core_size=0.075, node_points=True)
    omega = am.rest_conformal_factor(mesh, d, 0.15, 1.0, "fem")
    model = ShellModel(mesh, ShellParameters.from_gamma(20.0, rest_curvature="flat"), omega=omega)
    ramp_rest_metric(model, d, steps=2, branch="outward")
    _, round_sp = _shape_spectrum(model, lmax=classify.LMAX)
    kappa = model.constants["bending"]
    k0, k1 = 1.0 / 20.0, 1.0 / 5000.0
    solve_parameter_path(model, lambda t: setattr(kappa, "value", k0 ** (1 - t) * k1 ** t), steps=8)
    _, facet_sp = _shape_spectrum(model, lmax=classify.LMAX)
    round_class = classify.classify(round_sp["Q"], round_sp["W"])
    facet_class = classify.classify(facet_sp["Q"], facet_sp["W"])
    assert round_class["class"] == "spherical", round_class
    assert (facet_class["class"], facet_class["solid"]) == ("polyhedral", "icosahedron"), facet_class
    assert facet_sp["W"][6] == pytest.approx(solid_spectrum("icosahedron", "surface", lmax=10)["W"][6], abs=0.01)


@pytest.mark.parametrize("branch, sign", [("outward", 1.0), ("inward", -1.0)])
def test_seed_is_radial_at_the_defects_and_the_indicator_reads_its_sign(branch, sign):
    """The seed ±εRψx̂ is ±εR x̂ at each defect, zero half-way to the next one; the branch
    indicator of a model displaced by it has its sign and magnitude εR(1 − mean ψ)."""
    from fem_shells.analyses.defects import branch_indicator, seed_radius

    d = layout_disclinations("octahedral")
    eps, R = 0.01, 1.0
    seed = seed_displacement(d, R, sign * eps)
    sites = np.array([x.position for x in d]).T
    assert np.allclose(seed(sites), sign * eps * sites, atol=1e-14)
    assert seed_radius(d, R) == pytest.approx(math.pi / 4)
    mid = np.array([[1.0], [1.0], [0.0]]) / math.sqrt(2)         # between two vertices
    assert np.allclose(seed(mid), 0.0)
    mesh = sphere_mesh(R, 0.35, 2, refine_points=[x.position for x in d], core_size=0.1, node_points=True)
    model = ShellModel(mesh, ShellParameters(bending_model="none"))
    model.set_displacement(seed)
    value = branch_indicator(model, d)
    assert sign * value > 0.5 * eps and sign * value < eps


def test_recorded_branch_needs_every_site_and_a_missed_branch_is_warned(tmp_path):
    """results["defects"]["branch"]: "inward" only if every site is dimpled in (radial
    displacement below the area mean), "mixed" otherwise; a run that asked for another
    branch than it ended on gets a warning naming both."""
    import logging

    from fem_shells import io
    from fem_shells.stages import _branch, _check_branch

    d = layout_disclinations("octahedral")
    eps, R = 0.01, 1.0
    mesh = sphere_mesh(R, 0.35, 2, refine_points=[x.position for x in d], core_size=0.1, node_points=True)
    model = ShellModel(mesh, ShellParameters(bending_model="none"))
    model.set_displacement(seed_displacement(d, R, -eps))
    inward = _branch(model, d, "outward")
    assert inward["side"] == "inward" and all(v < 0 for v in inward["site_radial_excess"])
    results = io.Results(tmp_path / "results.json", defects={"branch": inward})
    _check_branch(results, logging.getLogger("test"))
    assert len(results.data["warnings"]) == 1 and "'outward' asked for, the run ended inward" in results["warnings"][0]
    # one site pushed out, the other five in: neither branch
    model.set_displacement(lambda x: seed_displacement(d[:1], R, 20 * eps)(x) + seed_displacement(d, R, -eps)(x))
    mixed = _branch(model, d, "inward")
    assert mixed["side"] == "mixed" and mixed["site_radial_excess"][0] > 0 > max(mixed["site_radial_excess"][1:])
