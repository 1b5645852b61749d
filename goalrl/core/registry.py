"""Named registries with lazy built-ins: the one source of every choice list (CLI, configs, docs).

A registry knows its built-in names without importing them (``"module:attribute"`` strings), so the
command line can list and validate choices before torch or an engine is imported. Users add entries
with ``REGISTRY.register("name")`` as a decorator, or ``REGISTRY.register("name", obj)``; the same
name then works everywhere the registry is consulted (``goalrl ... --backend NAME`` included).

>>> SHAPES = Registry("shape", {"circle": "math:pi"})
>>> SHAPES.names()
['circle']
>>> SHAPES.register("square", 4)
4
>>> SHAPES.get("square")
4
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar, overload

T = TypeVar("T")


class Registry(Generic[T]):
    """name -> object, where built-ins are imported only when first asked for."""

    def __init__(self, kind: str, builtins: dict[str, str] | None = None) -> None:
        self.kind = kind
        self._lazy: dict[str, str] = dict(builtins or {})
        self._loaded: dict[str, T] = {}

    @overload
    def register(self, name: str) -> Callable[[T], T]: ...

    @overload
    def register(self, name: str, obj: T) -> T: ...

    def register(self, name: str, obj: Any = None) -> Any:
        """Add ``obj`` under ``name`` (or decorate it); a later registration replaces an earlier one."""
        if not name or not isinstance(name, str):
            raise ValueError(f"a {self.kind} name must be a non-empty string, got {name!r}")

        def deco(value: T) -> T:
            self._loaded[name] = value
            self._lazy.pop(name, None)
            return value

        return deco if obj is None else deco(obj)

    def unregister(self, name: str) -> None:
        """Remove ``name`` (tests that register toys clean up with this)."""
        self._loaded.pop(name, None)
        self._lazy.pop(name, None)

    def names(self) -> list[str]:
        """Every registered name, sorted; imports nothing."""
        return sorted({*self._lazy, *self._loaded})

    def __contains__(self, name: object) -> bool:
        return name in self._loaded or name in self._lazy

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def check(self, name: str) -> str:
        """Return ``name`` if registered; else ValueError ``unknown KIND 'x'; choose one of a, b``."""
        if name not in self:
            raise ValueError(f"unknown {self.kind} {name!r}; choose one of {', '.join(self.names())}")
        return name

    def get(self, name: str) -> T:
        """The object registered as ``name``, importing a built-in on first use."""
        self.check(name)
        if name not in self._loaded:
            module, _, attr = self._lazy[name].partition(":")
            value = importlib.import_module(module)
            # importing the module may itself register the name (decorators): prefer that
            if name not in self._loaded:
                for part in attr.split("."):
                    value = getattr(value, part)
                self._loaded[name] = value  # type: ignore[assignment]
            self._lazy.pop(name, None)
        return self._loaded[name]
