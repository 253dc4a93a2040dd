"""Packages whose public names are imported from their submodules on first use.

Why: ``vtts`` checks a config before JAX is imported (docs/architecture.md, "Import rules"),
and importing a package imports its ``__init__``; an ``__init__`` that re-exported every name
eagerly would import the whole model, JAX included, for a config parser in a submodule.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, namespace: dict[str, Any],
                 exports: Mapping[str, tuple[str, str]]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package``: ``exports`` maps a public name to
    (submodule, attribute); the value is imported on first access and kept in ``namespace``
    (the package's globals)."""

    def __getattr__(name: str) -> Any:
        try:
            module, attr = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f"{package}.{module}"), attr)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
