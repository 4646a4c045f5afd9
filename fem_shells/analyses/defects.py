"""Reaching a defected equilibrium: ramp the rest metric ω → tω, choose the branch, read it back.

A shell with γ in the thousands is far from its defected rest shape; one
Newton solve from the round sphere does not get there. ``ramp_rest_metric``
follows the equilibria at fixed pressure while t goes 0 → 1 (the values of
the model's ω Function are scaled by t), with the cutbacks of
:func:`fem_shells.solvers.newton.solve_parameter_path`.

Branches: a positive disclination buckles outward (a cone) or inward (a
dimple). Before every ramp step the state is nudged by ±ε R ψ x̂, ψ = Σ_k
(1 − u_k/b)²₊ a bump of geodesic radius w around each defect (u_k = 1 − x̂·x̂_k,
b = 1 − cos(w/R), w = half the smallest defect distance), + for "outward",
− for "inward". Newton then converges to the equilibrium in whose basin the
nudged state lies, which does not change the state while the symmetric
(spherical) branch is the only one.

The branch a state is on: ``site_radial_excess`` = per defect the radial
displacement u·x̂ at the defect node minus its area mean (∫u·x̂ dA / ∫dA),
``branch_indicator`` its mean; > 0: outward. A state is on the inward branch
only if every site is dimpled in (all excesses < 0).
"""
from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI

import dolfinx
import dolfinx.fem
import ufl

from fem_shells.physics.theory import uniform_equilibrium_stretch
from fem_shells.solvers.newton import solve_parameter_path

BRANCHES = ("outward", "inward", "none")


def _unit_positions(disclinations) -> np.ndarray:
    x = np.array([d.position for d in disclinations], float)
    return x / np.linalg.norm(x, axis=1)[:, None]


def seed_radius(disclinations, radius: float) -> float:
    """Half the smallest geodesic distance between two defects."""
    x = _unit_positions(disclinations)
    if len(x) < 2:
        return 0.5 * math.pi * radius
    cos = x @ x.T
    np.fill_diagonal(cos, -1.0)
    return 0.5 * radius * float(np.arccos(np.clip(cos.max(), -1.0, 1.0)))


def seed_displacement(disclinations, radius: float, amplitude: float):
    """x ↦ amplitude R ψ(x) x̂ (callable for Function.interpolate; ψ of the module docstring)."""
    sites = _unit_positions(disclinations)
    b = 1.0 - math.cos(seed_radius(disclinations, radius) / radius)

    def shape(x):
        xhat = x / np.linalg.norm(x, axis=0)
        psi = np.zeros(x.shape[1])
        for site in sites:
            psi += np.clip(1.0 - (1.0 - site @ xhat) / b, 0.0, None) ** 2
        return amplitude * radius * psi * xhat
    return shape


def site_radial_excess(model, disclinations) -> list:
    """Per defect: the radial displacement u·x̂ at its node minus the area mean ∫u·x̂ dA / ∫dA
    (length; > 0: the site stands out of the mean sphere, < 0: dimpled in)."""
    mesh, comm = model.mesh, model.comm
    u = model.displacement()
    V = u.function_space
    nloc = V.dofmap.index_map.size_local
    coords = V.tabulate_dof_coordinates()[:nloc]
    values = u.x.array.reshape(-1, 3)[:nloc]
    radial_at_sites = []
    for site in _unit_positions(disclinations):
        target = model.params.radius * site
        if len(coords):
            d = np.linalg.norm(coords - target, axis=1)
            i = int(np.argmin(d))
            best = (float(d[i]), float(values[i] @ site))
        else:
            best = (math.inf, 0.0)
        radial_at_sites.append(min(comm.allgather(best))[1])
    x = ufl.SpatialCoordinate(mesh)
    xhat = x / ufl.sqrt(ufl.dot(x, x))
    dx = model.dx
    integral = lambda f: comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(f)), op=MPI.SUM)  # noqa: E731
    mean = integral(ufl.dot(model.u, xhat) * dx) / integral(1.0 * dx)
    return [float(r - mean) for r in radial_at_sites]


def branch_indicator(model, disclinations) -> float:
    """Mean over the defects of :func:`site_radial_excess` (length; > 0: outward)."""
    return float(np.mean(site_radial_excess(model, disclinations)))


def _start_from_uniform_equilibrium(model) -> None:
    """From the rest state, move to the t = 0 equilibrium φ = λX (closed form, theory.
    uniform_equilibrium_stretch): for flat rest curvature at small γ it is far from X
    (λ² = 1 − 2(1−ν²)/γ at p = 0), too far for Newton from X."""
    p = model.params
    if model.state.x.array.any() or (p.rest_curvature == "sphere" and p.rest_mean_curvature is not None):
        return
    kappa = float(model.constants["bending"].value) if model.has_bending else 0.0
    lam = uniform_equilibrium_stretch(float(model.pressure.value), p.young, p.poisson, kappa, p.radius,
                                      p.rest_curvature, p.bending_model)
    if lam != 1.0:
        model.set_displacement(lambda x: (lam - 1.0) * x)


def ramp_rest_metric(model, disclinations, steps: int = 10, branch: str = "outward", seed_amplitude: float = 0.01,
                     petsc_options=None, progress=None, **newton):
    """Equilibria of ``model`` at its current pressure with ω → tω, t = 0 → 1 (ω: the model's
    conformal factor Function, holding the full ω on entry and again on return).

    A model at its rest state first moves to the uniform (t = 0) equilibrium φ = λX.
    ``branch`` "outward"/"inward" nudges every step by ±seed_amplitude R ψ x̂ (module
    docstring), "none" does not. Returns the :class:`ParameterPathResult` (steps taken).
    """
    if branch not in BRANCHES:
        raise ValueError(f"branch must be one of {BRANCHES}, got {branch!r}")
    omega = model.omega
    full = omega.x.array.copy()
    Wu, Vu, umap = model.u_space
    seed = dolfinx.fem.Function(Vu)
    if branch != "none" and seed_amplitude > 0:
        sign = 1.0 if branch == "outward" else -1.0
        seed.interpolate(seed_displacement(disclinations, model.params.radius, sign * seed_amplitude))

    def set_parameter(t):
        omega.x.array[:] = t * full

    def nudge(t):
        model.state.x.array[umap] += seed.x.array
        model.state.x.scatter_forward()

    set_parameter(0.0)
    _start_from_uniform_equilibrium(model)
    # on failure ω stays at the last converged t, with the state of that t
    return solve_parameter_path(model, set_parameter, steps,
                                before_step=nudge if branch != "none" and seed_amplitude > 0 else None,
                                petsc_options=petsc_options, progress=progress, **newton)
