"""Zipper triangulation of the annulus between two rings of vertices with any vertex counts.

Rule: walk the two rings counterclockwise together; at each step add the triangle whose new
edge (inner vertex to outer vertex) is the shorter.  Between rings of radii ``r1 < r2`` the edge
from inner angle ``α`` to outer angle ``β`` has length ``r1² + r2² - 2 r1 r2 cos(α - β)``, so the
step across inner edge ``(α_i, α_i+1)`` beats the step across outer edge ``(β_j, β_j+1)``
exactly when ``α_i + α_i+1 < β_j + β_j+1``: the walk is the merge of the two rings' edges
sorted by their midpoint angles, one ``argsort``.  Why: it joins rings whose counts share no
factor (no rotational symmetry for the discrete states to lock onto) without a loop over
elements.
"""

from __future__ import annotations

import numpy as np

__all__ = ["zipper_annulus"]


def _edge_midpoints(theta):
    """Midpoint angles (rad) of the ring edges ``(k, k+1)`` (cyclic) of a ring whose angles
    ``theta`` increase within ``[θ_0, θ_0 + 2π)``."""
    following = np.concatenate([theta[1:], theta[:1] + 2 * np.pi])
    return 0.5 * (theta + following)


def zipper_annulus(inner, inner_theta, outer, outer_theta):
    """Counterclockwise triangles joining two rings by the shortest-new-edge zipper.

    Parameters
    ----------
    inner, outer : numpy.ndarray
        Vertex indices of the inner and the outer ring, shapes ``(ni,)`` and ``(no,)``, each in
        counterclockwise order starting at its smallest angle.
    inner_theta, outer_theta : numpy.ndarray
        Their polar angles (rad), shapes ``(ni,)`` and ``(no,)``, increasing within
        ``[θ_0, θ_0 + 2π)``.

    Returns
    -------
    numpy.ndarray
        Vertex indices, shape ``(3, ni + no)``: one triangle per ring edge, each with one
        ring edge and one new (inner-to-outer) edge, counterclockwise.
    """
    ni, no = inner.size, outer.size
    origin = inner_theta[0]
    keys = np.mod(np.concatenate([_edge_midpoints(inner_theta), _edge_midpoints(outer_theta)])
                  - origin, 2 * np.pi)
    order = np.argsort(keys, kind="stable")
    is_inner = order < ni
    # the walk starts at inner vertex 0 and the outer vertex whose edge comes first
    j_start = int(np.argmin(keys[ni:]))
    inner_steps = np.concatenate([[0], np.cumsum(is_inner)[:-1]])
    outer_steps = np.arange(order.size) - inner_steps
    i = inner_steps % ni
    j = (j_start + outer_steps) % no
    third = np.where(is_inner, inner[(i + 1) % ni], outer[(j + 1) % no])
    return np.vstack([inner[i], outer[j], third])
