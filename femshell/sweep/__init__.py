"""Sweeps: families of runs from one file, on Dask (``femshell sweep``).

- :mod:`femshell.sweep.spec`: the sweep file -> validated member scenes.
- :mod:`femshell.sweep.execute`: the members on a Dask LocalCluster or a running scheduler.
- :mod:`femshell.sweep.gather`: ``table.csv`` and the scaling figures.
"""
