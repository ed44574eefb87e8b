"""Is the environment one hpr supports? One line per dependency outside its range.

hpr's dependency ranges (``pyproject.toml``) are open above, so a user's own
environment may hold any release, and an unsupported one shows up as an
AttributeError deep in a replay. The CLI asks :func:`unmet_dependencies` first and
stops with a single line naming the package, the installed and the required
version; Python code can call :func:`check_dependencies` itself.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata as metadata

from packaging.requirements import InvalidRequirement, Requirement
from packaging.version import InvalidVersion, Version

from hpr.errors import HprError

#: Import names of the dependencies whose distribution name differs, for a module
#: that is importable without its distribution's metadata (a copied site-packages).
_MODULE_OF = {"rerun-sdk": "rerun", "scikit-learn": "sklearn", "scikit-image": "skimage"}


def _installed_version(name: str) -> str | None:
    """The installed version of distribution ``name``, or None when it is missing."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        pass
    try:
        module = importlib.import_module(_MODULE_OF.get(name, name.replace("-", "_")))
    except ImportError:
        return None
    return str(getattr(module, "__version__", "")) or None


def _requirements(distribution: str = "hpr") -> list[Requirement]:
    """The run-time requirements of ``distribution`` (extras left out)."""
    try:
        lines = metadata.requires(distribution) or []
    except metadata.PackageNotFoundError:  # running from a source tree that was never installed
        return []
    out = []
    for line in lines:
        try:
            req = Requirement(line)
        except InvalidRequirement:
            continue
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        out.append(req)
    return out


def unmet_dependencies(distribution: str = "hpr") -> list[str]:
    """One message per requirement of ``distribution`` that the environment does not meet.

    Returns
    -------
    list of str
        For example ``"mujoco 3.2.0 is installed, hpr needs mujoco>=4.0.1"``; empty
        when every requirement is met.
    """
    return [message for message, _ in _unmet(distribution)]


@functools.cache
def _unmet_once(distribution: str) -> tuple[tuple[str, str], ...]:
    return tuple(_unmet(distribution))


def _unmet(distribution: str) -> list[tuple[str, str]]:
    """(message, requirement) for each unmet requirement."""
    problems = []
    for req in _requirements(distribution):
        installed = _installed_version(req.name)
        wanted = f"{req.name}{req.specifier}"
        if installed is None:
            problems.append((f"{req.name} is not installed, {distribution} needs {wanted}", wanted))
            continue
        try:
            ok = req.specifier.contains(Version(installed), prereleases=True)
        except InvalidVersion:
            continue  # a local build with a free-form version: nothing to compare
        if not ok:
            problems.append((f"{req.name} {installed} is installed, {distribution} needs {wanted}", wanted))
    return problems


def check_dependencies(distribution: str = "hpr") -> None:
    """Raise :class:`HprError` (one line) if a requirement of ``distribution`` is unmet.

    The environment is read once per process.
    """
    problems = _unmet_once(distribution)
    if problems:
        what = "; ".join(message for message, _ in problems)
        fix = " ".join(f"'{wanted}'" for _, wanted in problems)
        raise HprError(f"unsupported environment: {what} (pip install {fix})")
