"""Every tuning rule of the solvers in one place: frozen dataclasses, one comment per field,
validated on construction.

The defaults are the values the solvers were tuned to; a scene reaches the fields a user may
want to set through its ``[solver]`` and ``[wrinkling]`` sections (the generated key table in
``docs/user-guide.md``).  Each class belongs to one solver layer:

- :class:`NewtonOptions` -- damped Newton and its stopping rules (:mod:`femshell.solve.newton`);
- :class:`StepControl` -- the indentation step length (:mod:`femshell.solve.path`);
- :class:`FollowOptions` -- following the shell past the threshold (:mod:`femshell.wrinkling`).
"""

from __future__ import annotations

from dataclasses import dataclass


class OptionsError(ValueError):
    """An option out of its range; the message names the field, the value and the fix."""


def _require(ok: bool, owner: str, name: str, value, rule: str) -> None:
    """Raise :class:`OptionsError` naming ``owner.name = value`` and the rule it breaks."""
    if not ok:
        raise OptionsError(f"{owner}.{name} = {value!r}: must be {rule}")


# --------------------------------------------------------------------------------------------
# Newton
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Step control
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Following past the threshold
# --------------------------------------------------------------------------------------------
