"""`goalrl study serve` (the rating web page) and `goalrl study report` (human vs model table)."""

from __future__ import annotations

import argparse
import errno
import importlib
import json
import socket
from pathlib import Path
from typing import TYPE_CHECKING

from goalrl.study.catalog import PER_GROUP
from goalrl.study.limits import BODY_TIMEOUT_S, HEADER_BYTES, HEADER_TIMEOUT_S, KEEP_ALIVE_S

if TYPE_CHECKING:
    import uvicorn
    from starlette.types import ASGIApp

    from goalrl.study.catalog import Catalog


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="human rating study: serve the page, report the results")
    study_sub = p.add_subparsers(dest="study_command", metavar="ACTION", required=True)
    serve = study_sub.add_parser(
        "serve", help="serve the rating page and record ratings",
        description="Serve the rating page and record ratings. Connections: a request's line and "
                    f"headers must arrive within {HEADER_TIMEOUT_S:g} s of connecting or of the "
                    "previous response, or the connection is closed; a body must end within "
                    f"{BODY_TIMEOUT_S:g} s of its headers (408); an idle kept-alive connection is "
                    f"closed after {KEEP_ALIVE_S:g} s; headers are capped at {HEADER_BYTES} bytes.")
    serve.add_argument("--data", required=True, type=Path, help="dataset folder (test split)")
    serve.add_argument("--db", required=True, type=Path, help="SQLite file for the ratings")
    serve.add_argument("--port", type=int, default=8000, help="port (default: 8000)")
    serve.add_argument("--host", default="127.0.0.1", help="address (default: 127.0.0.1)")
    serve.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                       help="another host name subjects reach the server by (repeatable; the "
                            "bind address and, for 0.0.0.0, this machine's names are allowed)")
    serve.add_argument("--per-group", type=int, default=PER_GROUP,
                       help=f"images per scene group and subject (default: {PER_GROUP})")
    serve.add_argument("--seed", type=int, default=0, help="study seed for the samples")
    serve.set_defaults(func=run_serve)
    report = study_sub.add_parser("report", help="human accuracy per group beside the model's")
    report.add_argument("--db", required=True, type=Path, help="SQLite file of the study")
    report.add_argument("--data", required=True, type=Path, help="dataset folder of the study")
    model = report.add_mutually_exclusive_group()
    model.add_argument("--run", type=Path,
                       help="trained model run (goalrl vision train --out) (default: no model column)")
    model.add_argument("--predictions", type=Path,
                       help="JSON file: image id -> P(stable) (default: no model column)")
    report.add_argument("--out", type=Path, default=Path("study-report"),
                        help="output folder (default: study-report)")
    report.set_defaults(func=run_report)


def run_serve(args: argparse.Namespace) -> int:
    """Serve the study until interrupted."""
    import uvicorn

    from goalrl.study.app import create_app
    from goalrl.study.catalog import Catalog, Study
    from goalrl.study.store import RatingStore

    if not 0 < args.port < 65536:
        raise ValueError(f"--port must be 1-65535, got {args.port}")
    if args.per_group < 1:
        raise ValueError(f"--per-group must be at least 1, got {args.per_group}")
    check_allow_hosts(args.allow_host)  # before anything is opened or bound
    catalog = Catalog.load(args.data)
    sock = listen(args.host, args.port)  # a taken port fails here, before the database is touched
    try:
        study = Study(catalog, RatingStore(args.db), per_group=args.per_group, seed=args.seed)
        hosts = served_hosts(args.host, args.port, args.allow_host)
        app = create_app(study, allowed_hosts=hosts)
        print(f"goalrl study: {len(catalog.images)} test images in {len(catalog.groups())} "
              f"groups; ratings -> {args.db}")
        print(f"goalrl study: answering Host {', '.join(hosts)}")
        print(f"goalrl study: open http://{url_host(args.host)}:{args.port}/ (Ctrl+C to stop)")
        uvicorn.Server(server_config(app)).run(sockets=[sock])
    finally:
        sock.close()
    return 0


WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def server_config(app: ASGIApp, *, header_timeout: float = HEADER_TIMEOUT_S) -> uvicorn.Config:
    """The uvicorn settings of ``goalrl study serve``: an idle kept-alive connection is closed after
    KEEP_ALIVE_S; headers are capped at HEADER_BYTES and must be complete within
    ``header_timeout`` of connecting or of the previous response (``goalrl.study.connection``; the
    body's own timeout is the guard's); no WebSocket upgrades (the study has none)."""
    import uvicorn

    from goalrl.study.connection import header_timeout_protocol

    return uvicorn.Config(app, log_level="warning", timeout_keep_alive=KEEP_ALIVE_S,
                          h11_max_incomplete_event_size=HEADER_BYTES, ws="none",
                          http=header_timeout_protocol(header_timeout))


def check_allow_hosts(entries: list[str]) -> None:
    """ValueError naming the first ``--allow-host`` that is not a host name, IP address or
    ``host:port`` (``goalrl.study.guard.check_allowed``)."""
    from goalrl.study.guard import check_allowed

    for entry in entries:
        try:
            check_allowed(entry)
        except ValueError:
            raise ValueError(f"--allow-host {entry!r} is not a host name, IP address or "
                             "host:port") from None


def listen(host: str, port: int) -> socket.socket:
    """A socket listening on ``host:port``; ValueError (one line) when the port is taken."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        return socket.create_server((host, port), family=family)
    except OSError as exc:
        taken = exc.errno == errno.EADDRINUSE
        why = "is taken (is another server running there?)" if taken else f"failed: {exc}"
        raise ValueError(f"listening on {url_host(host)}:{port} {why}") from None


def url_host(host: str) -> str:
    """``host`` as written in a URL (IPv6 in brackets)."""
    return f"[{host}]" if ":" in host else host


def served_hosts(host: str, port: int, extra: list[str]) -> list[str]:
    """The ``Host`` values the server answers, each ``name:port``: the bind address (the loopback
    names for a loopback or wildcard bind, plus this machine's names for a wildcard one) and
    ``extra`` (``--allow-host``: a name gets ``port``, a ``name:port`` is kept)."""
    from goalrl.study.guard import parse_authority

    names = [host]
    if host in ("127.0.0.1", "localhost", "::1") or host in WILDCARD_HOSTS:
        names = ["127.0.0.1", "localhost", "::1"]
    if host in WILDCARD_HOSTS:
        names += [socket.gethostname(), socket.getfqdn()]
    with_port = [e for e in extra if (parse_authority(e) or ("", None))[1] is not None]
    names += [e for e in extra if e not in with_port]
    return list(dict.fromkeys([f"{url_host(n)}:{port}" for n in names if n] + with_port))


def run_report(args: argparse.Namespace) -> int:
    """Score the stored ratings and write the report files."""
    from goalrl.core.folders import folder_lock
    from goalrl.study.catalog import Catalog
    from goalrl.study.report import open_store, score_groups, write_report

    catalog = Catalog.load(args.data)
    ratings = open_store(args.db).ratings()
    if not ratings:
        raise ValueError(f"{args.db} has no ratings yet")
    unknown = sorted({r.image_id for r in ratings} - set(catalog.images))
    if unknown:
        raise ValueError(f"{len(unknown)} rated images are not in the test split of {args.data}, "
                         f"e.g. {unknown[0]!r}: is this the study's dataset?")
    rated = sorted({r.image_id for r in ratings})
    p_stable, source = model_predictions(args, catalog, rated)
    results = score_groups(ratings, catalog, p_stable)
    config = {"db": str(args.db), "data": str(args.data), "model": source}
    busy = (f"--out {args.out} is being written by another goalrl command (it holds the folder's "
            "lock); wait for it to finish or pass another --out")
    with folder_lock(args.out, busy):
        paths = write_report(results, args.out, subjects=len({r.subject for r in ratings}),
                             model_source=source, config=config, p_stable=p_stable)
    print(paths["md"].read_text(), end="")
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def model_predictions(args: argparse.Namespace, catalog: Catalog, ids: list[str]
                      ) -> tuple[dict[str, float] | None, str]:
    """P(stable) for ``ids`` from ``--predictions`` or ``--run``; (None, 'none') without either."""
    if args.predictions is not None:
        return load_predictions(args.predictions, ids), f"predictions file {args.predictions}"
    if args.run is None:
        return None, "none (pass --run or --predictions)"
    if not Path(args.run).is_dir():
        raise FileNotFoundError(f"model run folder not found: {args.run}")
    # Looked up at run time: the model's API lives in vision.train, written alongside this.
    train = importlib.import_module("goalrl.vision.train")
    if not hasattr(train, "predict_images") or not hasattr(train, "load_model"):
        raise ValueError("--run needs goalrl.vision.train.predict_images and load_model, missing "
                         "in this goalrl; pass --predictions FILE.json instead")
    masks = bool(train.load_model(Path(args.run)).masks)
    paths = [catalog.images[i].mask_path if masks else catalog.images[i].path for i in ids]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"the model in {args.run} needs foreground masks; "
                                f"{len(missing)} are missing, e.g. {missing[0]}")
    probs = train.predict_images(Path(args.run), paths, masks=masks)
    kind = "foreground masks" if masks else "RGB images"
    return {i: float(p) for i, p in zip(ids, probs, strict=True)}, f"run {args.run} ({kind})"


def load_predictions(path: Path, ids: list[str]) -> dict[str, float]:
    """Read ``{image id: P(stable)}``; every id in ``ids`` must be there with a value in [0, 1]."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"predictions file not found: {path}")
    try:
        data = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object {{image id: P(stable)}}")
    missing = [i for i in ids if i not in data]
    if missing:
        raise ValueError(f"{path}: no prediction for {len(missing)} rated images, "
                         f"e.g. {missing[0]!r}")
    out: dict[str, float] = {}
    for i in ids:
        p = data[i]
        if isinstance(p, bool) or not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
            raise ValueError(f"{path}: P(stable) of {i!r} must be a number in [0, 1], got {p!r}")
        out[i] = float(p)
    return out
