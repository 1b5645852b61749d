"""``python -m goalrl.results --check``: is each results file still what today's code computes?

The rule, per results file:

1. its recorded code hashes the same: ok (the code that ran is the code here);
2. else the code a replay verified last (``fingerprint.verified``) hashes the same: ok;
3. else replay its behaviour fingerprint (``goalrl.core.replay``) under today's code: the same
   outputs are ok, and today's code is recorded as verified in the file, so the next check is
   fast again; different outputs fail, naming the file and the first output that differs; a
   replay past its budget, or one that fails, fails saying so. ``--no-replay`` skips this step
   (a changed file without a verified record then fails);
4. a file without a fingerprint whose code changed fails (rerun its recipe, or record one).

Legacy files without a code hash pass only while listed in ``results/LEGACY.txt``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from goalrl.core.fingerprint import BUDGET_S, first_difference
from goalrl.core.provenance import code_changes
from goalrl.core.replay import ReplayError, entry_args, replay, store_verified, verified_record
from goalrl.core.results import LEGACY_FILE, NO_PROVENANCE, RESULTS_DIR


@dataclass
class Check:
    """The outcome of ``check_results``: one line per file, the failures, and the counts."""

    lines: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    verified: int = 0
    replayed: int = 0
    legacy: int = 0

    def fail(self, text: str) -> None:
        self.failures.append(text)
        self.lines.append(f"FAIL {text}")

    def ok(self, text: str) -> None:
        self.verified += 1
        self.lines.append(f"ok {text}")

    def summary(self) -> str:
        return (f"results check: {self.verified} verified ({self.replayed} by replay), "
                f"{self.legacy} without provenance (allowed by {LEGACY_FILE}, NOT verified), "
                f"{len(self.failures)} failed")


@dataclass(frozen=True)
class CheckOptions:
    """How ``check_results`` verifies: replay changed files (``replay``) within ``budget_s`` each;
    ``force`` replays every file with a fingerprint, changed or not; ``only`` limits the check to
    the files of these names."""

    replay: bool = True
    budget_s: float = BUDGET_S
    force: bool = False
    only: frozenset[str] | None = None  # file names (``x.json``) to check; None: every file


def legacy_names(results_dir: Path) -> list[str]:
    """The names listed in ``results_dir/LEGACY.txt`` (one a line; ``#`` starts a comment)."""
    path = results_dir / LEGACY_FILE
    if not path.is_file():
        return []
    lines = (line.split("#", 1)[0].strip() for line in path.read_text().splitlines())
    return [line for line in lines if line]


def check_results(results_dir: Path | str = RESULTS_DIR, root: Path | str = ".",
                  options: CheckOptions | None = None) -> Check:
    """Verify every results file in ``results_dir`` (code under ``root``); see the module doc."""
    folder, out, opts = Path(results_dir), Check(), options or CheckOptions()
    allowed = legacy_names(folder)
    for path in sorted(folder.glob("*.json")):
        if opts.only is None or path.name in opts.only:
            _check_file(path, Path(root), path.name in allowed, out, opts)
    for name in allowed if opts.only is None else ():
        if not (folder / name).is_file():
            out.fail(f"{folder / LEGACY_FILE} lists {name}, but there is no {folder / name}")
    return out


def _check_file(path: Path, root: Path, allowed: bool, out: Check, opts: CheckOptions) -> None:
    try:
        data = json.loads(path.read_text())
        prov = data.get("provenance") or {}
    except (ValueError, AttributeError) as exc:
        out.fail(f"{path}: not a readable results file ({exc})")
        return
    if "code" not in prov:
        _legacy(path, allowed, out)
        return
    if allowed:
        out.fail(f"{path} has provenance now: remove {path.name} from {path.parent / LEGACY_FILE}")
        return
    try:
        changed = code_changes(prov["code"], root)
    except ValueError as exc:
        out.fail(f"{path}: {exc}")
        return
    if not changed and not opts.force:
        out.ok(f"{path} (code {prov['code']['sha256'][:12]})")
        return
    _check_changed(path, data, changed, root, out, opts)


def _legacy(path: Path, allowed: bool, out: Check) -> None:
    if not allowed:
        out.fail(f"{path}: {NO_PROVENANCE}, and not listed in {path.parent / LEGACY_FILE}")
        return
    out.legacy += 1
    out.lines.append(f"legacy {path}: {NO_PROVENANCE}")


def _check_changed(path: Path, data: dict[str, Any], changed: list[str], root: Path, out: Check,
                   opts: CheckOptions) -> None:
    entry = data.get("fingerprint")
    what = f"code changed since it was written: {', '.join(changed)}" if changed else "forced"
    if not isinstance(entry, dict):
        out.fail(f"{path}: {what}; it has no behaviour fingerprint to replay (rerun its recipe)")
        return
    verified = entry.get("verified")
    if verified and not opts.force and _unchanged(verified, root):
        out.ok(f"{path} (code {verified['sha256'][:12]} verified by replay {verified['time_utc']})")
        return
    if not opts.replay:
        out.fail(f"{path}: {what}; not replayed (--no-replay)")
        return
    _replay_and_compare(path, data, entry, root, out, opts)


def _replay_and_compare(path: Path, data: dict[str, Any], entry: dict[str, Any], root: Path,
                        out: Check, opts: CheckOptions) -> None:
    try:
        got = replay(entry["recipe"], entry_args(entry), data["name"], root, opts.budget_s)
    except (ReplayError, OSError) as exc:
        out.fail(f"{path}: {exc}")
        return
    diff = first_difference(entry["outputs"], got.outputs)
    if diff is not None:
        out.fail(f"{path}: behaviour changed: the fingerprint replay differs at {diff}")
        return
    record = verified_record(data, got, root)
    store_verified(path, data, record)
    out.replayed += 1
    out.ok(f"{path} (fingerprint {got.sha256[:12]} replayed in {got.wall_s:.1f} s; code "
           f"{record['sha256'][:12]} recorded as verified)")


def _unchanged(record: Any, root: Path) -> bool:
    try:
        return not code_changes(record, root)
    except ValueError:
        return False


__all__ = ["LEGACY_FILE", "Check", "CheckOptions", "check_results", "legacy_names"]
