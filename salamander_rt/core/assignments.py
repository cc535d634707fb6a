"""``NAME=NUMBER`` command-line overrides (``--reward lateral=80``, ``--sac learning_rate=0.001``)."""

from __future__ import annotations

from collections.abc import Iterable

from salamander_rt.core.errors import ConfigError


def parse_assignments(option: str, entries: Iterable[str], names: Iterable[str], what: str) -> dict[str, float]:
    """``["name=1.5", ...]`` → ``{"name": 1.5}``; a name not in ``names`` or a value that is not a number
    is a :class:`ConfigError` that names the option, the entry and the fix (``what``: e.g. ``TERM=WEIGHT``)."""
    known = tuple(names)
    values: dict[str, float] = {}
    for entry in entries:
        name, sep, text = entry.partition("=")
        if not sep or name not in known:
            raise ConfigError(option, entry, f"expected {what} with {what.partition('=')[0]} one of {', '.join(known)}")
        try:
            values[name] = float(text)
        except ValueError:
            raise ConfigError(option, entry, f"the {what.partition('=')[2].lower()} must be a number") from None
    return values
