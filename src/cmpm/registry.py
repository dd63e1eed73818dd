"""A tiny explicit registry: name -> strategy factory, with did-you-mean errors.

Bases, recoveries, materials, kinematics and linear solvers are chosen by these names
(the names are what the CLI and case files use).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from .errors import CmpmInputError, did_you_mean

T = TypeVar("T")


class Registry(Generic[T]):
    """Map snake_case names to factories of one kind of strategy.

    Parameters
    ----------
    kind : str
        What is registered (``"basis"``, ``"recovery"`` ...); used in error messages.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, Callable[..., T]] = {}

    def register(self, name: str) -> Callable[[Callable[..., T]], Callable[..., T]]:
        """Decorator registering ``factory`` under ``name``."""

        def deco(factory: Callable[..., T]) -> Callable[..., T]:
            if name in self._items:
                raise KeyError(f"{self.kind} {name!r} registered twice")
            self._items[name] = factory
            return factory

        return deco

    def get(self, name: str, **kwargs: object) -> T:
        """Build the strategy registered as ``name``; unknown names raise CmpmInputError."""
        if name not in self._items:
            allowed = ", ".join(sorted(self._items))
            raise CmpmInputError(
                self.kind, name, f"must be one of {allowed}{did_you_mean(name, self._items)}"
            )
        return self._items[name](**kwargs)

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._items))
