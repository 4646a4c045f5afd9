"""Analyses: a physics model + a solver -> results (equilibrium, buckling, modes)."""
