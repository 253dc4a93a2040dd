"""A digest of a value: what two objects must share for a compiled program to serve both.

:func:`value_digest` walks an object the way a program traced from it would see it: numbers,
strings, arrays (numpy or concrete JAX, by dtype, shape and bytes), containers, dataclasses and
plain objects (by type and every attribute), functions (by code and the values their closures
captured). Two objects with equal digests trace to the same program, so the digest can key a
cache of compiled programs across instances (:class:`vtts_jax.soil.solver.solve.Problem`): a
key that lists its fields by hand misses the one a later change adds (the bug that a shared
compiled-system cache once had with ``pml_faces``); one that walks everything cannot.
"""

from __future__ import annotations

import enum
import functools
import hashlib
import sys
import types
from typing import Any

import numpy as np


def value_digest(obj: Any) -> str:
    """sha256 (hex) of ``obj``'s value (see the module docstring); cycles are cut by identity.

    Raises TypeError for a value it cannot see into (a tracer, a builtin with hidden state),
    rather than keying a cache by something that does not determine the program.
    """
    h = hashlib.sha256()
    _feed(h, obj, {})
    return h.hexdigest()


def _feed(h, obj: Any, seen: dict[int, tuple[int, Any]]) -> None:
    if obj is None or obj is Ellipsis or isinstance(obj, bool | int | float | complex | str
                                                       | bytes | range | enum.Enum):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
        return
    if isinstance(obj, slice):
        _feed(h, ("slice", obj.start, obj.stop, obj.step), seen)
        return
    if isinstance(obj, np.dtype) or (isinstance(obj, type) and issubclass(obj, np.generic)):
        h.update(f"dtype:{np.dtype(obj).str};".encode())
        return
    if isinstance(obj, np.generic):
        h.update(f"{obj.dtype.str}:{obj.item()!r};".encode())
        return
    if id(obj) in seen:
        h.update(f"ref:{seen[id(obj)][0]};".encode())
        return
    # the object is kept alive with its index: a temporary fed here (a closure's cell list, a
    # sorted set) freed before the walk ends would let a later one reuse its id and be taken
    # for a reference to it, so that equal values could digest differently
    seen[id(obj)] = (len(seen), obj)
    if isinstance(obj, np.ndarray) or _is_jax_array(obj):
        a = np.ascontiguousarray(np.asarray(obj))
        h.update(f"array:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
        return
    if isinstance(obj, list | tuple):
        h.update(f"{type(obj).__name__}[{len(obj)}](".encode())
        for x in obj:
            _feed(h, x, seen)
        h.update(b")")
        return
    if isinstance(obj, dict):
        h.update(f"dict[{len(obj)}](".encode())
        for k in sorted(obj, key=repr):
            _feed(h, k, seen)
            _feed(h, obj[k], seen)
        h.update(b")")
        return
    if isinstance(obj, frozenset | set):
        _feed(h, sorted(obj, key=repr), seen)
        return
    if isinstance(obj, types.FunctionType):
        code = obj.__code__
        h.update(f"fn:{obj.__module__}.{obj.__qualname__}:".encode())
        h.update(code.co_code)
        _feed(h, tuple(c for c in code.co_consts if not isinstance(c, types.CodeType)), seen)
        _feed(h, [c.cell_contents for c in (obj.__closure__ or ())], seen)
        _feed(h, obj.__defaults__, seen)
        _feed(h, obj.__kwdefaults__, seen)
        return
    if isinstance(obj, functools.partial):
        h.update(b"partial(")
        _feed(h, (obj.func, obj.args, obj.keywords), seen)
        h.update(b")")
        return
    if callable(obj) and hasattr(obj, "__wrapped__") and not hasattr(obj, "__code__"):
        h.update(b"wrapped(")  # jax.jit and functools.wraps: the function inside
        _feed(h, obj.__wrapped__, seen)
        h.update(b")")
        return
    if isinstance(obj, types.MethodType):
        _feed(h, obj.__func__, seen)
        _feed(h, obj.__self__, seen)
        return
    if isinstance(obj, type):
        h.update(f"type:{obj.__module__}.{obj.__qualname__};".encode())
        return
    if isinstance(obj, types.ModuleType):
        h.update(f"module:{obj.__name__};".encode())
        return
    fields = _attributes(obj)
    if fields is None:
        raise TypeError(f"value_digest cannot see into a {type(obj).__qualname__}")
    h.update(f"obj:{type(obj).__module__}.{type(obj).__qualname__}(".encode())
    for k in sorted(fields):
        h.update(f"{k}=".encode())
        _feed(h, fields[k], seen)
    h.update(b")")


def _is_jax_array(obj: Any) -> bool:
    jax = sys.modules.get("jax")  # not imported here: a digest of numpy values needs no JAX
    return jax is not None and isinstance(obj, jax.Array)


def _attributes(obj: Any) -> dict[str, Any] | None:
    """Every attribute of a plain object, dataclass or equinox module (slots included)."""
    out: dict[str, Any] = {}
    if hasattr(obj, "__dict__"):
        out.update(vars(obj))
    for cls in type(obj).__mro__:
        for name in getattr(cls, "__slots__", ()):
            if hasattr(obj, name) and name not in ("__dict__", "__weakref__"):
                out[name] = getattr(obj, name)
    if not out and not hasattr(obj, "__dict__"):
        return None
    return out
