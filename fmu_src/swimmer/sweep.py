"""Sweeps over a parameter grid on Dask, written chunk by chunk to a zarr store, resumable.

    swimmer sweep stability --links 2 --b 0.01:1:0.01 --k 0:2:0.001 --store map.zarr
    swimmer sweep nonlinear --links 2 --b 0.05:0.7:0.01 --k 0.1:0.5:0.01 --eps 0.01,0.1 --store finite.zarr

A sweep is a grid (its coordinates, in order) and a kind: ``stability`` (the linear verdict,
``maps.stability_map``) or ``nonlinear`` (finite perturbations, ``finite.finite_run``). The grid
is cut into chunks of whole rows of the kind's ``whole`` dimensions, sized from the measured
cost of one unit of work so that a chunk takes about ``TARGET_SECONDS``. Each chunk is one Dask
task; the client writes each result into the store as it arrives, then marks the chunk done
(``chunk_done``). So:

- a killed sweep, rerun with the same command, computes only the chunks not marked done (a chunk
  written but not yet marked is computed again: the results are deterministic);
- a worker lost mid-chunk is the scheduler's business: it gives the chunk to another worker;
- the store is an ordinary zarr group (``xarray.open_zarr``), with the grid's coordinates and the
  CF attributes of ``swimmer map`` (``map_file``); unfinished chunks hold their initial values
  (NaN, ``status`` -1 "pending", ``stable`` false): ``chunk_done`` says which are real.

Only the client touches the store: workers need the ``swimmer`` package, not the file system.
With no scheduler a ``LocalCluster`` of one-thread worker processes, one per core, runs the tasks.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import map_file

TARGET_SECONDS = 20.0  #: the work of one chunk, from the measured cost of one unit
MAX_UNITS = 4096  #: at most this many units (rows or points) per chunk
RETRIES = 2  #: a chunk whose task raises is tried this many more times
CONNECT_SECONDS = 10.0  #: how long to wait for a scheduler given by address
SPEC_ATTRIBUTE = "sweep_spec"  #: the store's attribute holding the sweep's definition (JSON)


@dataclass(frozen=True)
class Sweep:
    """A grid and what to compute on it.

    ``coords`` maps each dimension, in order, to its values; ``params`` is what the kind needs
    besides the grid (JSON-serialisable: it is compared when a sweep resumes).
    """

    kind: str
    coords: dict
    params: dict
    command: str = ""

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
    """The zarr store of a sweep."""

    path: Path
    layout: Layout
    names: list[str] = field(default_factory=list)

    def done(self) -> np.ndarray:
        import zarr
        return np.asarray(zarr.open_group(str(self.path), mode="r")["chunk_done"][:], dtype=bool)

    def write(self, index: int, values: dict) -> None:
        """The results of chunk ``index``, then its mark."""
        import zarr
        group = zarr.open_group(str(self.path), mode="r+")
        block = self.layout.block(index)
        for name, value in values.items():
            group[name][block] = value
        group["chunk_done"][index] = True


def create_store(sweep: Sweep, path: Path, layout: Layout) -> Store:
    """A new store: coordinates, the variables chunked as ``layout`` and filled with their pending
    values (written, not left to zarr's fill value, whose default would read as a result), metadata
    (consolidated)."""
    import dask.array as da
    import xarray as xr

    runner = sweep.runner
    variables = {}
    for name, (dtype, fill, attrs) in runner.variables(sweep).items():
        data = da.full(sweep.shape, fill, dtype=dtype, chunks=layout.chunks)
        variables[name] = (sweep.dims, data, attrs)
    ds = xr.Dataset(variables, coords={d: np.asarray(v, dtype=float) for d, v in sweep.coords.items()})
    ds["chunk_done"] = (("chunk",), da.zeros(len(layout), dtype=bool, chunks=1),
                        {"long_name": "chunk computed and written", "units": "1",
                         "flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "pending done"})
    map_file.describe_coordinates(ds)
    ds.attrs.update(runner.attributes(sweep))
    ds.attrs.update(map_file.global_attributes(runner.title(sweep), f"swimmer sweep {sweep.kind}", sweep.command))
    ds.attrs[SPEC_ATTRIBUTE] = json.dumps(sweep.spec)
    ds.attrs["chunk_shape"] = list(layout.chunks)
    encoding = {name: {"chunks": layout.chunks} for name in runner.variables(sweep)}
    encoding["chunk_done"] = {"chunks": (1,)}
    ds.to_zarr(str(path), mode="w-", consolidated=True, encoding=encoding, zarr_format=2)  # (pending values written)
    return Store(path, layout, list(runner.variables(sweep)))


def open_store(sweep: Sweep, path: Path) -> Store | None:
    """The store at ``path`` if it holds this sweep (to resume); ``None`` if there is none.

    Raises ``ValueError`` if it holds another sweep or is not a sweep's store."""
    import zarr

    if not path.exists():
        return None
    try:
        group = zarr.open_group(str(path), mode="r")
        spec = json.loads(group.attrs[SPEC_ATTRIBUTE])
        chunks = tuple(int(c) for c in group.attrs["chunk_shape"])
    except Exception as err:  # noqa: BLE001 -- anything unreadable is "not a sweep's store"
        raise ValueError(f"--store {path}: exists and is not a sweep's store ({type(err).__name__}: {err}); "
                         "give a new path") from None
    if spec != sweep.spec:
        differs = [key for key in ("kind", "coords", "params") if spec.get(key) != sweep.spec[key]]
        raise ValueError(f"--store {path}: holds another sweep (its {', '.join(differs)} differ); "
                         "give a new path, or the same command as the one that made it to resume it")
    return Store(path, Layout(chunks, sweep.shape), list(sweep.runner.variables(sweep)))


def connect(scheduler: str | None, workers: int | None):
    """A Dask client: of the scheduler at ``scheduler``, or of a new ``LocalCluster`` of ``workers``
    one-thread processes (default: the cores this process may use). Raises ``ValueError`` naming
    the address when the scheduler cannot be reached within ``CONNECT_SECONDS``."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=f"{CONNECT_SECONDS}s")
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise ValueError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there within "
                             f"{CONNECT_SECONDS:g} s ({type(err).__name__}: {err})") from None
    count = workers or len(os.sched_getaffinity(0))
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # the workers inherit it (see swimmer/__init__.py)
    cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    return Client(cluster)


def _describe(sweep: Sweep, block: tuple[slice, ...]) -> str:
    """The range of each dimension in a chunk, for messages."""
    parts = []
    for (dim, values), part in zip(sweep.coords.items(), block, strict=True):
        chosen = np.asarray(values)[part]
        parts.append(f"{dim} {chosen[0]:g}" if len(chosen) == 1 else f"{dim} {chosen[0]:g}..{chosen[-1]:g}")
    return ", ".join(parts)


def compute_chunk(kind: str, params: dict, coords: dict) -> dict:
    """One chunk's results (run on a worker): ``coords`` are the chunk's values of each dimension."""
    from . import sweep_kinds
    return sweep_kinds.KINDS[kind].compute(params, {d: np.asarray(v) for d, v in coords.items()})


class SweepError(RuntimeError):
    """A chunk's task failed (after its retries), or the probe did: the message names it and why."""


@dataclass
class Outcome:
    """How a sweep ended: chunks in the store, chunks computed by this call, seconds it took."""

    total: int
    computed: int
    seconds: float


def run(sweep: Sweep, path: Path, scheduler: str | None = None, workers: int | None = None,
        units: int | None = None, progress: bool = True) -> Outcome:
    """Compute every chunk of ``sweep`` not yet in the store at ``path`` (created if absent).

    ``units`` fixes the chunk size (units of work per chunk) of a new store instead of measuring
    it. The scheduler is reached before anything else, so a bad address costs no work.
    """
    from distributed import as_completed
    from tqdm import tqdm

    started = time.perf_counter()
    client = connect(scheduler, workers)
    try:
        store = open_store(sweep, path)
        if store is None:
            try:
                unit_seconds = 0.0 if units is not None else sweep.runner.probe(sweep)
            except Exception as err:  # noqa: BLE001 -- whatever the computation raised, reported whole
                raise SweepError(f"the first point failed, before any chunk: {type(err).__name__}: {err}") from err
            store = create_store(sweep, path, layout_for(sweep, unit_seconds, units))
        done = store.done()
        todo = [i for i in range(len(store.layout)) if not done[i]]
        futures = {}
        for i in todo:
            block = store.layout.block(i)
            coords = {d: list(np.asarray(v)[s]) for (d, v), s in zip(sweep.coords.items(), block, strict=True)}
            future = client.submit(compute_chunk, sweep.kind, sweep.params, coords, pure=False, retries=RETRIES,
                                   key=f"swimmer-sweep-{sweep.kind}-{i}-{os.getpid()}-{time.time_ns()}")
            futures[future] = i
        with tqdm(total=len(store.layout), initial=len(store.layout) - len(todo), unit="chunk",
                  disable=not progress, desc=f"sweep {sweep.kind}") as bar:
            for future in as_completed(futures):
                try:
                    values = future.result()
                except Exception as err:  # noqa: BLE001 -- the task's own exception, or the scheduler's
                    index = futures[future]
                    raise SweepError(f"chunk {index} ({_describe(sweep, store.layout.block(index))}) failed after "
                                     f"{RETRIES} retries: {type(err).__name__}: {err}; the chunks done are kept, "
                                     "the same command resumes") from err
                store.write(futures[future], values)
                bar.update()
        sweep.runner.finish(sweep, store)
        return Outcome(len(store.layout), len(todo), time.perf_counter() - started)
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None:
            cluster.close()
