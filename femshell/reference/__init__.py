"""Reference solutions that check the 2D model: the 1D axisymmetric solver, its near-threshold
stability analysis and the paper's closed-form predictions."""
