"""Atomic output files: written to a temporary file in the target folder, then renamed into place.

A crash or a refused input therefore never leaves a half-written (or any) output file behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pandas as pd

from scenario_risk.errors import InputError


def check_output_file(path: str | os.PathLike, what: str = "output") -> Path:
    """Refuse, before any work, an output file that cannot be written: InputError naming the path and why.

    Checks that the folder exists and is a folder, that this process may create files in it, and that the path
    is not itself a folder. (Write permission is asked of the OS with os.access, which also holds for root.)
    """
    target = Path(path)
    folder = target.parent
    if not folder.exists():
        raise InputError(f"{target}: folder {folder} does not exist (create it first)")
    if not folder.is_dir():
        raise InputError(f"{target}: {folder} is a file, not a folder")
    if target.is_dir():
        raise InputError(f"{target}: is a folder; the {what} must be a file name")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{target}: no permission to write in folder {folder}")
    return target


def check_output_folder(out: str | os.PathLike, option: str = "--out") -> Path:
    """Refuse, before any work, a result folder that cannot be made or written into: InputError naming it and why.

    out may exist (a folder) or not yet (its nearest existing parent must be a folder this process may write in;
    os.access, which also holds for root). The message reads `cannot write OUT: permission denied`, or names the
    file that stands where a folder is needed.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {out}: exists and is not a folder")
    parent = next(a for a in [out.absolute(), *out.absolute().parents] if a.exists())
    if not parent.is_dir():
        raise InputError(f"cannot write {out}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        where = "" if parent == out.absolute() else f" (in {parent})"
        raise InputError(f"cannot write {out}: permission denied{where}")
    return out


def normal_permissions(path: str | os.PathLike) -> None:
    """Give a file made by mkstemp (mode 0600) the mode an ordinary new file gets: 0666 minus the umask."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to `path`; on success it replaces `path`, on any exception it is removed.

    The file ends with ordinary permissions (0644 under the usual umask), not mkstemp's private 0600.
    """
    target = check_output_file(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        normal_permissions(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_table(df: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write a parameter table as CSV or Parquet (by suffix), atomically; returns the path."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        raise InputError(f"{target}: unknown table format {suffix!r} (use .csv or .parquet)")
    with atomic_path(target) as tmp:
        if suffix == ".csv":
            df.to_csv(tmp, index=False, lineterminator="\n")
        else:
            df.to_parquet(tmp, index=False)
    return target


def write_text(text: str, path: str | os.PathLike) -> Path:
    """Write a text file atomically (UTF-8, as given); returns the path."""
    target = Path(path)
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return target
