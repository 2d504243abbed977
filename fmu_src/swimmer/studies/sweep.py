"""Sweeps over a parameter grid on Dask, written chunk by chunk to a zarr store, resumable.

    swimmer sweep stability --links 2 --b 0.01:1:0.01 --k 0:2:0.001 --store map.zarr
    swimmer sweep nonlinear --links 2 --b 0.05:0.7:0.01 --k 0.1:0.5:0.01 --eps 0.01,0.1 --store finite.zarr

A sweep is a grid (its coordinates, in order) and a kind: ``stability`` (the linear verdict,
``maps.stability_map``) or ``nonlinear`` (finite perturbations, ``finite.finite_run``). The grid
is cut into chunks of whole rows of the kind's ``whole`` dimensions, sized from the measured
cost of one unit of work so that a chunk takes about ``TARGET_SECONDS``. Each chunk is one Dask
task; the client writes each result into the store as it arrives, then the SHA-256 of each of its
variables' values (``chunk_sha256``, ``digest``), then marks the chunk done (``chunk_done``). So:

- a killed sweep, rerun with the same command, computes only the chunks not marked done (a chunk
  written but not yet marked is computed again: the results are deterministic);
- a rerun first checks the store (``check_store``; ``swimmer sweep verify`` does it alone): the
  arrays' metadata against the sweep's definition (written again from it where it differs, and
  ``.zmetadata`` consolidated again), and every chunk marked done against its checksums: a chunk
  that does not read, or does not match, is named in a warning and computed again;
- a new store is built under a temporary name beside it and renamed once whole: a creation cut
  short (SIGKILL, a full disk) leaves no store, never a part of one;
- a store being written is locked (``flock`` on ``PATH.lock`` beside it, dropped by the kernel when
  the writer ends, however it ends): a second writer is refused, naming the holder's pid;
- a worker lost mid-chunk is the scheduler's business: it gives the chunk to another worker; a
  scheduler with no worker left for ``NO_WORKERS_SECONDS`` (the progress bar says so), or a lost
  scheduler, stops the sweep (``SweepError``, one line), the chunks done kept;
- SIGINT and SIGTERM never cut Dask's calls (``interrupts.held``): they are acted on between them
  (every ``POLL_SECONDS``), and the client and cluster are closed in order, Dask's loggers silenced;
- the store is an ordinary zarr group (``xarray.open_zarr``), with the grid's coordinates and the
  CF attributes of ``swimmer map`` (``map_file``); unfinished chunks hold their initial values
  (NaN, ``status`` -1 "pending", ``stable`` false): ``chunk_done`` says which are real.

Only the client touches the store: workers need the ``swimmer`` package, not the file system.
With no scheduler a ``LocalCluster`` of one-thread worker processes, one per core, runs the tasks.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io import map_file
from ..tools import interrupts

TARGET_SECONDS = 20.0  #: the work of one chunk, from the measured cost of one unit
MAX_UNITS = 4096  #: at most this many units (rows or points) per chunk
RETRIES = 2  #: a chunk whose task raises is tried this many more times
CONNECT_SECONDS = 10.0  #: how long to wait for a scheduler given by address
POLL_SECONDS = 0.5  #: how often a sweep waiting for its chunks looks at signals, the scheduler and its workers
NO_WORKERS_SECONDS = 60.0  #: how long a sweep waits while the scheduler has no worker, before it stops
SPEC_ATTRIBUTE = "sweep_spec"  #: the store's attribute holding the sweep's definition (JSON)
CHECKSUM = "chunk_sha256"  #: the store's variable of the SHA-256 of each chunk's values, per variable


@dataclass(frozen=True)
class Sweep:
    """A grid and what to compute on it.

    ``coords`` maps each dimension, in order, to its values; ``params`` is what the kind needs
    besides the grid (JSON-serialisable: it is compared when a sweep resumes). ``engine``: what
    computes a point where the application chooses it (a sweep through an FMU: a picklable
    callable, sent with each chunk to the workers; the kind says what it is called with), ``None``
    for the core; it is not part of the store's definition.
    """

    kind: str
    coords: dict
    params: dict
    command: str = ""
    engine: Callable | None = field(default=None, compare=False)

    @property
    def dims(self) -> list[str]:
        return list(self.coords)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.coords.values())

    @property
    def spec(self) -> dict:
        """What must be equal for a store to be resumed: kind, grid and parameters."""
        return {"kind": self.kind, "coords": {d: [float(x) for x in v] for d, v in self.coords.items()},
                "params": self.params}

    @property
    def runner(self):
        from . import sweep_kinds
        return sweep_kinds.KINDS[self.kind]


@dataclass(frozen=True)
class Layout:
    """How the grid is cut: ``chunks[d]`` values of dimension ``d`` per chunk."""

    chunks: tuple[int, ...]
    shape: tuple[int, ...]

    @property
    def counts(self) -> tuple[int, ...]:
        return tuple(math.ceil(n / c) for n, c in zip(self.shape, self.chunks, strict=True))

    def __len__(self) -> int:
        return math.prod(self.counts)

    def block(self, index: int) -> tuple[slice, ...]:
        """The slices of chunk ``index`` (C order over the chunk grid)."""
        position = np.unravel_index(index, self.counts)
        return tuple(slice(p * c, min((p + 1) * c, n)) for p, c, n in zip(position, self.chunks, self.shape,
                                                                            strict=True))


def layout_for(sweep: Sweep, unit_seconds: float, units: int | None = None) -> Layout:
    """Chunks of about ``TARGET_SECONDS`` (or ``units`` units): the kind's whole dimensions in full,
    the others filled from the last one back."""
    runner = sweep.runner
    if units is None:
        units = int(min(MAX_UNITS, max(1, round(TARGET_SECONDS / max(unit_seconds, 1e-6)))))
    chunks = list(sweep.shape)
    whole = runner.whole(sweep)
    left = units
    for axis in reversed(range(len(chunks))):
        if sweep.dims[axis] in whole:
            continue
        chunks[axis] = max(1, min(sweep.shape[axis], left))
        left = max(1, left // chunks[axis])
    return Layout(tuple(chunks), sweep.shape)


@dataclass
class Store:
    """The zarr store of a sweep: ``names`` are its variables (the kind's, in order)."""

    path: Path
    layout: Layout
    names: list[str] = field(default_factory=list)

    def group(self, mode: str = "r"):
        """The zarr group, from each array's own metadata (not ``.zmetadata``, which only mirrors it)."""
        import zarr
        return zarr.open_group(str(self.path), mode=mode, use_consolidated=False)

    def done(self) -> np.ndarray:
        return np.asarray(self.group()["chunk_done"][:], dtype=bool)

    def write(self, index: int, values: dict) -> None:
        """The results of chunk ``index`` (``values[name]``, of the block's shape), their checksums, then its mark."""
        group = self.group("r+")
        block = self.layout.block(index)
        sums = np.zeros((len(self.names), 32), dtype=np.uint8)
        for j, name in enumerate(self.names):
            value = np.asarray(values[name], dtype=group[name].dtype)
            group[name][block] = value
            sums[j] = np.frombuffer(digest(name, value), dtype=np.uint8)
        group[CHECKSUM][index] = sums
        group["chunk_done"][index] = True


def digest(name: str, values: np.ndarray) -> bytes:
    """The SHA-256 (32 bytes) of one variable's values in one chunk: of its name, dtype, shape and bytes (C order)."""
    sha = hashlib.sha256(f"{name} {values.dtype.str} {values.shape} ".encode())
    sha.update(np.ascontiguousarray(values).tobytes())
    return sha.digest()


def _dataset(sweep: Sweep, layout: Layout):
    """What the store of ``sweep`` holds when new, and its zarr encoding: the coordinates, the variables chunked
    as ``layout`` and filled with their pending values (lazy), ``chunk_done`` and the checksums (all zero)."""
    import dask.array as da
    import xarray as xr

    runner = sweep.runner
    names = list(runner.variables(sweep))
    variables = {}
    for name, (dtype, fill, attrs) in runner.variables(sweep).items():
        data = da.full(sweep.shape, fill, dtype=dtype, chunks=layout.chunks)
        variables[name] = (sweep.dims, data, attrs)
    ds = xr.Dataset(variables, coords={d: np.asarray(v, dtype=float) for d, v in sweep.coords.items()})
    ds["chunk_done"] = (("chunk",), da.zeros(len(layout), dtype=bool, chunks=1),
                        {"long_name": "chunk computed and written", "units": "1",
                         "flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "pending done"})
    ds[CHECKSUM] = (("chunk", "checksummed_variable", "sha256_byte"),
                    da.zeros((len(layout), len(names), 32), dtype=np.uint8, chunks=(1, len(names), 32)),
                    {"long_name": "SHA-256 of each variable's values in each chunk, recorded before it is marked done",
                     "units": "1", "variables": " ".join(names),
                     "comment": "of the variable's name, dtype, shape and bytes in C order "
                                "(swimmer.studies.sweep.digest); "
                                "a resumed sweep computes again every chunk whose values do not match"})
    map_file.describe_coordinates(ds)
    ds.attrs.update(runner.attributes(sweep))
    ds.attrs.update(map_file.global_attributes(runner.title(sweep), f"swimmer sweep {sweep.kind}", sweep.command))
    ds.attrs[SPEC_ATTRIBUTE] = json.dumps(sweep.spec)
    ds.attrs["chunk_shape"] = list(layout.chunks)
    encoding = {name: {"chunks": layout.chunks} for name in names}
    encoding["chunk_done"] = {"chunks": (1,)}
    encoding[CHECKSUM] = {"chunks": (1, len(names), 32)}
    return ds, encoding


def _temporary(path: Path) -> str:
    """The prefix of the names under which stores of ``path`` are built (in its folder, then renamed)."""
    return f".{path.name}.creating-"


def create_store(sweep: Sweep, path: Path, layout: Layout) -> Store:
    """A new store at ``path``, built whole under a temporary name beside it, then renamed: a creation cut
    short (SIGKILL, a full disk) leaves no store, never a part of one. The pending values are written (not
    left to zarr's fill value, whose default would read as a result), the metadata consolidated. Call it
    holding the store's lock (``lock_store``): temporary stores of ``path`` left by a killed creation are removed.

    Raises ``ValueError`` naming the store and why it cannot be created (its temporary store removed)."""
    import dask

    for stale in path.parent.iterdir():
        if stale.name.startswith(_temporary(path)):
            shutil.rmtree(stale, ignore_errors=True)
    temporary = path.with_name(_temporary(path) + str(os.getpid()))
    ds, encoding = _dataset(sweep, layout)
    try:
        with dask.config.set(scheduler="synchronous"):  # here, by the client: not on the cluster's workers
            ds.to_zarr(str(temporary), mode="w-", consolidated=True, encoding=encoding, zarr_format=2)
        os.rename(temporary, path)
    except OSError as err:
        written = sum(f.stat().st_size for f in temporary.rglob("*") if f.is_file()) if temporary.exists() else 0
        shutil.rmtree(temporary, ignore_errors=True)
        raise ValueError(f"--store {path}: cannot create it ({err.strerror or err}, after {written} bytes of its "
                         f"empty store were written to {temporary}, now removed): free some space or give "
                         "another path") from None
    return Store(path, layout, list(sweep.runner.variables(sweep)))


def open_store(sweep: Sweep, path: Path, repair: bool = True) -> Store | None:
    """The store at ``path`` if it holds this sweep (to resume); ``None`` if there is none.

    Its metadata and every chunk marked done are checked (``check_store``): with ``repair``, each fault is
    mended (the metadata written again from the sweep's definition, a damaged chunk marked pending so that it
    is computed again) and named in one warning. Raises ``ValueError`` if it holds another sweep or is not a
    sweep's store."""
    import zarr

    if not path.exists():
        return None
    try:
        group = zarr.open_group(str(path), mode="r", use_consolidated=False)
        spec = json.loads(group.attrs[SPEC_ATTRIBUTE])
        chunks = tuple(int(c) for c in group.attrs["chunk_shape"])
    except Exception as err:  # noqa: BLE001 -- anything unreadable is "not a sweep's store"
        raise ValueError(f"--store {path}: exists and is not a sweep's store ({type(err).__name__}: {err}); "
                         "give a new path") from None
    if spec != sweep.spec:
        differs = [key for key in ("kind", "coords", "params") if spec.get(key) != sweep.spec[key]]
        raise ValueError(f"--store {path}: holds another sweep (its {', '.join(differs)} differ); "
                         "give a new path, or the same command as the one that made it to resume it")
    store = Store(path, Layout(chunks, sweep.shape), list(sweep.runner.variables(sweep)))
    log = logging.getLogger("swimmer")
    for line in check_store(sweep, store, repair).problems:
        log.warning("--store %s: %s", path, line)
    return store


@dataclass
class Check:
    """What ``check_store`` found: one line per fault (``problems``), the chunks done whose values match their
    checksums (``verified``), the damaged ones (``damaged``, indices) and those not yet done (``pending``)."""

    problems: list[str]
    verified: int
    damaged: list[int]
    pending: int


def _differences(have: dict, want: dict) -> str:
    """The keys of two metadata documents whose values differ, with both values (for messages)."""
    keys = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
    return ", ".join(f"{k} {json.dumps(have.get(k))[:40]}, not {json.dumps(want.get(k))[:40]}" for k in keys)


def _check_metadata(sweep: Sweep, store: Store, definition: Path, repair: bool) -> list[str]:
    """Each array's ``.zarray`` and ``.zattrs``, its entry in ``.zmetadata`` and the coordinates' values, against
    those of a new store of ``sweep`` (written, metadata only, to ``definition``); with ``repair``, each that
    differs is written again from it and ``.zmetadata`` consolidated again."""
    import dask
    import zarr

    ds, encoding = _dataset(sweep, store.layout)
    consolidated_file = store.path / ".zmetadata"
    try:
        consolidated = json.loads(consolidated_file.read_text())["metadata"]
    except (OSError, ValueError, KeyError, TypeError):
        consolidated = None
    problems, stale = [], consolidated is None
    with dask.config.set(scheduler="synchronous"):
        ds.to_zarr(str(definition), mode="w-", compute=False, consolidated=False, encoding=encoding, zarr_format=2)
    for name in ds.variables:
        for key in (".zarray", ".zattrs"):
            want = json.loads((definition / name / key).read_text())
            target = store.path / name / key
            try:
                have = json.loads(target.read_text())
            except (OSError, ValueError):
                have = None
            if have != want:
                fault = "missing or unreadable" if not isinstance(have, dict) else \
                    f"not the sweep's definition ({_differences(have, want)})"
                problems.append(f"{name}/{key} is {fault}" + ("; written again from the definition" if repair else ""))
                if repair:
                    target.parent.mkdir(exist_ok=True)
                    part = target.with_name(key + ".part")
                    part.write_text(json.dumps(want, indent=4))
                    os.replace(part, target)
                stale = True
            elif consolidated is not None and consolidated.get(f"{name}/{key}") != want:
                stale = True
    if stale and not problems:
        problems.append(".zmetadata (the consolidated metadata) does not mirror the arrays' own"
                        + ("; consolidated again" if repair else ""))
    group = store.group("r+" if repair else "r")
    for dim, values in sweep.coords.items():
        want = np.asarray(values, dtype=float)
        try:
            same = np.array_equal(np.asarray(group[dim][:]), want)
        except Exception:  # noqa: BLE001 -- any fault reading it (a lost or cut chunk) is "not its values"
            same = False
        if not same:
            problems.append(f"coordinate {dim}: not the sweep's values" + ("; written again" if repair else ""))
            if repair:
                group[dim][:] = want
    if repair and (stale or problems):
        zarr.consolidate_metadata(str(store.path), zarr_format=2)
    return problems


def _read(array, selection) -> tuple[np.ndarray | None, str]:
    """``array[selection]``, or ``None`` and why it cannot be read."""
    try:
        return np.asarray(array[selection]), ""
    except Exception as err:  # noqa: BLE001 -- whatever the codec or the file system raise: unreadable
        return None, f"unreadable ({type(err).__name__}: {err})"


def _view(definition: Path, path: Path, view: Path, names: list[str]) -> None:
    """At ``view``: the arrays ``names`` with the metadata of ``definition`` over the chunk files of the store at
    ``path`` (links to them): the chunks read as the sweep defines them, whatever the store's metadata says."""
    shutil.copytree(definition, view)
    for name in names:
        if not (path / name).is_dir():
            continue
        for entry in os.scandir(path / name):
            if not entry.name.startswith(".") and not (view / name / entry.name).exists():
                os.symlink(os.path.abspath(entry.path), view / name / entry.name)


def check_store(sweep: Sweep, store: Store, repair: bool = False) -> Check:
    """Check the store of ``sweep``: its metadata (``_check_metadata``), then each chunk marked done, whose
    every variable must read (as the sweep defines it) and match the checksum recorded with it. A chunk that
    does not is damaged: named in ``problems`` (what is wrong with which variable) and, with ``repair``,
    marked pending."""
    import zarr

    with tempfile.TemporaryDirectory() as folder:
        problems = _check_metadata(sweep, store, Path(folder) / "definition.zarr", repair)
        _view(Path(folder) / "definition.zarr", store.path, Path(folder) / "view.zarr",
              [*store.names, "chunk_done", CHECKSUM])
        group = zarr.open_group(str(Path(folder) / "view.zarr"), mode="r", use_consolidated=False)
        check = _check_chunks(sweep, store, group, repair)
    return Check(problems + check.problems, check.verified, check.damaged, check.pending)


def _check_chunks(sweep: Sweep, store: Store, group, repair: bool) -> Check:
    """``check_store``'s check of the chunks marked done, read from ``group`` (``_view``)."""
    count = len(store.layout)
    done, _ = _read(group["chunk_done"], slice(None))
    sums, _ = _read(group[CHECKSUM], slice(None))
    arrays = {name: _read(group[name], slice(None))[0] for name in store.names}
    problems, verified, damaged, pending = [], 0, [], 0
    for index in range(count):
        mark, why = (done[index], "") if done is not None else _read(group["chunk_done"], index)
        if mark is None:
            problems.append(f"chunk {index}: its mark in chunk_done is {why}"
                            + ("; marked pending, computed again" if repair else ""))
            if repair:
                store.group("r+")["chunk_done"][index] = False
        if mark is None or not bool(mark):
            pending += 1
            continue
        block = store.layout.block(index)
        key = ".".join(str(s.start // c) for s, c in zip(block, store.layout.chunks, strict=True))
        recorded = sums[index] if sums is not None else _read(group[CHECKSUM], index)[0]
        faults = [] if recorded is not None else ["its checksums are unreadable"]
        for j, name in enumerate(store.names):
            values, why = (arrays[name][block], "") if arrays[name] is not None else _read(group[name], block)
            if values is None:
                faults.append(f"{name}: {why}")
            elif recorded is not None and not recorded[j].any():
                faults.append(f"{name}: no checksum was recorded")
            elif recorded is not None and digest(name, values) != recorded[j].tobytes():
                # (a chunk of nothing but the fill value has no file: zarr does not write it)
                lost = "" if (store.path / name / key).is_file() else f" (its chunk file {name}/{key} is missing)"
                faults.append(f"{name}: its values do not match their checksum{lost}")
        if not faults:
            verified += 1
            continue
        damaged.append(index)
        problems.append(f"chunk {index} ({_describe(sweep, block)}) is damaged: {'; '.join(faults)}"
                        + ("; not counted as done, computed again" if repair else ""))
        if repair:
            store.group("r+")["chunk_done"][index] = False
    return Check(problems, verified, damaged, pending)


def verify(path: Path) -> tuple[Sweep, Check]:
    """``check_store`` of the store at ``path``, without changing it: the sweep is the one its attributes define.

    Raises ``ValueError`` if it is not a sweep's store."""
    import zarr

    try:
        group = zarr.open_group(str(path), mode="r", use_consolidated=False)
        spec = json.loads(group.attrs[SPEC_ATTRIBUTE])
        sweep = Sweep(spec["kind"], {d: np.asarray(v, dtype=float) for d, v in spec["coords"].items()},
                      spec["params"])
        sweep.runner  # noqa: B018 -- a known kind
        store = Store(path, Layout(tuple(int(c) for c in group.attrs["chunk_shape"]), sweep.shape),
                      list(sweep.runner.variables(sweep)))
    except Exception as err:  # noqa: BLE001 -- anything unreadable is "not a sweep's store"
        raise ValueError(f"STORE {path}: not a sweep's store ({type(err).__name__}: {err})") from None
    return sweep, check_store(sweep, store, repair=False)


def _lock_file(path: Path) -> Path:
    return path.with_name(path.name + ".lock")


def _holder(fd: int) -> str:
    """The pid holding the ``flock`` of the file open as ``fd``: from the kernel's table, ``/proc/locks`` (the
    holder may not have written its pid in the file yet), else from the file."""
    stat = os.fstat(fd)
    file = f"{os.major(stat.st_dev):02x}:{os.minor(stat.st_dev):02x}:{stat.st_ino}"
    try:
        with open("/proc/locks") as table:  # lines such as "1: FLOCK  ADVISORY  WRITE 2403 fe:00:2377337 0 EOF"
            for fields in map(str.split, table):
                if fields[1:2] == ["FLOCK"] and fields[5:6] == [file]:  # (a waiter's line reads "1: -> FLOCK ..")
                    return fields[4]
    except OSError:
        pass
    return os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"


@contextlib.contextmanager
def lock_store(path: Path):
    """Hold the lock of the store at ``path`` (being written): an exclusive ``flock`` on ``PATH.lock`` beside
    it, which holds this process's pid. The kernel drops the lock when the process ends, however it ends
    (SIGKILL too); the file stays (removing it would let two writers lock two files).

    Raises ``ValueError``, naming the store and the pid holding it, if another process holds it."""
    lock = _lock_file(path)
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise ValueError(f"--store {path}: cannot create its lock file {lock} ({err.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(f"--store {path}: another sweep (pid {_holder(fd)}) is writing it (it holds {lock}); "
                             "wait for it to end, or give another path") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def _locked(function):
    """``function(sweep, path, ...)`` run holding the lock of the store at ``path`` (``lock_store``)."""
    @functools.wraps(function)
    def locked(sweep: Sweep, path: Path, *args, **kwargs):
        with lock_store(path):
            return function(sweep, path, *args, **kwargs)
    return locked


class _LostSchedulerSaidBySweep(logging.Filter):
    """Drops distributed.client's "Failed to reconnect to scheduler after .. s, closing client": the
    sweep says that in its own one line ("lost the scheduler ..")."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Failed to reconnect to scheduler")


def connect(scheduler: str | None, workers: int | None):
    """A Dask client: of the scheduler at ``scheduler``, or of a new ``LocalCluster`` of ``workers``
    one-thread processes (default: the cores this process may use). Raises ``ValueError`` naming
    the address when the scheduler cannot be reached within ``CONNECT_SECONDS``."""
    from distributed import Client, LocalCluster

    client_log = logging.getLogger("distributed.client")
    if not any(isinstance(f, _LostSchedulerSaidBySweep) for f in client_log.filters):
        client_log.addFilter(_LostSchedulerSaidBySweep())
    if scheduler is not None:
        try:
            return Client(scheduler, timeout=f"{CONNECT_SECONDS}s")
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise ValueError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there within "
                             f"{CONNECT_SECONDS:g} s ({type(err).__name__}: {err})") from None
    count = workers or len(os.sched_getaffinity(0))
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # the workers inherit it (see swimmer/__init__.py)
    cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.CRITICAL)  # (a worker's errors reach the client with its task)
    return Client(cluster)


def _describe(sweep: Sweep, block: tuple[slice, ...]) -> str:
    """The range of each dimension in a chunk, for messages."""
    parts = []
    for (dim, values), part in zip(sweep.coords.items(), block, strict=True):
        chosen = np.asarray(values)[part]
        parts.append(f"{dim} {chosen[0]:g}" if len(chosen) == 1 else f"{dim} {chosen[0]:g}..{chosen[-1]:g}")
    return ", ".join(parts)


def compute_chunk(kind: str, params: dict, coords: dict, engine: Callable | None = None) -> dict:
    """One chunk's results (run on a worker): ``coords`` are the chunk's values of each dimension,
    ``engine`` the sweep's (``Sweep.engine``)."""
    from . import sweep_kinds
    return sweep_kinds.KINDS[kind].compute(params, {d: np.asarray(v) for d, v in coords.items()}, engine)


class SweepError(RuntimeError):
    """A chunk's task failed (after its retries), or the probe did: the message names it and why."""


@dataclass
class Outcome:
    """How a sweep ended: chunks in the store, chunks computed by this call, seconds it took."""

    total: int
    computed: int
    seconds: float


@_locked
def run(sweep: Sweep, path: Path, scheduler: str | None = None, workers: int | None = None,
        units: int | None = None, progress: bool = True) -> Outcome:
    """Compute every chunk of ``sweep`` not yet in the store at ``path`` (created if absent).

    ``units`` fixes the chunk size (units of work per chunk) of a new store instead of measuring
    it. The scheduler is reached before anything else, so a bad address costs no work.
    """
    started = time.perf_counter()
    with interrupts.held():  # Dask's calls are never cut by a signal: it is acted on between them (check)
        client = connect(scheduler, workers)
    store = None
    try:
        with interrupts.held():
            store = open_store(sweep, path)
        if store is None:
            try:
                unit_seconds = 0.0 if units is not None else sweep.runner.probe(sweep)
            except Exception as err:  # noqa: BLE001 -- whatever the computation raised, reported whole
                raise SweepError(f"the first point failed, before any chunk: {type(err).__name__}: {err}") from err
            with interrupts.held():
                store = create_store(sweep, path, layout_for(sweep, unit_seconds, units))
        with interrupts.held():
            return _compute(sweep, store, client, scheduler, progress, started)
    except KeyboardInterrupt as stop:
        if store is not None:
            done = int(store.done().sum())
            stop.add_note(f"{done} of {len(store.layout)} chunks, in {path}: the same command resumes the sweep")
        raise
    finally:
        with interrupts.ignored():
            _close(client)


def _compute(sweep: Sweep, store: Store, client, scheduler: str | None, progress: bool, started: float) -> Outcome:
    """``run``'s work once the store is there: submit the chunks not done, write each result as it comes
    (watching for signals, a lost scheduler and a cluster without workers), then the kind's ``finish``."""
    from concurrent.futures import CancelledError

    from distributed import wait
    from tqdm import tqdm

    done = store.done()
    todo = [i for i in range(len(store.layout)) if not done[i]]
    futures = {}
    for i in todo:
        block = store.layout.block(i)
        coords = {d: list(np.asarray(v)[s]) for (d, v), s in zip(sweep.coords.items(), block, strict=True)}
        future = client.submit(compute_chunk, sweep.kind, sweep.params, coords, sweep.engine,
                               pure=False, retries=RETRIES,
                               key=f"swimmer-sweep-{sweep.kind}-{i}-{os.getpid()}-{time.time_ns()}")
        futures[future] = i
    kept = "the chunks done are kept, the same command resumes"
    lost = SweepError(f"lost the scheduler ({scheduler or 'of the local cluster'}): the connection to it closed, "
                      f"and Dask cancelled the chunks not done; {kept}")
    pending, alone = set(futures), None  # alone: since when the scheduler has had no worker
    with tqdm(total=len(store.layout), initial=len(store.layout) - len(todo), unit="chunk",
              disable=not progress, desc=f"sweep {sweep.kind}") as bar:
        while pending:
            interrupts.check()
            try:
                with _losing_the_scheduler_is(lost, client):
                    wait(list(pending), timeout=POLL_SECONDS, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            if client.status != "running":
                raise lost
            finished = {future for future in pending if future.done()}
            pending -= finished
            for future in finished:
                index = futures[future]
                try:
                    values = future.result(timeout=POLL_SECONDS)
                except TimeoutError:  # its result was lost with its worker before it came: Dask computes it again
                    pending.add(future)
                    continue
                except CancelledError:
                    raise lost from None
                except Exception as err:  # noqa: BLE001 -- the task's own exception, or the connection's
                    if isinstance(err, OSError) and future.status != "error":  # the task ran: fetching its result
                        raise lost from None  # failed (CommClosedError: the scheduler's connection closed)
                    raise SweepError(f"chunk {index} ({_describe(sweep, store.layout.block(index))}) failed "
                                     f"after {RETRIES} retries: {type(err).__name__}: {err}; {kept}") from None
                store.write(index, values)
                bar.update()
            with _losing_the_scheduler_is(lost, client):  # (it may have gone since the check above)
                alone = _watch_workers(client, alone, bar, progress, kept)
    sweep.runner.finish(sweep, store)
    return Outcome(len(store.layout), len(todo), time.perf_counter() - started)


class _NotConnected(Exception):
    """The client's connection to its scheduler has closed (``_watch_workers``)."""


@contextlib.contextmanager
def _losing_the_scheduler_is(lost: SweepError, client):
    """Inside, the ways distributed says that the scheduler is gone raise ``lost`` instead: a
    ``CancelledError`` (every future, when the connection is lost), ``_NotConnected``, and a
    ``ValueError`` ("No global client found") once the client has given up reconnecting."""
    from concurrent.futures import CancelledError

    try:
        yield
    except (CancelledError, _NotConnected):
        raise lost from None
    except ValueError:
        if client.status == "running":
            raise
        raise lost from None


def _connected(client) -> bool:
    """Whether ``client``'s connection to its scheduler is open. distributed notices a closed one only
    when it starts to reconnect (its status then leaves "running"); the stream's own state says it
    at once."""
    stream = getattr(client, "scheduler_comm", None)
    comm = getattr(stream, "comm", None)
    return client.status == "running" and comm is not None and not comm.closed()


def _watch_workers(client, alone: float | None, bar, progress: bool, kept: str) -> float | None:
    """Since when the scheduler has had no worker (``None`` if it has one); says so on the progress bar (or
    in one line), and raises ``SweepError`` once that has lasted ``NO_WORKERS_SECONDS``; ``_NotConnected``
    when no worker is seen because the scheduler cannot be asked (distributed then answers from a cache)."""
    if client.scheduler_info(n_workers=0).get("n_workers", 0):
        if alone is not None:
            bar.set_postfix_str("")
        return None
    if not _connected(client):
        raise _NotConnected
    now = time.monotonic()
    if alone is None:
        alone = now
        if not progress:
            print(f"swimmer: the scheduler has no workers: waiting up to {NO_WORKERS_SECONDS:g} s for one",
                  file=sys.stderr, flush=True)
    if progress:
        bar.set_postfix_str(f"no workers for {now - alone:.0f} s (of {NO_WORKERS_SECONDS:g})")
    if now - alone > NO_WORKERS_SECONDS:
        raise SweepError(f"the scheduler has had no workers for {NO_WORKERS_SECONDS:g} s; {kept}")
    return alone


def _close(client) -> None:
    """Close ``client`` and its local cluster (if it made one), in that order, with Dask's loggers silenced:
    what it says of the connections it drops while shutting down is no news."""
    cluster = getattr(client, "cluster", None)
    logging.disable(logging.CRITICAL)
    try:
        client.close()
        if cluster is not None:
            cluster.close()
    finally:
        logging.disable(logging.NOTSET)
