"""Post-processing of a state: stress fields on the mesh and wrinkle counting on rings."""
