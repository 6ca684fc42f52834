"""Solvers: sparse factorizations (PARDISO / SuperLU), damped Newton, the loading path
(pressurize, indent) and stability (inertia, lowest eigenpairs)."""
