"""Benchmark: wall time of `goalrl --help` and every `goalrl CMD --help` (target: under 0.5 s).

Each command runs as a fresh interpreter (`python -m goalrl.cli ... --help`), as a user's shell
would start it; the table shows the median and the worst of ``--repeats`` runs, and which heavy
modules (torch, torchrl, pybullet, pymunk) the help path imported (none is the target). Writes
bench/results/cli.json.

    python bench/cli.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from goalrl import __version__
from goalrl.core.io import atomic_write_text

OUT = Path("bench/results/cli.json")
TARGET_S = 0.5
HEAVY = ("torch", "torchrl", "tensordict", "pybullet", "pymunk", "cv2", "matplotlib")
COMMANDS = (
    (), ("quickstart",), ("data", "generate"), ("vision", "train"), ("vision", "eval"),
    ("rl", "train"), ("replay",), ("study", "serve"), ("study", "report"),
)


def help_time(command: tuple[str, ...]) -> float:
    """Seconds for one `goalrl COMMAND --help` in a new interpreter."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "goalrl.cli", *command, "--help"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def heavy_imports(command: tuple[str, ...]) -> list[str]:
    """Which of ``HEAVY`` the help path of ``command`` imports."""
    probe = (
        "import sys, contextlib, io\n"
        "from goalrl.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try: main(sys.argv[1:] + ['--help'])\n"
        "    except SystemExit: pass\n"
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe, *command], check=True, text=True,
                         capture_output=True).stdout.strip()
    return [m for m in out.split(",") if m]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=7, help="runs per command (default 7)")
    args = p.parse_args()
    baseline = statistics.median(
        _timed([sys.executable, "-c", "pass"]) for _ in range(args.repeats))
    rows = []
    for command in COMMANDS:
        times = [help_time(command) for _ in range(args.repeats)]
        rows.append({"command": " ".join(("goalrl", *command, "--help")),
                     "median_s": round(statistics.median(times), 3), "max_s": round(max(times), 3),
                     "heavy_imports": heavy_imports(command)})
    print(f"{'command':<34} {'median s':>9} {'max s':>7}  heavy imports")
    for r in rows:
        heavy = ", ".join(r["heavy_imports"]) or "-"
        print(f"{r['command']:<34} {r['median_s']:>9.3f} {r['max_s']:>7.3f}  {heavy}")
    print(f"(bare `python -c pass`: {baseline:.3f} s; target: every median under {TARGET_S} s)")
    ok = all(r["median_s"] < TARGET_S for r in rows)
    atomic_write_text(OUT, json.dumps({
        "benchmark": "cli_help", "goalrl_version": __version__, "python": platform.python_version(),
        "repeats": args.repeats, "python_startup_s": round(baseline, 3), "target_s": TARGET_S,
        "all_under_target": ok, "rows": rows,
    }, indent=2) + "\n")
    print(f"wrote {OUT}")
    return 0


def _timed(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - start


if __name__ == "__main__":
    sys.exit(main())
