"""The registry of interchangeable parts (stages.common.registry): lookups, errors, read-only mapping."""

from __future__ import annotations

import pytest

from schemas.errors import ConfigError, UnknownChoiceError
from stages.common.registry import Registry


def test_lookup_returns_the_entry_and_the_mapping_keeps_registration_order():
    r = Registry("demo.shape", "shape", {"square": 4, "triangle": 3, "hexagon": 6})
    assert r.lookup("triangle") == 3 and r["hexagon"] == 6
    assert list(r) == ["square", "triangle", "hexagon"] and len(r) == 3 and "square" in r
    assert dict(r.items()) == {"square": 4, "triangle": 3, "hexagon": 6}


def test_an_unknown_value_names_the_key_the_value_and_the_choices():
    r = Registry("demo.shape", "shape", {"square": 4, "triangle": 3})
    with pytest.raises(UnknownChoiceError) as err:
        r.lookup("circle")
    assert str(err.value) == "demo.shape: unknown shape 'circle'; known: square, triangle"
    # a ConfigError and a ValueError, as every invalid config value
    assert isinstance(err.value, ConfigError) and isinstance(err.value, ValueError)
    with pytest.raises(KeyError):
        r["circle"]


def test_the_registry_is_read_only_and_independent_of_the_dict_it_was_built_from():
    entries = {"square": 4}
    r = Registry("demo.shape", "shape", entries)
    entries["circle"] = 0
    assert list(r) == ["square"]
    with pytest.raises(TypeError):
        r.entries["circle"] = 0  # type: ignore[index]
    with pytest.raises(AttributeError):
        r.key = "other"  # type: ignore[misc]


def test_the_stage_registries_list_their_choices():
    from stages.detect.backends import BACKENDS
    from stages.refine.solvers import SOLVERS
    from stages.track.registry import TRACKERS

    for reg, key in ((BACKENDS, "detect.backend"), (TRACKERS, "track.tracker"), (SOLVERS, "refine.solver")):
        with pytest.raises(UnknownChoiceError, match=f"^{key}: unknown .* 'nope'; known: {', '.join(reg)}$"):
            reg.lookup("nope")
