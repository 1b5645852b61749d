"""The TensorBoard and W&B loggers with the real packages (issue 38): a tiny `goalrl rl train` run
per logger, in its own process as a user runs it, then its files read back. No network: W&B runs
with ``WANDB_MODE=offline``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

TINY = ["--env", "navigation", "--steps", "600", "--epochs", "3", "--n-envs", "4", "--no-progress",
        "--device", "cpu"]
LOGGED = {"success_rate", "epsilon", "loss", "episodes", "epoch_wall_s"}  # navigation has no OR


def _train(out: Path, logger: str, env: dict[str, str] | None = None) -> dict:
    argv = [sys.executable, "-m", "goalrl.cli", "rl", "train", *TINY, "--out", str(out),
            "--logger", logger]
    run_env = {**os.environ, **(env or {})}
    done = subprocess.run(argv, capture_output=True, text=True, env=run_env, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads((out / "results.json").read_text())


def test_tensorboard_event_file_holds_the_scalars(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    res = _train(tmp_path, "tensorboard")
    events = list(tmp_path.rglob("events.out.tfevents.*"))
    assert len(events) == 1
    acc = EventAccumulator(str(events[0].parent))
    acc.Reload()
    assert set(acc.Tags()["scalars"]) == LOGGED
    for name in ("success_rate", "epsilon", "episodes"):
        scalars = acc.Scalars(name)
        assert [e.step for e in scalars] == [h["steps"] for h in res["history"]]
        assert [e.value for e in scalars] == pytest.approx([h[name] for h in res["history"]])


def wandb_records(path: Path) -> list:
    """The protobuf records of a ``run-*.wandb`` file (W&B's LevelDB-style log: a 7-byte file
    header, then 32 KiB blocks of chunks, each with a 7-byte header: CRC32, length, type)."""
    import struct

    from wandb.proto import wandb_internal_pb2 as pb

    data, block, pos = path.read_bytes(), 32768, 7
    assert data[:4] == b":W&B"
    raw, buf = [], b""
    while pos + 7 <= len(data):
        left = block - pos % block
        _, length, kind = struct.unpack("<IHB", data[pos:pos + 7]) if left >= 7 else (0, 0, 0)
        if left < 7 or (kind == 0 and length == 0):  # block trailer / padding
            pos += left
            continue
        buf += data[pos + 7 : pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):  # a full record, or the last chunk of one
            raw.append(buf)
            buf = b""
    records = []
    for r in raw:
        rec = pb.Record()
        rec.ParseFromString(r)
        records.append(rec)
    return records


def _key(item) -> str:
    """An item's key: W&B writes it as ``key`` or as the path ``nested_key``."""
    return item.key or "/".join(item.nested_key)


def test_wandb_offline_run_leaves_its_files(tmp_path: Path) -> None:
    pytest.importorskip("wandb")
    env = {"WANDB_MODE": "offline", "WANDB_SILENT": "true", "WANDB_CONSOLE": "off",
           "WANDB_CONFIG_DIR": str(tmp_path / "config"), "WANDB_CACHE_DIR": str(tmp_path / "cache"),
           "WANDB_DATA_DIR": str(tmp_path / "data")}
    res = _train(tmp_path / "run", "wandb", env)
    runs = list((tmp_path / "run" / "wandb").glob("offline-run-*"))
    assert len(runs) == 1
    files = list(runs[0].glob("run-*.wandb"))
    assert len(files) == 1
    records = wandb_records(files[0])
    kinds = [r.WhichOneof("record_type") for r in records]
    assert kinds[-1] == "exit" and records[-1].exit.exit_code == 0  # the run was finished
    config = {}  # the run's config, then every later update of it, in order
    for r in records:
        kind = r.WhichOneof("record_type")
        if kind in ("run", "config"):
            config.update({_key(u): json.loads(u.value_json)
                           for u in (r.run.config if kind == "run" else r.config).update})
    assert config["env"] == "navigation" and config["steps"] == 600 and config["logger"] == "wandb"
    history: dict[str, list[tuple[int, float]]] = {}
    for r in records:
        if r.WhichOneof("record_type") == "history":
            items = {_key(i): json.loads(i.value_json) for i in r.history.item}
            for name in set(items) & LOGGED:
                history.setdefault(name, []).append((items["step"], items[name]))
    assert set(history) == LOGGED
    for name in ("success_rate", "epsilon", "episodes"):
        assert history[name] == [(h["steps"], pytest.approx(h[name])) for h in res["history"]]
