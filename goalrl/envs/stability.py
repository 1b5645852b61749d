"""Stability of placed structures through a physics backend, cached by structure.

A structure is the set of its placements (orient, row, col); its key packs the sorted block codes
(``goalrl.envs.blocks.encode``) into one int64, so lookups for a whole batch are a ``searchsorted``
and only structures never seen before reach the backend. Static stability does not depend on the
building order, so the same structure always gets the same answer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from goalrl.backends import Backend, make_backend
from goalrl.envs.blocks import code_base, decode, scene_of


@dataclass
class CacheStats:
    """Counts of stability lookups: ``hits`` answered from the cache, ``misses`` simulated."""

    hits: int = 0
    misses: int = 0

    @property
    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 0.0


class StabilityCache:
    """Answers "does this structure stand?" for batches of structures, asking ``backend`` once each.

    Args:
        backend: backend name for ``goalrl.backends.make_backend`` or a Backend instance.
        grid_size: (H, W) of the env's grid.
        max_blocks: most blocks in one structure.
        enabled: False sends every query to the backend (for benchmarks).
        check_kwargs: passed to ``check_stability`` (seconds, hz, tau, early_exit).
    """

    def __init__(
        self,
        backend: str | Backend,
        grid_size: tuple[int, int],
        max_blocks: int,
        enabled: bool = True,
        check_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.grid_size = grid_size
        self.base = code_base(grid_size)
        if self.base ** max_blocks >= 2**63:
            raise ValueError(f"{max_blocks} blocks on a {grid_size} grid overflow the int64 cache key")
        self.powers = self.base ** torch.arange(max_blocks, dtype=torch.int64)
        self.backend_name = backend if isinstance(backend, str) else backend.name
        self._backend: Backend | None = None if isinstance(backend, str) else backend
        if isinstance(backend, str):
            make_backend(backend).close()  # fail now on an unknown name
        self.enabled = enabled
        self.check_kwargs = dict(check_kwargs or {})
        self.keys = torch.empty(0, dtype=torch.int64)
        self.values = torch.empty(0, dtype=torch.bool)
        self.stats = CacheStats()

    @property
    def backend(self) -> Backend:
        if self._backend is None:
            self._backend = make_backend(self.backend_name)
        return self._backend

    def key(self, codes: torch.Tensor) -> torch.Tensor:
        """int64 [K] key of structures given as block codes int64 [K, max_blocks] (0 = no block)."""
        return (codes.sort(dim=1).values * self.powers).sum(dim=1)

    def stable(self, codes: torch.Tensor) -> torch.Tensor:
        """bool [K]: whether each structure (codes int64 [K, max_blocks], 0 = no block) stands."""
        if codes.shape[0] == 0:
            return torch.empty(0, dtype=torch.bool)
        if not self.enabled:
            self.stats.misses += codes.shape[0]
            return torch.tensor([self._simulate(row) for row in codes], dtype=torch.bool)
        keys = self.key(codes)
        found, values = self._lookup(keys)
        new = 0
        if not found.all():
            new = self._insert(keys[~found], codes[~found])
            found, values = self._lookup(keys)
        self.stats.hits += codes.shape[0] - new
        return values

    def _lookup(self, keys: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if len(self.keys) == 0:
            none = torch.zeros_like(keys, dtype=torch.bool)
            return none, none
        pos = torch.searchsorted(self.keys, keys).clamp_(max=len(self.keys) - 1)
        return self.keys[pos] == keys, self.values[pos]

    def _insert(self, keys: torch.Tensor, codes: torch.Tensor) -> int:
        """Simulate each distinct new structure once and add it; return how many were new."""
        new_keys, first = _unique_first(keys)
        new_values = torch.tensor([self._simulate(codes[i]) for i in first], dtype=torch.bool)
        self.stats.misses += len(new_keys)
        all_keys = torch.cat([self.keys, new_keys])
        order = all_keys.argsort()
        self.keys = all_keys[order]
        self.values = torch.cat([self.values, new_values])[order]
        return len(new_keys)

    def _simulate(self, codes: torch.Tensor) -> bool:
        placements = [decode(int(c), self.grid_size) for c in codes.tolist() if c > 0]
        scene = scene_of(placements, self.grid_size)
        return bool(self.backend.check_stability(scene, **self.check_kwargs).stable)

    def structures(self) -> list[tuple[list[int], bool]]:
        """Every cached structure as (block codes, stable), in key order."""
        out = []
        for key, value in zip(self.keys.tolist(), self.values.tolist(), strict=True):
            codes = []
            while key:
                key, code = divmod(key, self.base)
                codes.append(code)
            out.append(([c for c in codes if c], bool(value)))
        return out

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None


def _unique_first(keys: torch.Tensor) -> tuple[torch.Tensor, list[int]]:
    """Distinct keys and the index of the first occurrence of each."""
    unique, inverse = torch.unique(keys, return_inverse=True)
    first = torch.full((len(unique),), len(keys), dtype=torch.int64)
    first.scatter_reduce_(0, inverse, torch.arange(len(keys)), reduce="amin")
    return unique, first.tolist()
