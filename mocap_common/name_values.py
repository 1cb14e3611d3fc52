"""``NAME=VALUE`` command-line pairs (``--param``) as typed values, for every CLI taking them."""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any


def parse_name_values(items: Iterable[str], known: Iterable[str]) -> dict[str, Any]:
    """``NAME=VALUE`` strings as a dict, values read as JSON (``null``, ``0.5``, ``"min"``)
    or else kept as strings.

    Raises
    ------
    ValueError
        An item without ``=`` or with a name not in ``known`` (the message lists them).
    """
    allowed = set(known)
    out: dict[str, Any] = {}
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep or name not in allowed:
            raise ValueError(
                f"{item!r}: expected NAME=VALUE with NAME one of {', '.join(sorted(allowed))}"
            )
        try:
            out[name] = json.loads(raw)
        except json.JSONDecodeError:
            out[name] = raw
    return out
