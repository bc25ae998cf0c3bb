"""Output files of the command line: written under a temporary name and renamed, so a failure
never leaves half a file; strict JSON (a value that is not finite is null)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
from pathlib import Path
from typing import Any, Iterable, Iterator


class OutputError(Exception):
    """An output that cannot be written; the message names the file and the reason.
    `bad_argument`: the path itself is unusable (a directory), not the writing."""

    def __init__(self, message: str, bad_argument: bool = False) -> None:
        super().__init__(message)
        self.bad_argument = bad_argument


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """A temporary path next to `path` to write; renamed to `path` when the block succeeds.
    A special file (/dev/null, a FIFO) is written directly; a directory is refused."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror}") from None
    if mode is not None and stat.S_ISDIR(mode):
        raise OutputError(f"cannot write {path}: it is a directory (give a file name)", True)
    if mode is not None and not stat.S_ISREG(mode):
        try:
            yield path
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror}") from None
        return
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.part{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file (the same path, or links to one file)."""
    a, b = Path(a), Path(b)
    try:
        if a.resolve() == b.resolve():
            return True
    except (OSError, RuntimeError):  # a symlink loop: compared by the links below
        pass
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except (OSError, RuntimeError):
        return False


def refuse_inputs(outputs: Iterable[tuple[str, str | Path | None]],
                  inputs: Iterable[tuple[str, str | Path | None]]) -> None:
    """OutputError (a bad argument) when an output would replace an input or another output:
    a command never overwrites what it reads."""
    given_in = [(what, Path(p)) for what, p in inputs if p]
    seen: list[tuple[str, Path]] = []
    for what, p in outputs:
        if not p:
            continue
        path = Path(p)
        for other, q in given_in + seen:
            if same_file(path, q):
                raise OutputError(f"{what} {path} is also {other} {q}: refusing to overwrite "
                                  "it (give another name)", True)
        seen.append((what, path))


def finite(obj: Any) -> Any:
    """`obj` with every float that is not finite replaced by None (JSON has no NaN/Infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


def dumps(obj: Any) -> str:
    return json.dumps(finite(obj), allow_nan=False)
