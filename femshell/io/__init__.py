"""Scenes in, results out: scene files, run folders, VTK export, figures, renders, progress."""
