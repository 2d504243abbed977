"""The on-disk cache's file format: one ``.npz`` per result, which says what it was built for.

Each file holds the caller's arrays, the key it was built for (a string naming every input:
format version, source digest, parameters) and a SHA-256 checksum of the key and of every
array's name, dtype, shape and bytes. Files are written to a temporary name in the same folder
and renamed into place, so a reader never sees half a file and concurrent writers of one key do
no harm. A file that cannot be read, was built for another key, fails its checksum or holds
arrays of another layout is discarded (one warning, the file removed) and its result rebuilt;
a folder that cannot be written is skipped (one warning per process and folder). Neither raises.

Where the files live (``cache_dir``: ``$SWIMMER_CACHE``, else the first writable of the user's cache
folder and a private folder in the temporary folder) and the digest of the sources that every key
carries (``layers_digest``: of the layers that computed the result) are defined here too; ``entry``
puts a key and its file together.
"""

from __future__ import annotations

import errno
import hashlib
import logging
import os
import stat
import tempfile
import uuid
from functools import lru_cache
from pathlib import Path

import numpy as np

LOG = logging.getLogger(__name__)

KEY, CHECKSUM = "cache_key", "cache_sha256"  #: the members every cache file carries besides its arrays
ZIP_MAGIC = b"PK\x03\x04"  #: how an ``.npz`` file (a zip archive) begins

#: an expected array: its dtype and shape (``None`` for any length along that axis)
Layout = dict[str, tuple[type, tuple[int | None, ...]]]

_UNWRITABLE: set[Path] = set()  #: folders already reported as not writable in this process
#: ``cache_dir``'s default folder (``None``: none usable) for each tuple of candidate folders, probed once per process
_DEFAULTS: dict[tuple[Path, ...], Path | None] = {}
#: ``cache_dir``'s folder for each ``$SWIMMER_CACHE`` setting seen in this process (``None``: unreachable)
_SETTINGS: dict[str, Path | None] = {}


def tree_digest(folder: Path) -> str:
    """SHA-256 (hex) of the sources under ``folder`` (Python, and the motion kernel's C with its
    generated tables), their names and contents."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.suffix in (".py", ".c", ".h")):
        digest.update(path.relative_to(folder).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


PACKAGE = Path(__file__).resolve().parent.parent  #: the ``swimmer`` package's folder

#: the whole package's sources (16 hex digits), for provenance: the reports name the code they ran
SOURCE_DIGEST = tree_digest(PACKAGE)[:16]


@lru_cache(maxsize=None)
def layers_digest(*layers: str) -> str:
    """The digest (16 hex digits) of the sources of the package's ``layers`` (its subpackages,
    ``"tools"``, ``"model"``, ..): part of every cache key, so that a cached result never outlives the
    code that computed it (another version, a modified copy). A result computed in a layer depends
    on that layer and those below it only, since imports go downwards (``tests/test_layers.py``); so
    the key names those, and a change above them (the integrator, the command line) keeps it."""
    digest = hashlib.sha256()
    for layer in layers:
        digest.update(layer.encode() + b"\0" + tree_digest(PACKAGE / layer).encode() + b"\0")
    return digest.hexdigest()[:16]


def cache_dir() -> Path | None:
    """Where cached results are kept, or ``None`` for no cache.

    ``$SWIMMER_CACHE`` when set: ``off`` disables the cache, anything else is that folder as given (not
    probed; ``store`` reports it if it cannot be written), or ``None`` with one warning per process if
    the path cannot lead to a folder (``_unreachable``). Otherwise the first usable (see ``_unusable``) of
    ``$XDG_CACHE_HOME/swimmer-fmu`` (only when that variable is an absolute path), ``~/.cache/swimmer-fmu``
    and ``swimmer-fmu-cache-<effective uid>`` in ``tempfile.gettempdir()`` (``$TMPDIR``, else ``/tmp``), or
    ``None`` when none is. The candidates are probed once per process (again when the environment names
    other ones), with one warning when the first is passed over, naming it, why, and the folder used instead.
    """
    setting = os.environ.get("SWIMMER_CACHE", "")
    if setting.lower() == "off":
        return None
    if setting:
        if setting not in _SETTINGS:
            problem = _unreachable(setting)
            if problem:
                LOG.warning("SWIMMER_CACHE=%s %s: results are not cached", setting, problem)
            _SETTINGS[setting] = None if problem else Path(setting)
        return _SETTINGS[setting]
    candidates = _default_candidates()
    if candidates not in _DEFAULTS:
        _DEFAULTS[candidates] = _first_usable(candidates)
    return _DEFAULTS[candidates]


def _unreachable(setting: str) -> str | None:
    """Why no folder can be made or found at the path ``setting``, or ``None`` if one can: a symbolic link
    loop (in it or in a parent), or a symbolic link to nothing (which no folder can be made at)."""
    try:
        os.stat(setting)
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "is a symbolic link loop"
        if os.path.islink(setting):
            return f"is a symbolic link to {os.readlink(setting)}, which does not exist"
    return None


def _default_candidates() -> tuple[Path, ...]:
    """The folders ``cache_dir`` tries without ``$SWIMMER_CACHE``, in order; the last one is the private one."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    try:
        home = Path.home() / ".cache" / "swimmer-fmu"
    except RuntimeError:  # no $HOME, and the user is not in the user database
        home = Path("~", ".cache", "swimmer-fmu")  # refused by _unusable: not absolute
    private = Path(tempfile.gettempdir()) / f"swimmer-fmu-cache-{os.geteuid()}"
    folders = [Path(xdg) / "swimmer-fmu"] if os.path.isabs(xdg) else []
    return tuple(dict.fromkeys([*folders, home, private]))  # once each ($XDG_CACHE_HOME may be ~/.cache)


def _first_usable(candidates: tuple[Path, ...]) -> Path | None:
    """The first usable folder of ``candidates`` (the last one checked as private), or ``None``.

    Warns once if it is not the first: which folders could not be used and why, and which one is.
    """
    failures, chosen = [], None
    for folder in candidates:
        problem = _unusable(folder, private=folder == candidates[-1])
        if problem is None:
            chosen = folder
            break
        failures.append(f"{folder} ({problem})")
    if failures:
        outcome = "results are not cached" if chosen is None else f"using {chosen} instead"
        LOG.warning("cannot write the cache in %s: %s", ", nor in ".join(failures), outcome)
    return chosen


def _unusable(folder: Path, private: bool) -> str | None:
    """Why ``folder`` cannot hold the cache, or ``None`` if it can: it is created if missing (mode 0o700), and
    a probe file is created in it and removed. A ``private`` folder (in the temporary folder, which other
    users share) must moreover not be a symbolic link and must belong to this process's effective user."""
    if not folder.is_absolute():
        return "no absolute home folder"
    try:
        if private:
            try:
                folder.mkdir(mode=0o700)
            except FileExistsError:
                pass  # made earlier (by this user, if the checks below pass)
            info = folder.lstat()
            if stat.S_ISLNK(info.st_mode):
                return "it is a symbolic link"
            if info.st_uid != os.geteuid():
                return f"it belongs to another user (uid {info.st_uid})"
        else:
            folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
    except OSError as err:
        return _reason(folder, err)
    return None


def file_for(folder: Path, prefix: str, key: str) -> Path:
    """The cache file for ``key`` in ``folder``: ``{prefix}_{first 20 hex digits of sha256(key)}.npz``."""
    return folder / f"{prefix}_{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz"


def entry(prefix: str, key: str) -> tuple[Path, str] | None:
    """``(file, key)`` for ``key`` in ``cache_dir()`` (see ``file_for``), or ``None`` when the cache is off."""
    folder = cache_dir()
    return None if folder is None else (file_for(folder, prefix, key), key)


def checksum(key: str, arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 (hex) of ``key`` and of each array's name, dtype, shape and bytes (in name order)."""
    digest = hashlib.sha256(key.encode())
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"\0{name}\0{array.dtype.str}\0{array.shape}\0".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def store(path: Path, key: str, arrays: dict[str, np.ndarray | float]) -> bool:
    """Write ``arrays`` (arrays or numbers) with ``key`` and their checksum to ``path``; return whether it did.

    The file is written under a temporary name in the same folder and renamed into place. An
    ``OSError`` (folder not writable, not a folder, disk full) is logged, once per process and
    folder, and otherwise ignored.
    """
    arrays = {name: np.asarray(value) for name, value in arrays.items()}
    members = {**arrays, KEY: np.array(key), CHECKSUM: np.array(checksum(key, arrays))}
    folder = path.parent
    tmp = folder / f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        try:
            with open(tmp, "xb") as file:
                np.savez(file, **members)
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    except OSError as err:
        _report_unwritable(folder, err)
        return False
    return True


def _report_unwritable(folder: Path, err: OSError) -> None:
    """Warn that ``folder`` cannot hold the cache, unless this process already did."""
    if folder in _UNWRITABLE:
        return
    _UNWRITABLE.add(folder)
    LOG.warning("cannot write the cache in %s (%s): results are not cached there", folder, _reason(folder, err))


def _reason(folder: Path, err: OSError) -> str:
    """Why ``err`` was raised in writing to ``folder``, in words."""
    return "it is not a folder" if folder.exists() and not folder.is_dir() else err.strerror or str(err)


def load(path: Path, key: str, layout: Layout) -> dict[str, np.ndarray] | None:
    """The arrays cached in ``path`` for ``key``, or ``None`` if there are none (to rebuild them).

    A missing file is ``None`` silently. A file that is unreadable, was built for another key,
    fails its checksum or does not hold exactly the arrays of ``layout`` is discarded (see
    ``discard``).
    """
    try:
        arrays = _read(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except Exception as err:  # whatever a damaged file makes numpy or zipfile raise
        discard(path, f"unreadable ({type(err).__name__}: {err})")
        return None
    problem = _problem(arrays, key, layout)
    if problem:
        discard(path, problem)
        return None
    return {name: arrays[name] for name in layout}


def _read(path: Path) -> dict[str, np.ndarray]:
    """Every member of the ``.npz`` file ``path``, read in full (no pickles).

    Raises ``ValueError`` for a file that is not a zip archive (empty, random bytes, a lone
    ``.npy``), and whatever ``numpy`` or ``zipfile`` raise for a damaged one.
    """
    with open(path, "rb") as file:
        if file.read(len(ZIP_MAGIC)) != ZIP_MAGIC:
            raise ValueError(f"not an .npz archive, {path.stat().st_size} bytes")
        file.seek(0)
        with np.load(file, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}


def _problem(arrays: dict[str, np.ndarray], key: str, layout: Layout) -> str | None:
    """What is wrong with the members ``arrays`` of a cache file for ``key`` and ``layout``, or ``None``.

    Takes the key and checksum members out of ``arrays``.
    """
    stored_key, stored_sum = arrays.pop(KEY, None), arrays.pop(CHECKSUM, None)
    if stored_key is None or stored_sum is None or stored_key.dtype.kind != "U" or stored_sum.dtype.kind != "U":
        return "not a cache file of this format (no key or checksum)"
    if str(stored_sum) != checksum(str(stored_key), arrays):
        return "checksum mismatch (contents changed since written)"
    if str(stored_key) != key:
        return f"built for other inputs (key {str(stored_key)!r}, expected {key!r})"
    if sorted(arrays) != sorted(layout):
        return f"holds the arrays {sorted(arrays)}, expected {sorted(layout)}"
    for name, (dtype, shape) in layout.items():
        array = arrays[name]
        if array.dtype != np.dtype(dtype) or not _fits(array.shape, shape):
            return f"array {name} is {array.dtype} of shape {array.shape}, expected {np.dtype(dtype)} of shape {shape}"
    return None


def _fits(shape: tuple[int, ...], pattern: tuple[int | None, ...]) -> bool:
    """Whether ``shape`` matches ``pattern`` (``None`` matching any length)."""
    return len(shape) == len(pattern) and all(p is None or s == p for s, p in zip(shape, pattern, strict=True))


def discard(path: Path, reason: str) -> None:
    """Warn that the cache file ``path`` is unusable for ``reason``, and remove it if possible."""
    LOG.warning("discarding cache file %s: %s; rebuilding", path, reason)
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass  # a read-only folder: the rebuilt result will not be stored either, and says so
