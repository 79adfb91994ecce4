"""The config's schema and message vocabulary, below the study sections and the config that
read them: every config key (derived from the scene's declarations, granchain.scene), where
a value came from (``Origins``), how a value is shown in a message (``shown``), and
``ConfigError``, whose one-line message names the file, the key, what was expected and what
was given.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
from collections.abc import Iterable, Mapping
from typing import Any

import yaml

from granchain.errors import GranchainError
from granchain.scene import Field, Material, Scene, settings
from granchain.units import excerpt

VALUE_EXCERPT = 60  # characters of a value any message shows


class ConfigError(GranchainError, ValueError):
    """Invalid user input; its message names the file, the key, what was expected and given."""


# --- schema: derived from the scene's declarations --------------------------------------------


def _schema_of(cls: type) -> dict[str, Any]:
    """The config keys of a scene section, nested as in the YAML, each holding its Field."""
    tree: dict[str, Any] = {}
    for _, key, spec in settings(cls):
        *parents, leaf = key.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        if callable(spec.choices):  # a registry's names, known once it is importable
            spec = dataclasses.replace(spec, choices=spec.choices())
        node[leaf] = spec
    return tree


SCHEMA: dict[str, Any] = _schema_of(Scene)
MATERIAL_SCHEMA: dict[str, Field] = _schema_of(Material)


def _leaf_keys(schema: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in schema.items():
        key = f"{prefix}{k}"
        out.extend(_leaf_keys(v, key + ".") if isinstance(v, dict) else [key])
    return out


KNOWN_KEYS = _leaf_keys(SCHEMA) + [f"materials.<name>.{k}" for k in MATERIAL_SCHEMA]


class Default(str):
    """The text of a key's default value, for messages about a key the config did not give."""


def shown(value: Any) -> str:
    """A value as the user typed it, for messages: YAML's own spelling (a string as written,
    true, null, [14, 1 g]), cut to an excerpt."""
    if isinstance(value, Default):
        return f"{value} (the default)"
    if isinstance(value, str):
        text = value
    elif isinstance(value, (dict, list)) or value is None or isinstance(value, bool):
        try:
            text = yaml.safe_dump(value, default_flow_style=True, width=10**6,
                                  sort_keys=False).strip()  # the user's order of keys
        except (yaml.YAMLError, RecursionError):
            text = repr(value)
        text = text.removesuffix("...").strip()
    else:
        try:
            text = str(value)
        except ValueError:  # an integer past Python's digit limit for str()
            text = "an integer of more than 4300 digits"
    return repr(excerpt(text, VALUE_EXCERPT)) if isinstance(value, str) else excerpt(
        text, VALUE_EXCERPT)


class Origins:
    """Where each key's value came from, for messages: ``--set KEY=VALUE`` for an override
    (the item as given), else the config file."""

    def __init__(self, source: str, overrides: Mapping[str, str] | None = None) -> None:
        self.source = source
        self.overrides = dict(overrides or {})

    def of(self, key: str) -> str:
        plain = re.sub(r"\[\d+\]", "", key)
        for set_key in sorted(self.overrides, key=len, reverse=True):
            if plain == set_key or plain.startswith(set_key + ".") or set_key.startswith(
                    plain + "."):
                return f"--set {excerpt(self.overrides[set_key], VALUE_EXCERPT)}"
        return self.source


def _suggest(key: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(key, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
