"""Optional dependencies (pyproject's extras) a command needs, and the one line that says so."""

from __future__ import annotations

import importlib.util

DISTRIBUTION = "rpd-groundstation"

EXTRAS: dict[str, tuple[str, ...]] = {"analysis": ("scipy", "cma", "matplotlib")}
"""Each extra and the modules it installs (pyproject.toml ``[project.optional-dependencies]``)."""


def missing(extra: str) -> list[str]:
    """The modules of ``extra`` that are not installed."""
    return [m for m in EXTRAS[extra] if importlib.util.find_spec(m) is None]


def missing_extra_message(extra: str) -> str | None:
    """One line naming the extra to install, or None if everything it brings is there."""
    absent = missing(extra)
    if not absent:
        return None
    return (
        f"needs the '{extra}' extra ({', '.join(absent)} not installed): "
        f"pip install '{DISTRIBUTION}[{extra}]' (a checkout: pip install -e '.[{extra}]')"
    )
