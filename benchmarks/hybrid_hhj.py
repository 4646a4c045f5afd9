"""Hybridised HHJ against the mixed P2 × HHJ1 tangent: dofs, fill, factorisation time, inertia.

    .venv/bin/python benchmarks/hybrid_hhj.py [--sizes 0.15 0.08] [--gamma 1e3] [--load 0.5]

Serial.  For each mesh size: the stress-free sphere (γ, ν = 1/3, R = 1) is brought to
the loaded equilibrium p = load · p_c (``solve_equilibrium``, pressure control), and
its Newton tangent is solved three ways in the same run:

* mixed (the reference): J [du, dσ] = R on [P2]³ × HHJ1, MUMPS LU and MUMPS LDLᵀ
  (PETSc ``cholesky`` on a matrix not flagged SPD: MUMPS SYM = 2, indefinite);
* hybridised, built at the algebraic level: the same Lagrangian on [P2]³ × broken HHJ1
  (basix's discontinuous HHJ: every σ dof interior to its cell, so the σσ block −M is
  block diagonal, 9 × 9 per cell), one multiplier λ per shared normal–normal edge dof of
  the continuous HHJ1 space (G σ_b = 0: the two cell copies agree, with the orientation
  signs s read off by interpolating the continuous σ into the broken space), σ condensed
  cell by cell (batched 9 × 9 inverses), leaving

      S = [[K_uu + K_ub M⁻¹ K_bu,  K_ub M⁻¹ Gᵀ], [G M⁻¹ K_bu,  G M⁻¹ Gᵀ]]

  on (u, λ), symmetric and positive definite at a stable state (λ-block G M⁻¹ Gᵀ > 0,
  its Schur complement the reduced energy Hessian); MUMPS Cholesky (SYM = 1, the matrix
  flagged SPD), LDLᵀ (SYM = 2) and LU of S;  σ recovered cell by cell.

Checked in the run: Pᵀ J_b P = J (the broken tangent restricted to continuous σ is the
mixed one), and the hybrid solution of J z = dV/dw (the load direction every bordered
Newton or continuation step solves for) equals the mixed one to round-off.  Per
factorisation: first factorisation + solve (symbolic analysis + numeric), numeric
refactorisation with the symbolic phase reused (the matrix values touched, pattern kept:
what PETSc does between Newton iterations), one extra solve with the factor, MUMPS
INFOG(29) (entries in the factors), RINFOG(3) (flops of the elimination: the
load-independent measure of a factorisation's cost), INFOG(12) (negative pivots, LDLᵀ),
INFOG(22) (MB).

Writes the section "Hybridised HHJ" of docs/benchmarks.md and the numbers to
docs/hybrid_hhj.json (after each size; ``--render-only`` rewrites the section from it).
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sps
import ufl
import basix
import basix.ufl_wrapper
from petsc4py import PETSc

import dolfinx
import dolfinx.fem

ROOT = Path(__file__).resolve().parents[1]
from docs_section import write_section  # noqa: E402  (benchmarks/ is the script folder)
sys.path.insert(0, str(ROOT))

from fem_shells import compat  # noqa: E402


# ---------------------------------------------------------------------------
# broken (discontinuous) HHJ: a UFL element that ffcx builds as basix's discontinuous HHJ
# ---------------------------------------------------------------------------
class BrokenHHJ(ufl.FiniteElement):
    """UFL's HHJ (value shape 3×3 on a surface) whose basix element is discontinuous."""

    def __init__(self, family, cell, degree):
        super().__init__(family, cell, degree)
        self._repr = "Broken" + self._repr

    def __repr__(self):
        return self._repr

    def __hash__(self):
        return hash(self._repr)

    def __eq__(self, other):
        return repr(self) == repr(other)

    def reconstruct(self, **kw):
        if kw:
            raise NotImplementedError(kw)
        return self


_convert = basix.ufl_wrapper.convert_ufl_element


def _convert_broken(e):
    if isinstance(e, BrokenHHJ):
        return basix.ufl_wrapper.BasixElement(
            basix.create_element(basix.ElementFamily.HHJ, basix.CellType.triangle, e.degree(), True))
    return _convert(e)


basix.ufl_wrapper.convert_ufl_element = _convert_broken


def broken_model(mesh, par):
    """ShellModel on [P2]³ × broken HHJ1 (the same forms, σ discontinuous)."""
    from fem_shells.physics.shell import ShellModel
    orig = compat.hhj_element
    compat.hhj_element = lambda m, k: BrokenHHJ("HHJ", m.ufl_cell(), k)
    try:
        return ShellModel(mesh, par)
    finally:
        compat.hhj_element = orig


# ---------------------------------------------------------------------------
def csr(A):
    ai, aj, av = A.getValuesCSR()
    n, m = A.getSize()
    return sps.csr_matrix((av, aj, ai), shape=(n, m))


def petsc_mat(S, spd=False):
    S = S.tocsr()
    S.sort_indices()
    M = PETSc.Mat().createAIJ(size=S.shape, csr=(S.indptr.astype(PETSc.IntType),
                                                 S.indices.astype(PETSc.IntType), S.data),
                              comm=PETSc.COMM_SELF)
    M.assemble()
    if spd:
        M.setOption(PETSc.Mat.Option.SPD, True)
    return M


def cell_dofs(space_sub):
    """(ncells, ndofs) parent-space dofs of a subspace on each cell."""
    dm = space_sub.dofmap
    nc = space_sub.mesh.topology.index_map(2).size_local
    return np.array([dm.cell_dofs(c) for c in range(nc)], dtype=np.int64)


def orientation_signs(model_c, model_b):
    """Per cell, the sign s with σ_b(cell dof a) = s σ_c(cell dof a) (local dof order shared),
    read off from interpolating a random continuous σ into the broken space; checked
    exact on a second random field."""
    Vc, mc = compat.collapse(model_c.space.sub(1))
    Vb, mb = compat.collapse(model_b.space.sub(1))
    dc = np.array([Vc.dofmap.cell_dofs(c) for c in range(Vc.mesh.topology.index_map(2).size_local)])
    db = np.array([Vb.dofmap.cell_dofs(c) for c in range(Vb.mesh.topology.index_map(2).size_local)])
    rng = np.random.default_rng(1)
    sig = []
    for trial in range(2):
        fc = dolfinx.fem.Function(Vc)
        fc.x.array[:] = rng.uniform(0.5, 1.5, fc.x.array.size)
        fb = dolfinx.fem.Function(Vb)
        fb.interpolate(fc)
        s = fb.x.array[db] / fc.x.array[dc]
        sig.append(s)
    s = np.round(sig[0])
    assert np.allclose(np.abs(s), 1.0, atol=1e-10) and np.allclose(sig[0], sig[1], atol=1e-10), \
        "broken HHJ cell dofs are not ± the continuous ones"
    # parent indices of the σ dofs on each cell, in both mixed spaces
    return np.asarray(mc)[dc], np.asarray(mb)[db], s


def mumps_factor(A, kind, repeats=2):
    """Time first factorisation + solve, numeric refactorisation (symbolic reused) + solve, and
    a solve alone; MUMPS INFOG(29) (factor entries), INFOG(12) (negative pivots), INFOG(22) (MB)."""
    ksp = PETSc.KSP().create(A.getComm())
    ksp.setOperators(A)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType(kind)
    pc.setFactorSolverType("mumps")
    pc.setFactorSetUpSolverType()
    F = pc.getFactorMatrix()
    F.setMumpsIcntl(24, 1)
    F.setMumpsCntl(3, 0.0)
    b, x = A.createVecs()
    b.setRandom()
    t = time.perf_counter()
    ksp.solve(b, x)
    first = time.perf_counter() - t
    refac = np.inf
    for k in range(repeats):
        # values changed, pattern kept (as between Newton iterations): PCSetUp refactors numerically
        A.scale(1.0 + 1e-12 if k % 2 == 0 else 1.0 / (1.0 + 1e-12))
        t = time.perf_counter()
        ksp.solve(b, x)
        refac = min(refac, time.perf_counter() - t)
    t = time.perf_counter()
    ksp.solve(b, x)
    solve = time.perf_counter() - t
    F = pc.getFactorMatrix()
    info = dict(first=first, refactor=refac, solve=solve, factor_entries=int(F.getMumpsInfog(29)),
                negative_pivots=int(F.getMumpsInfog(12)) if kind == "cholesky" else None,
                mem_mb=int(F.getMumpsInfog(22)), flops=float(F.getMumpsRinfog(3)))
    return ksp, info


def solve_with(ksp, rhs):
    x = rhs.duplicate()
    ksp.solve(rhs, x)
    return x


def study(size, gamma, load, log):
    from fem_shells.mesh import sphere_mesh
    from fem_shells.physics.shell import ShellParameters, ShellModel
    from fem_shells.solvers.newton import solve_equilibrium

    par = ShellParameters.from_gamma(gamma)
    mesh = sphere_mesh(1.0, size, 2)
    mc = ShellModel(mesh, par)
    p = load * par.critical_pressure
    t = time.perf_counter()
    eq = solve_equilibrium(mc, pressure=p, steps=2)
    t_eq = time.perf_counter() - t
    log(f"h = {size}: equilibrium at p = {p:.4g} in {eq.newton_iterations} Newton iterations, {t_eq:.1f} s")

    mb = broken_model(mesh, par)
    mb.pressure.value = p
    # broken state = the continuous one (u copied, σ interpolated: exact, same polynomials)
    Wu, Vu, umap_b = mb.u_space
    umap_c = mc.u_space[2]
    mb.state.x.array[umap_b] = mc.state.x.array[umap_c]
    sig_c, sig_b, s = orientation_signs(mc, mb)
    mb.state.x.array[sig_b.ravel()] = s.ravel() * mc.state.x.array[sig_c.ravel()]
    mb.state.x.scatter_forward()

    t = time.perf_counter()
    Jc = mc.assemble_jacobian()
    t_asm_c = time.perf_counter() - t
    t = time.perf_counter()
    Jb = mb.assemble_jacobian()
    t_asm_b = time.perf_counter() - t
    # right-hand side: dV/dw (the load direction: the bordering solve J z = dV of every
    # volume-control or continuation step); at the equilibrium the residual is round-off
    rc = mc.assemble_dvolume()
    rb = mb.assemble_dvolume()
    nc, nb = Jc.getSize()[0], Jb.getSize()[0]

    # P: continuous → broken (u identity, σ signed copies)
    ncell = sig_b.shape[0]
    rows = np.concatenate([umap_b, sig_b.ravel()])
    cols = np.concatenate([umap_c, sig_c.ravel()])
    vals = np.concatenate([np.ones(len(umap_b)), s.ravel()])
    P = sps.csr_matrix((vals, (rows, cols)), shape=(nb, nc))
    Jcs, Jbs = csr(Jc), csr(Jb)
    consistency = abs(P.T @ Jbs @ P - Jcs).max() / abs(Jcs).max()
    res_consistency = np.abs(P.T @ rb.array - rc.array).max() / max(np.abs(rc.array).max(), 1e-300)
    log(f"  ‖Pᵀ J_b P − J‖/‖J‖ = {consistency:.1e}, ‖Pᵀ dV_b − dV‖/‖dV‖ = {res_consistency:.1e}")

    # the multiplier: one per continuous σ dof shared by two cells (an edge dof)
    t0 = time.perf_counter()
    flat_c, flat_b, flat_s = sig_c.ravel(), sig_b.ravel(), s.ravel()
    order = np.argsort(flat_c, kind="stable")
    fc_sorted = flat_c[order]
    first = np.r_[True, fc_sorted[1:] != fc_sorted[:-1]]
    counts = np.diff(np.r_[np.flatnonzero(first), len(fc_sorted)])
    starts = np.flatnonzero(first)
    shared = starts[counts == 2]
    assert np.all(counts <= 2)
    a, b2 = order[shared], order[shared + 1]
    nlam = len(shared)
    # local broken-σ numbering: cell c's dofs at 9c .. 9c+8
    ndof_cell = sig_b.shape[1]
    G = sps.csr_matrix((np.r_[flat_s[a], -flat_s[b2]], (np.r_[np.arange(nlam), np.arange(nlam)], np.r_[a, b2])),
                       shape=(nlam, ncell * ndof_cell))
    # blocks of J_b in (u, σ_b by cell) order
    Kuu = Jbs[umap_b][:, umap_b]
    Kub = Jbs[umap_b][:, flat_b]
    Kbb = Jbs[flat_b][:, flat_b].tocsr()
    Kbb.eliminate_zeros()      # the dS terms' pattern couples neighbours' σ; their σσ values are 0
    Kbb_blocks = sps.bsr_matrix(Kbb, blocksize=(ndof_cell, ndof_cell))
    assert Kbb_blocks.indices.size == ncell and np.all(Kbb_blocks.indices == np.arange(ncell)), \
        "σσ block of the broken tangent is not block diagonal"
    Minv_blocks = np.linalg.inv(-Kbb_blocks.data)              # M = −K_bb, 9×9 per cell
    Minv = sps.bsr_matrix((Minv_blocks, np.arange(ncell), np.arange(ncell + 1)),
                          shape=Kbb.shape).tocsr()
    C = sps.vstack([Kub, G]).tocsr()                             # couplings of σ_b to (u, λ)
    top = sps.bmat([[Kuu, None], [None, sps.csr_matrix((nlam, nlam))]]).tocsr()
    S = (top + C @ Minv @ C.T).tocsr()
    S.eliminate_zeros()
    t_condense = time.perf_counter() - t0
    nu = len(umap_b)
    log(f"  hybrid: {nu} u + {nlam} λ = {S.shape[0]} dofs (mixed {nc}); condensation {t_condense:.2f} s")

    # mixed reference: J z = dV
    out = dict(size=size, dofs_mixed=nc, dofs_sigma=nc - nu, dofs_hybrid=S.shape[0], dofs_u=nu, dofs_lambda=nlam,
               dofs_broken=nb, nnz_mixed=Jcs.nnz, nnz_hybrid=S.nnz, t_condense=t_condense,
               t_asm_mixed=t_asm_c, t_asm_broken=t_asm_b, consistency=consistency, newton_eq=eq.newton_iterations,
               res_consistency=res_consistency)
    facs = {}
    for label, kind in (("mixed LU", "lu"), ("mixed LDLT", "cholesky")):
        ksp, info = mumps_factor(Jc, kind)
        x = solve_with(ksp, rc)
        facs[label] = info
        if label == "mixed LU":
            x_ref = x.array.copy()
        ksp.destroy()
        log(f"  {label}: {info}")
    # hybrid rhs: u rows r_u + K_ub M⁻¹ r_b,  λ rows G M⁻¹ r_b  (σ rows of dV are 0)
    r_u = rb.array[umap_b]
    r_s = rb.array[flat_b]
    g = C @ (Minv @ r_s)
    rhs_h = np.r_[r_u, np.zeros(nlam)] + g
    for label, kind, spd in (("hybrid Cholesky", "cholesky", True), ("hybrid LDLT", "cholesky", False),
                             ("hybrid LU", "lu", False)):
        Sm = petsc_mat(S, spd)
        ksp, info = mumps_factor(Sm, kind)
        bvec = Sm.createVecLeft()
        bvec.array[:] = rhs_h
        x = solve_with(ksp, bvec)
        y = x.array
        du, lam = y[:nu], y[nu:]
        db = -(Minv @ (r_s - Kub.T @ du - G.T @ lam))
        # back to the mixed numbering
        xh = np.zeros(nc)
        xh[umap_c] = du
        xh[flat_c] = flat_s * db
        info["diff"] = float(np.abs(xh - x_ref).max() / np.abs(x_ref).max())
        info["jump"] = float(np.abs(G @ db).max() / np.abs(db).max())
        facs[label] = info
        ksp.destroy()
        Sm.destroy()
        log(f"  {label}: {info}")
    out["factorisations"] = facs
    for o in (Jc, Jb, rc, rb):
        o.destroy()
    return out


def write(results, args, t_total):
    import scipy
    lines = ["## Hybridised HHJ", "",
             f"`benchmarks/hybrid_hhj.py --sizes {' '.join(f'{s:g}' for s in args.sizes)} --gamma {args.gamma:g} "
             f"--load {args.load:g}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{platform.node()} {platform.machine()}, 2 cores shared with other jobs: compare ratios within a "
             f"row, not seconds across runs; serial; PETSc {'.'.join(map(str, PETSc.Sys.getVersion()))} + MUMPS, "
             f"dolfinx {dolfinx.__version__}, basix {basix.__version__}, scipy {scipy.__version__}; total "
             f"{t_total:.0f} s). Stress-free sphere γ = {args.gamma:g}, R = 1, ν = 1/3, P2 geometry, at the loaded "
             f"equilibrium p = {args.load:g} p_c (stable). The hybrid system is built algebraically from the "
             "broken-HHJ tangent (see the script's docstring); its solution of J z = dV/dw is checked against the mixed one.", "",
             "| h | mixed dofs (σ) | hybrid dofs (u + λ) | nnz mixed | nnz hybrid | Pᵀ J_b P − J | condense [s] |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['size']:g} | {r['dofs_mixed']} ({r['dofs_sigma']}) | {r['dofs_hybrid']} "
                     f"({r['dofs_u']} + {r['dofs_lambda']}) | {r['nnz_mixed']} | {r['nnz_hybrid']} | "
                     f"{r['consistency']:.0e} | {r['t_condense']:.2f} |")
    lines += ["", "MUMPS on each system (first = analysis + factorisation + solve; refactor = numeric "
              "factorisation + solve with the symbolic analysis reused, best of 2; solve = one more solve with "
              "the factor; ratios against mixed LU's first factorisation in the same row block; "
              "step difference = max|z_hybrid − z_mixed| / max|z_mixed| for J z = dV/dw, the load-direction solve of every bordered step).", "",
              "| h | system | first [s] | refactor [s] | solve [s] | first / mixed LU | refactor / first | "
              "factor entries (INFOG 29) | flops (RINFOG 3) | flops / mixed LDLᵀ | negative pivots | MUMPS MB | "
              "step difference |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        base = r["factorisations"]["mixed LU"]["first"]
        fl0 = r["factorisations"]["mixed LDLT"]["flops"]
        for label, f in r["factorisations"].items():
            diff = f.get("diff")
            lines.append(f"| {r['size']:g} | {label} | {f['first']:.3f} | {f['refactor']:.3f} | {f['solve']:.3f} | "
                         f"{f['first'] / base:.2f} | {f['refactor'] / f['first']:.2f} | {f['factor_entries']} | "
                         f"{f['flops']:.3g} | {f['flops'] / fl0:.2f} | "
                         f"{'–' if f['negative_pivots'] is None else f['negative_pivots']} | {f['mem_mb']} | {'' if diff is None else f'{diff:.1e}'} |")
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.15, 0.08])
    ap.add_argument("--gamma", type=float, default=1e3)
    ap.add_argument("--load", type=float, default=0.5)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--render-only", action="store_true", help="rewrite the section from docs/hybrid_hhj.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    log = lambda m: print(m, flush=True)  # noqa: E731
    store = ROOT / "docs" / "hybrid_hhj.json"
    if args.render_only:
        saved = json.loads(store.read_text())
        results, t_total = saved["results"], saved["total"]
        args.sizes = [r["size"] for r in results]
    else:
        results = []
        for h in args.sizes:      # kept as it comes: a long run stopped early keeps its finished sizes
            results.append(study(h, args.gamma, args.load, log))
            t_total = time.perf_counter() - t0
            store.write_text(json.dumps({"results": results, "total": t_total, "args": vars(args)}, indent=1))
    lines = write(results, args, t_total)
    print("\n".join(lines))
    if not args.no_write:
        write_section(ROOT / "docs" / "benchmarks.md", lines)


if __name__ == "__main__":
    main()
