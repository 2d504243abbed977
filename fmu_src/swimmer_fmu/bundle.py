"""Which copy of the Python packages ``swimmer`` and ``swimmer_fmu`` a process runs for an FMU.

Every FMU of this project carries its own copy of both packages in ``resources/``. Inside one
Python host (fmpy, libcosimpy) all FMUs share one ``sys.modules``, where a name is imported once;
and hosts delete an FMU's extracted folder once its instance is freed (fmpy's ``simulate_fmu``).
The FMU's bridge (``native/bridge.c``) therefore asks ``admit`` for its model class instead of
importing it, and calls the returned ``release`` when the instance is freed. ``admit``:

- loads the two packages from this FMU's ``resources/`` when the process has none loaded;
- shares the loaded ones when they are the same code (equal ``digest``), adding this FMU's folders
  to the packages' search paths, so that a later import still finds its files after the folder
  that first served them was deleted;
- replaces them when they are other code that no live instance runs any more (an FMU of another
  build, run before this one): they are removed from ``sys.modules`` and this FMU's are loaded;
- refuses, naming both, when other code is still running in an instance, or was imported by the
  host itself (Python cannot hold two modules of one name: run such FMUs in separate processes);
- loads the pure-Python modules the FMU carries in ``resources/vendor`` (``VENDORED``) when the
  process cannot import them otherwise (a host's own installation wins);
- loads the model module (``Swimmer2.py``, ``Controller2.py``, ..) from this FMU's file, so a
  module of the same name from another build is never reused.

What was loaded for FMUs is kept in one registry module in ``sys.modules`` (``REGISTRY``), shared
by every FMU of this project in the process. This file is run by the bridge from the FMU's
``resources/swimmer_fmu/bundle.py`` before either package is imported: it uses the standard
library only.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import threading
import types
from dataclasses import dataclass, field
from pathlib import Path

PACKAGES = ("swimmer", "swimmer_fmu")  #: the packages every FMU of this project bundles
REGISTRY = "_swimmer_fmu_bundles"  #: the name of the shared registry module in ``sys.modules``
REGISTRY_FORMAT = 1  #: version of the registry's layout (another version is left alone: see ``_registry``)
VENDOR = "vendor"  #: the folder under ``resources/`` with the third-party modules an FMU carries
VENDORED = ("threadpoolctl",)  #: those modules (BSD-3-Clause; their licences in ``documentation/licenses``)
CATEGORY = "swimmer.python"  #: the FMU log category of a refusal


#: the adapter's folders that its FMUs do not carry: the sources of their binaries, and the FMI headers
NOT_BUNDLED = frozenset({"native", "fmi2"})


class BundleError(RuntimeError):
    """This FMU's packages cannot be loaded beside those in the process (``category``: its log category)."""

    category = CATEGORY


def digest(folder: Path) -> str:
    """SHA-256 (hex) of the sources under ``folder`` that an FMU carries (Python, and the motion kernel's C),
    their names and contents (the same fingerprint as ``swimmer.tools.cache.tree_digest``, which this file
    cannot import; the adapter's ``NOT_BUNDLED`` folders are left out)."""
    sha = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.suffix in (".py", ".c", ".h")
                       and not NOT_BUNDLED.intersection(p.relative_to(folder).parts)):
        sha.update(path.relative_to(folder).as_posix().encode() + b"\0" + path.read_bytes())
    return sha.hexdigest()


@dataclass
class Bundle:
    """The packages loaded for FMUs: their ``digests`` (package -> SHA-256), the ``modules`` loaded
    from an FMU (package -> module; packages the host had loaded are not among them), the
    ``folders`` (``resources/`` of each FMU that shares them, newest first), the model modules
    loaded with them, and the ``live`` instances (tokens) that run them."""

    digests: dict[str, str]
    modules: dict[str, types.ModuleType]
    folders: list[Path]
    models: set[str] = field(default_factory=set)
    live: set[object] = field(default_factory=set)


def _registry() -> types.ModuleType:
    """The registry module shared by the FMUs of this process (created by the first)."""
    registry = sys.modules.get(REGISTRY)
    if getattr(registry, "FORMAT", None) != REGISTRY_FORMAT:  # none yet (or, from a later build, another layout)
        registry = types.ModuleType(REGISTRY, "The packages loaded for swimmer FMUs (swimmer_fmu/bundle.py).")
        registry.FORMAT, registry.lock, registry.bundle = REGISTRY_FORMAT, threading.RLock(), None
        sys.modules[REGISTRY] = registry
    return registry


def admit(resources: str, model: str):
    """The class ``model`` of the FMU whose resources folder is ``resources``, and a function that
    releases it; raises ``BundleError`` if this process cannot run its packages (module docstring).

    Call ``release()`` once, when the instance made from the class is freed.
    """
    folder = Path(resources)
    wanted = {name: digest(folder / name) for name in PACKAGES}
    registry = _registry()
    with registry.lock:
        bundle = registry.bundle
        if bundle is not None and any(sys.modules.get(name) is not module for name, module in bundle.modules.items()):
            bundle = None  # replaced behind the registry's back (by the host): judged below as the host's
        if bundle is not None and bundle.digests != wanted:
            if bundle.live:
                raise BundleError(
                    f"this process runs {len(bundle.live)} instance(s) of an FMU built from other code (its packages "
                    f"{', '.join(bundle.modules)} from {bundle.folders[0]}), and Python cannot load this FMU's own "
                    f"copy ({folder}) beside them: free those instances first, or run each FMU in its own process")
            _evict(bundle)
            bundle = None
        if bundle is None:
            bundle = registry.bundle = _load(folder, wanted)
        else:
            _share(bundle, folder)
        for name in VENDORED:
            if importlib.util.find_spec(name) is None:
                _load_module(name, folder / VENDOR / f"{name}.py")
        try:
            cls = getattr(_load_model(folder, model), model)
        except ModuleNotFoundError as err:  # a file of the FMU's own packages is missing: not a bug to trace
            top = (err.name or "").partition(".")[0]
            if top not in PACKAGES:
                raise
            raise BundleError(f"module {err.name} is missing from this FMU's copy of {top} ({folder / top}): the "
                              "FMU is incomplete; rebuild it") from None
        bundle.models.add(model)
        _check_complete(bundle)
        token = object()
        bundle.live.add(token)
    return cls, lambda: _release(registry, bundle, token)


def _release(registry: types.ModuleType, bundle: Bundle, token: object) -> None:
    with registry.lock:
        bundle.live.discard(token)


def _load(folder: Path, wanted: dict[str, str]) -> Bundle:
    """Load from ``folder`` each package the process lacks; refuse a loaded one that is other code."""
    for name in PACKAGES:
        module = sys.modules.get(name)
        if module is not None:  # the host's own import (it may be the same code: then it is shared)
            where = Path(getattr(module, "__file__", None) or "").parent
            if not where.is_dir() or digest(where) != wanted[name]:
                raise BundleError(
                    f"this process already runs a different version of package {name!r} (from {where}), imported by "
                    f"the host, and Python cannot load this FMU's own copy ({folder / name}) beside it; run each FMU "
                    "in its own process")
    modules = {name: _load_package(name, folder / name) for name in PACKAGES if name not in sys.modules}
    return Bundle(digests=wanted, modules=modules, folders=[folder])


def _load_package(name: str, location: Path) -> types.ModuleType:
    """Import package ``name`` from the folder ``location`` (whatever ``sys.path`` says)."""
    spec = importlib.util.spec_from_file_location(name, location / "__init__.py",
                                                  submodule_search_locations=[str(location)])
    if spec is None:
        raise BundleError(f"the FMU's package {name} is missing from {location}: the FMU is incomplete")
    return _execute(spec)


def _load_model(folder: Path, model: str) -> types.ModuleType:
    """The model module ``model`` from ``folder`` (``folder/model.py``), loaded unless it already is."""
    path = folder / f"{model}.py"
    module = sys.modules.get(model)
    if module is not None and Path(getattr(module, "__file__", "")) == path:
        return module
    return _load_module(model, path)


def _load_module(name: str, path: Path) -> types.ModuleType:
    """Import the module ``name`` from the file ``path`` into ``sys.modules`` (replacing one of that name)."""
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or not path.is_file():
        raise BundleError(f"the FMU's module {name} is missing ({path}): the FMU is incomplete")
    return _execute(spec)


def _execute(spec) -> types.ModuleType:
    """The module of ``spec``, executed as ``sys.modules[spec.name]`` (removed again if it fails)."""
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[spec.name]
        raise
    return module


def _share(bundle: Bundle, folder: Path) -> None:
    """Let the loaded packages (and their subpackages) find their files in ``folder`` too, first."""
    bundle.folders.insert(0, folder)
    for name, module in list(sys.modules.items()):
        top = name.partition(".")[0]
        path = getattr(module, "__path__", None)
        if top in bundle.modules and isinstance(path, list):
            location = str(folder.joinpath(*name.split(".")))
            if location not in path:
                path.insert(0, location)


def _evict(bundle: Bundle) -> None:
    """Remove the packages loaded for FMUs, their submodules and the model modules from ``sys.modules``."""
    for name in list(sys.modules):
        if name.partition(".")[0] in bundle.modules or name in bundle.models:
            del sys.modules[name]


def _check_complete(bundle: Bundle) -> None:
    """Refuse if a module of the FMU's packages came from elsewhere (an installation filling a gap
    in an incomplete FMU), which would run code the FMU does not carry."""
    for name, module in list(sys.modules.items()):
        top, file = name.partition(".")[0], getattr(module, "__file__", None)
        if top not in bundle.modules or not file:
            continue
        if not any(Path(file).is_relative_to(folder / top) for folder in bundle.folders):
            raise BundleError(f"module {name} was loaded from {file}, outside this FMU's copy of {top} "
                              f"({bundle.folders[0] / top}): the FMU is incomplete, or another installation "
                              "filled a gap")
