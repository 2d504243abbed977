"""Output paths checked before the work starts, so that a long run never fails at its end."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def check_folder(option: str, folder, given=None) -> Path:
    """Make sure ``folder`` exists (creating it and its parents) and that a file can be written in it.

    Raises ``ValueError`` that starts with ``option`` and the path the user gave (``given``, default
    ``folder``) and says why: a file in the way, a folder that cannot be created or written.
    """
    folder = Path(folder)
    given = folder if given is None else given
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = next((p for p in (folder, *folder.parents) if p.exists() and not p.is_dir()), folder)
        raise ValueError(f"{option} {given}: {blocker} is a file, not a folder") from None
    except OSError as err:
        raise ValueError(f"{option} {given}: cannot create the folder {folder}: {err.strerror}") from None
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as err:
        raise ValueError(f"{option} {given}: cannot write in the folder {folder}: {err.strerror}") from None
    return folder


def check_file(option: str, path) -> Path:
    """Make sure the file ``path`` can be written (see ``check_folder``; an existing file must be writable)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; give a file name")
    check_folder(option, path.parent, path)
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{option} {path}: the file exists and is not writable")
    return path
