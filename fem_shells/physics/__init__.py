"""Physics: UFL form factories of the shell, defect layouts, closed-form theory (no solvers)."""
