"""Behaviour fingerprints: what a results file's recipe computes, replayed at a tiny budget.

A results file's code hash says which bytes of source made its numbers; any edit of those files
makes the hash differ, whether or not the edit changes what the code computes. The fingerprint
says what the code does: the recipe that wrote the file is run again with ``--fingerprint``
(the same cells: every variant, block count, group, backend, network, reward and seed of the
recorded command, with steps, epochs, scenes and episodes cut so the replay takes at most
``BUDGET_S`` on this machine), and its outputs are flattened to ``{pointer: value}`` leaves
(``outputs``): the rows' numbers and the ``extra`` histories, never timings, paths, code records
or text. The sha256 of the canonical JSON of the leaves is the fingerprint.

``python -m goalrl.results --check`` (``goalrl.core.results``) uses it when a file's code hash
changed: it replays the recorded fingerprint command under today's code; the same outputs mean
the edit kept the behaviour on the replayed paths, and today's code is recorded as verified;
different outputs fail, naming the first leaf that differs.

What it proves: on the replayed cells at the tiny budget, today's code computes the same numbers,
bit for bit, as the code that made the file. What it cannot see: paths the tiny budget never
takes (a branch taken only after many epochs, a scale-dependent schedule, a worker count), and
numbers that only the full budget shows (a change that cancels out at the tiny budget).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Iterator, Mapping
from typing import Any

BUDGET_S = 60.0  # at most this long for one results file's replay on this machine
FLAG = "--fingerprint"
# keys whose values are no behaviour: timings, throughputs, paths, code records and text
_SKIP = re.compile(
    r"(^|_)(time|times|wall|cpu|seconds|elapsed|utc|date|host|hostname|path|paths|dir|folder|"
    r"argv|code|provenance|notes|note|title|record|recording)($|_)|_s$|per_s|/s$|_per_sec"
)
# the recorded command's flags that name where a run reads or writes, or how it is scheduled:
# a replay sets its own (a fresh temporary folder, one worker, no bars, never reusing runs)
_DROP_VALUE = ("--runs", "--runs-root", "--results", "--out-dir", "--workers", "--jobs",
               "--executor", "--data", "--data-root", "--natural-data", "--record")
_DROP_FLAG = ("--no-progress", "--reuse", "--reuse-only", FLAG)


def skipped(key: str) -> bool:
    """True for a key whose value is not behaviour (a timing, a path, a code record, text)."""
    return bool(_SKIP.search(key.lower()))


def leaves(value: Any, pointer: str = "") -> Iterator[tuple[str, Any]]:
    """``(pointer, leaf)`` of a JSON value, depth first in key order, skipping ``skipped`` keys.

    A non-finite float is kept as its text (JSON has no NaN), so it still compares."""
    if isinstance(value, Mapping):
        for key in sorted(value, key=str):
            if not skipped(str(key)):
                yield from leaves(value[key], f"{pointer}/{key}")
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            yield from leaves(item, f"{pointer}/{i}")
    elif isinstance(value, float) and not math.isfinite(value):
        yield pointer, repr(value)
    else:
        yield pointer, value


def outputs(payload: Mapping[str, Any]) -> dict[str, Any]:
    """The behaviour of a results payload: its rows (label, ours, spread; the paper's numbers are
    constants) and its ``extra``, as ``{pointer: leaf}``."""
    rows = [{"label": r.get("label"), "ours": r.get("ours"), "spread": r.get("spread")}
            for r in payload.get("rows") or []]
    return dict(leaves({"rows": rows, "extra": payload.get("extra") or {}}))


def digest(leaf_map: Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON of the leaves."""
    text = json.dumps(list(leaf_map.items()), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def first_difference(old: Mapping[str, Any], new: Mapping[str, Any]) -> str | None:
    """The first leaf (in pointer order) that differs between two leaf maps, said in words;
    None when they are equal."""
    for pointer in sorted(set(old) | set(new)):
        if pointer not in new:
            return f"{pointer} is gone (recorded {old[pointer]!r})"
        if pointer not in old:
            return f"{pointer} is new ({new[pointer]!r})"
        if json.dumps(old[pointer]) != json.dumps(new[pointer]):
            return f"{pointer}: recorded {old[pointer]!r}, now {new[pointer]!r}"
    return None


def replay_args(argv: list[str]) -> list[str]:
    """The recorded command's arguments (``argv[1:]``) without the flags a replay sets itself:
    output and data folders, workers and executor, progress and reuse."""
    out, rest = [], list(argv[1:])
    while rest:
        arg = rest.pop(0)
        name = arg.split("=", 1)[0]
        if name in _DROP_VALUE:
            if "=" not in arg and rest:
                rest.pop(0)
            continue
        if name in _DROP_FLAG:
            continue
        out.append(arg)
    return out
