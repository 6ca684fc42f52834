"""Finite elements of the FvK shallow shell: the polar mesh, the model and its assembly, the
Argyris element, stresses."""
