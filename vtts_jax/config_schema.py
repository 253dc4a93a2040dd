"""Typed config tables: one frozen dataclass per TOML table, each field with its default, unit
and allowed range, read by one generic parser.

A table is declared once::

    @dataclass(frozen=True)
    class TimeTable(ConfigTable):
        TABLE: ClassVar[str] = "time"
        duration: float = option(0.5, unit="s", lo=0.0, hi=600.0, lo_open=True)

:meth:`ConfigTable.parse` refuses unknown keys, fills the defaults and checks every value with
the :mod:`vtts_jax.config` checks, so a bad value raises a :class:`~vtts_jax.config.ConfigError`
naming the dotted key, the value and the allowed range; :meth:`ConfigTable.resolved` is the
table as ``config.resolved.json`` lists it. A key without a default is declared with
:func:`required`; an entry of an array of tables (``[[layers]]``) is parsed with
``where="layers[2]"``, so its errors name ``layers[2].top``. Nothing here imports JAX.
"""

from __future__ import annotations

import dataclasses
from collections import ChainMap
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass
from typing import Any, ClassVar

from vtts_jax.config import (
    ConfigError,
    check_keys,
    require_choice,
    require_int_range,
    require_positive,
    require_range,
)

Bound = float | int | str | None


@dataclass(frozen=True)
class Option:
    """How one config value is checked.

    Attributes:
        unit: SI unit of the value ("" when dimensionless), for docs and messages.
        lo, hi: bounds; a string names an earlier field of the table whose parsed value is the
            bound (``time.dt <= time.duration``), or one of the ``bounds`` given to
            :meth:`ConfigTable.parse` (``layers[i].bottom <= domain.depth``); None: unbounded.
        lo_open, hi_open: that bound excluded.
        choices: the allowed strings of a choice value.
        auto: a string also accepted in place of a number (``dt = "auto"``).
        positive: checked as "must be > 0" (:func:`~vtts_jax.config.require_positive`).
        sequence: the value is a non-empty list, each element checked as above (the kind from
            the default's first element); parsed to a list.
        parse: ``parse(key, value) -> value`` for a value no check above describes (an array
            of tables); it replaces them.
        kind: the type whose checks apply (float, int, str, bool) where the default does not
            show it: a :func:`required` key's, or a None default's (None: the key was not
            given; a value given is checked as ``kind``, a number when kind is None).
        missing: what the error for a missing :func:`required` key says after "is missing",
            in brackets.
        doc: one line on what the value sets.
    """

    unit: str = ""
    lo: Bound = None
    hi: Bound = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None
    auto: str | None = None
    positive: bool = False
    sequence: bool = False
    parse: Callable[[str, Any], Any] | None = None
    kind: type | None = None
    missing: str = ""
    doc: str = ""

    def check(self, key: str, value: Any, default: Any, parsed: Mapping[str, Any]) -> Any:
        """``value`` checked against this option (its kind from ``kind``, else from the type of
        ``default``; ``parsed`` holds the earlier fields and the named bounds)."""
        if self.parse is not None:
            return self.parse(key, value)
        if value is None and default is None:
            return None
        if self.kind is not None:
            default = self.kind()
        if self.sequence:
            if not isinstance(value, list | tuple) or not value:
                raise ConfigError(f"config key {key!r} must be a non-empty list, got {value!r}")
            one = dataclasses.replace(self, sequence=False)
            return [one.check(f"{key}[{i}]", v, default[0], parsed) for i, v in enumerate(value)]
        if self.auto is not None and value == self.auto:
            return value
        if self.auto is not None and isinstance(value, str):
            raise ConfigError(f"config key {key!r} = {value!r}: give a number [{self.unit}] or "
                              f"{self.auto!r}")
        if self.choices is not None:
            return require_choice(key, value, self.choices)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"config key {key!r} must be true or false, got {value!r}")
            return value
        if isinstance(default, str) and self.auto is None:
            if not isinstance(value, str):
                raise ConfigError(f"config key {key!r} must be a string, got {value!r}")
            return value
        lo, hi = (parsed[b] if isinstance(b, str) else b for b in (self.lo, self.hi))
        if isinstance(default, int):
            return require_int_range(key, value, int(lo), int(hi))
        if self.positive:
            return require_positive(key, value)
        return require_range(key, value, lo, hi, lo_open=self.lo_open, hi_open=self.hi_open)


def option(default: Any, **check: Any) -> Any:
    """A dataclass field with ``default`` and its :class:`Option` (keyword arguments)."""
    return dataclasses.field(default=default, metadata={"option": Option(**check)})


def required(kind: type = float, **check: Any) -> Any:
    """A dataclass field without a default: the key must be given, its value checked as
    ``kind`` (float, int, str, bool) with the :class:`Option` of ``check``. Declare these
    before a table's defaulted fields (a dataclass rule)."""
    return dataclasses.field(metadata={"option": Option(kind=kind, **check)})


@dataclass(frozen=True)
class ConfigTable:
    """Base of the typed tables: subclasses are frozen dataclasses of :func:`option` fields
    and set ``TABLE``, the table's dotted name in the TOML file."""

    TABLE: ClassVar[str] = ""

    @classmethod
    def parse(cls, user: Any = None, where: str | None = None,
              bounds: Mapping[str, Any] | None = None):
        """The table of the TOML ``user`` table (a mapping, or None for all defaults): unknown
        keys, missing :func:`required` keys and values out of range, in that order, are a
        ConfigError naming ``where.key``. ``bounds`` names values from outside the table that
        an :class:`Option` bound may name (``{"depth": domain.depth}``)."""
        where = cls.TABLE if where is None else where
        user = {} if user is None else user
        if not isinstance(user, Mapping):
            raise ConfigError(f"config key {where!r} must be a table, got {user!r}")
        fields = dataclasses.fields(cls)
        check_keys(user, [f.name for f in fields], where)
        for f in fields:
            if f.default is MISSING and f.name not in user:
                hint = f.metadata["option"].missing
                raise ConfigError(f"config key '{where}.{f.name}' is missing"
                                  + (f" ({hint})" if hint else ""))
        parsed: dict[str, Any] = {}
        scope = ChainMap(parsed, dict(bounds or {}))
        for f in fields:
            opt: Option = f.metadata["option"]
            parsed[f.name] = opt.check(f"{where}.{f.name}", user.get(f.name, f.default),
                                       f.default, scope)
        table = cls(**parsed)
        table.check(where)
        return table

    def check(self, where: str) -> None:
        """Checks that involve several fields (a subclass's; nothing here)."""

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Every key's default (what an empty table resolves to; :func:`required` keys have
        none and are left out)."""
        return {f.name: f.default for f in dataclasses.fields(cls) if f.default is not MISSING}

    @classmethod
    def options(cls) -> dict[str, Option]:
        """Every key's :class:`Option` (unit, range, choices)."""
        return {f.name: f.metadata["option"] for f in dataclasses.fields(cls)}

    def resolved(self) -> dict[str, Any]:
        """The table with every default filled, as ``config.resolved.json`` lists it."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def replace(self, **changes: Any):
        """A copy with ``changes`` (not re-checked: for code, not for user input)."""
        return dataclasses.replace(self, **changes)
