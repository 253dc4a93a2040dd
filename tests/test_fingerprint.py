"""value_digest: equal values give equal digests; any change of what a program would see
changes it (arrays, settings, the values a closure captured)."""

import dataclasses

import numpy as np
import pytest

from vtts_jax.fingerprint import value_digest


@dataclasses.dataclass
class _Thing:
    a: np.ndarray
    name: str
    inner: object = None


def _closure(arr, scale):
    def f(x):
        return scale * arr * x

    return f


def test_equal_values_give_equal_digests_across_objects():
    a = np.arange(6.0).reshape(2, 3)
    assert value_digest(_Thing(a, "x")) == value_digest(_Thing(a.copy(), "x"))
    assert value_digest(_closure(a, 2.0)) == value_digest(_closure(a.copy(), 2.0))
    assert value_digest({"b": 1, "a": (2, 3)}) == value_digest({"a": (2, 3), "b": 1})


@pytest.mark.parametrize("change", ["element", "dtype", "shape", "name", "nested"])
def test_any_change_changes_the_digest(change):
    a = np.arange(6.0).reshape(2, 3)
    base = _Thing(a, "x", _Thing(a, "y"))
    other = {
        "element": _Thing(np.where(a == 5.0, 5.0 + 1e-12, a), "x", _Thing(a, "y")),
        "dtype": _Thing(a.astype(np.float32), "x", _Thing(a, "y")),
        "shape": _Thing(a.reshape(3, 2), "x", _Thing(a, "y")),
        "name": _Thing(a, "z", _Thing(a, "y")),
        "nested": _Thing(a, "x", _Thing(a, "w")),
    }[change]
    assert value_digest(base) != value_digest(other)


def test_a_closure_is_keyed_by_what_it_captured_and_its_code():
    a = np.ones(3)
    assert value_digest(_closure(a, 2.0)) != value_digest(_closure(a, 3.0))
    assert value_digest(lambda x: x + 1) != value_digest(lambda x: x + 2)


def test_cycles_are_cut_and_opaque_objects_refused():
    t = _Thing(np.zeros(1), "c")
    t.inner = t
    assert isinstance(value_digest(t), str)
    with pytest.raises(TypeError, match="cannot see into"):
        value_digest(object())
