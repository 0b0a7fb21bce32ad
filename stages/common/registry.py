"""Registries of interchangeable parts (detectors, trackers, solvers): the entries chosen by one config value."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Generic, TypeVar

from schemas.errors import UnknownChoiceError

T = TypeVar("T")


@dataclass(frozen=True)
class Registry(Mapping[str, T], Generic[T]):
    """A read-only ``name -> entry`` mapping whose names are the valid values of config key ``key``.

    ``kind`` names what an entry is (``"tracker"``) in the error :meth:`lookup` raises; iteration keeps the
    order the entries were registered in (the order the error lists them).
    """

    key: str
    kind: str
    entries: Mapping[str, T] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "entries", MappingProxyType(dict(self.entries)))

    def __getitem__(self, name: str) -> T:
        return self.entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def lookup(self, name: str) -> T:
        """The entry registered as ``name``; :class:`UnknownChoiceError` naming the key, the value and the
        valid choices otherwise."""
        try:
            return self.entries[name]
        except KeyError:
            raise UnknownChoiceError(f"{self.key}: unknown {self.kind} {name!r}; "
                                     f"known: {', '.join(self.entries)}") from None
