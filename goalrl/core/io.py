"""Atomic file writes: every file goalrl writes goes through a temporary name and a rename."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder, then rename."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    An OSError that names no file, or only the temporary one (a full disk, a read-only folder),
    is raised naming ``path``, so the CLI's one line says which file could not be written.
    """
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            # mkstemp's error names the temporary it tried (.NAME.XXXX.tmp), os.replace's both
            tried = exc.filename if _is_temporary(exc.filename, path) else tmp
            if naming(exc, path, tried) is not exc:
                raise naming(exc, path, tried) from exc
        raise


def _is_temporary(name: object, path: Path) -> bool:
    """Whether ``name`` is one of ``atomic_write_bytes``' temporaries for ``path``."""
    if not isinstance(name, str):
        return False
    other = Path(name)
    return other.parent == path.parent and other.name.startswith(f".{path.name}.")


def naming(exc: OSError, path: Path | str, *stand_ins: str | None) -> OSError:
    """``exc``, or the same error naming ``path`` when it names no file or one of ``stand_ins``
    (a temporary file written in ``path``'s place)."""
    if exc.errno is None or (exc.filename is not None and exc.filename not in stand_ins):
        return exc
    return type(exc)(exc.errno, exc.strerror, str(path))


def describe_os_error(exc: OSError) -> str:
    """One line for an OSError: ``PATH: no space left on device`` (both paths of a rename)."""
    why = exc.strerror or str(exc) or type(exc).__name__
    why = why[:1].lower() + why[1:]
    if exc.filename is None:
        return why
    if exc.filename2 is not None:
        return f"{exc.filename} -> {exc.filename2}: {why}"
    return f"{exc.filename}: {why}"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
