"""Helpers shared by the CLI commands: one-line errors and exit codes."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import NoReturn, Optional

import typer


def fail(message: str, code: int = 1) -> NoReturn:
    """Print a one-line error naming the problem to stderr and exit with a non-zero status."""
    typer.echo(f"error: {' '.join(message.split())}", err=True)
    raise typer.Exit(code)


def short_path(path: object, limit: int = 120) -> str:
    """A path for a message; a very long one keeps its start and end and says how long it is."""
    text = str(path)
    return text if len(text) <= limit else f"{text[:60]}...{text[-40:]} ({len(text)} characters)"


@contextlib.contextmanager
def file_errors() -> Iterator[None]:
    """Turn an OSError about a file (too long a name, no permission, disk full) into `error: ...`."""
    try:
        yield
    except OSError as exc:
        where = f"{short_path(exc.filename)}: " if getattr(exc, "filename", None) else ""
        fail(f"{where}{exc.strerror or exc}")


def url_or_deprecated_db(url: Optional[str], db: Optional[str]) -> Optional[str]:
    """The database URL of a command that took `--db` before it took `--url` (as `db` and
    `participants` do): `--db` still works, with a warning on stderr; both at once must agree."""
    if db is None:
        return url
    if url is not None and url != db:
        fail(f"--url {url} and the deprecated --db {db} name different databases; pass only --url")
    typer.echo("warning: --db is deprecated; use --url (the same option as `db` and `participants`)", err=True)
    return db


def _flush_c_stdio() -> None:
    """Flush the C library's stdio buffers (a C extension's printf sits there until exit)."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to reach (not Linux/macOS)
        pass


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Everything written to stdout meanwhile, by Python or by C code on file descriptor 1 (e.g.
    an extension's import banner), goes to stderr instead, so that stdout holds only what the
    command prints after it (a table meant to be piped). A stdout without a descriptor (a test
    runner's buffer) is left alone."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None
    if fd is None:
        with contextlib.redirect_stdout(sys.stderr):
            yield
        return
    saved = os.dup(fd)
    try:
        _flush_c_stdio()
        os.dup2(sys.stderr.fileno(), fd)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        _flush_c_stdio()
        os.dup2(saved, fd)
        os.close(saved)
