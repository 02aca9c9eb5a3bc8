"""`--setting key=value` pairs -> keyword settings for a detector factory.

Values are read as YAML scalars/flow collections (`640` -> int, `0.3` -> float, `true` -> bool, `[4, 5]` -> list,
`null` -> None; `none` stays the word, which some settings use), so one syntax serves the command line and bundle
manifests; anything YAML cannot read stays a string. The factory's own settings model then validates types and names.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import yaml

from towerkit.errors import DetectorError

__all__ = ["parse_settings"]


def _value(text: str) -> Any:
    try:
        return yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError:
        return text


def parse_settings(items: Iterable[str]) -> dict[str, Any]:
    """{key: value} from "key=value" strings; a missing "=", an empty or repeated key raises DetectorError."""
    settings: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise DetectorError(f"--setting must be key=value (e.g. --setting k_sigma=6); received {item!r}")
        if key in settings:
            raise DetectorError(f"--setting {key} given twice ({settings[key]!r} and {text!r}); keep one")
        settings[key] = _value(text)
    return settings
