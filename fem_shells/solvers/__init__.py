"""Solvers that know nothing of shells: Newton, continuation, eigenvalues."""
