"""MuJoCo's warning counters by name, and which of them mean a blow-up.

The names come from ``mujoco.mjtWarning`` (``mjWARN_BADQACC`` -> ``"badqacc"``), in
the order of ``mjData.warning``; replay (:mod:`validation.replay`) and the culled
scene (:mod:`validation.pair_filter`) both read the counters through here.
"""

from __future__ import annotations

from functools import cache

_PREFIX = "mjWARN_"


@cache
def warning_names() -> tuple[str, ...]:
    """The lower-case names of MuJoCo's warnings, indexed as ``mjData.warning``."""
    import mujoco

    members = sorted(
        (int(value), name) for name, value in mujoco.mjtWarning.__members__.items() if name.startswith(_PREFIX)
    )
    return tuple(name[len(_PREFIX) :].lower() for _, name in members)


@cache
def blow_up_names() -> tuple[str, ...]:
    """The warnings of a simulation that has blown up: bad positions, velocities, accelerations."""
    import mujoco

    return tuple(
        w.name[len(_PREFIX) :].lower()
        for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
    )


def warning_counts(data) -> dict[str, int]:
    """Nonzero MuJoCo warning counters of ``data`` (an ``mjData``) by name."""
    out = {}
    for i, name in enumerate(warning_names()):
        if i < len(data.warning) and data.warning[i].number:
            out[name] = int(data.warning[i].number)
    return out


def blew_up(warnings: dict[str, int]) -> bool:
    """True if ``warnings`` (name -> count) holds a bad position, velocity or acceleration."""
    return any(warnings.get(k, 0) for k in blow_up_names())
