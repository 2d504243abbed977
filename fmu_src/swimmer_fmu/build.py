"""Build ``SwimmerN.fmu`` (FMI 2.0 co-simulation) for any number of links.

    python -m swimmer_fmu.build --links 1 2 3 --dest dist

An FMU here is:

- ``modelDescription.xml``, written by the pythonfmu slave class itself (``SwimmerSlave.to_xml``);
- ``resources/``: the packages ``swimmer`` (the physics core) and ``swimmer_fmu`` (the adapter),
  the two-line slave module ``SwimmerN.py``, and ``swimmer_fmu.cfg``, which records the model
  identifier, the GUID, the digest of the sources it was built from (``sources_digest``) and the
  Python this FMU was built with (``runtime.describe``);
- ``binaries/linux64/``: ``SwimmerN.so``, the loader (``native/loader.c``, no Python needed to load
  it), and ``swimmer_fmu_bridge.so`` (``native/bridge.c``, against this Python's C API), both
  compiled here with the system's C compiler (``$CC``, default ``cc``), against old glibc symbol
  versions so that they load on glibc ``GLIBC_FLOOR`` and newer (``native/glibc_compat.h``). They
  replace pythonfmu's own binary (see ``native/bridge.c`` for why);
- ``documentation/``: ``index.html`` (equations, conventions, variables, what it needs to run), and
  the reference result of the default experiment, ``reference_result.csv`` and three figures (``reference.py``),
  computed by running the finished FMU with fmpy (``REFERENCE_COMMAND`` reproduces it).

The slave's model description and the reference run happen in fresh processes whose ``sys.path``
starts with the staged packages: they must import the copies that go into the FMU. ``core=``
builds from another copy of the core (the validation harness's deliberately broken variants).
The FMU is written to a temporary name and renamed, so ``dest`` never holds half an FMU.
"""

from __future__ import annotations

import argparse
import hashlib
import html
import importlib.metadata
import importlib.util
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

from swimmer.model.checks import check_n_links
from swimmer.model.defaults import MAX_LINKS
from swimmer.motion import kernel_build

from . import bundle, interface, runtime, ssp

ADAPTER = Path(__file__).resolve().parent
CORE = ADAPTER.parent / "swimmer"
NATIVE = ADAPTER / "native"  #: the project's C: the loader and the bridge
FMI2_HEADERS = ADAPTER / "fmi2"  #: the FMI 2.0 standard's headers, unmodified
PLATFORM = "linux64"
REFERENCE_INTERVAL = 0.1  #: output interval of the reference result (the trajectory does not depend on it)
REFERENCE_COMMAND = "fmpy simulate {name}.fmu --output-interval 0.1 --output-file reference_result.csv"
#: The oldest glibc the FMU's own binaries load on (x86-64 Linux): no symbol of ``<Model>.so`` or the bridge needs a
#: newer GLIBC_ version (``native/glibc_compat.h``; tests/test_fmu_binaries.py checks it with objdump). It is the
#: manylinux2014 floor (CentOS/RHEL 7). The Python the FMU runs, and its numpy and scipy, have their own needs.
GLIBC_FLOOR = "2.17"

SCRIPT = '''"""{name}: the swimmer with {n} link(s), an FMI 2.0 co-simulation slave (made by swimmer_fmu.build)."""
from swimmer_fmu.runtime import require

require("{name}")  # a missing numpy, scipy or pythonfmu is one clear message

from swimmer_fmu.slave import SwimmerSlave  # noqa: E402


class {name}(SwimmerSlave):
    N_LINKS = {n}
'''

CONTROLLER_SCRIPT = '''"""{name}: hinge controller of the {n}-link swimmer, FMI 2.0 (made by swimmer_fmu.build)."""
from swimmer_fmu.runtime import require

require("{name}")  # a missing numpy, scipy or pythonfmu is one clear message

from swimmer_fmu.controller import ControllerSlave  # noqa: E402


class {name}(ControllerSlave):
    N_LINKS = {n}
'''

DESCRIBE = """import sys
sys.path.insert(0, sys.argv[1])
slave = __import__(sys.argv[2]).__dict__[sys.argv[2]](instance_name="build", resources=sys.argv[1])
import xml.etree.ElementTree as ET
tree = ET.ElementTree(slave.to_xml({"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}))
ET.indent(tree)
tree.write(sys.argv[3], encoding="UTF-8", xml_declaration=True)
print(slave.guid)
"""

REFERENCE = """import sys
from fmpy import simulate_fmu
from fmpy.util import write_csv
write_csv(sys.argv[2], simulate_fmu(sys.argv[1], output_interval=float(sys.argv[3])))
"""


def model_name(n_links: int) -> str:
    """The FMU's model name and identifier: ``Swimmer<N>``."""
    return f"Swimmer{check_n_links(n_links)}"


def controller_name(n_links: int) -> str:
    """The hinge controller's model name and identifier: ``Controller<N>`` (a chain: 2 links or more)."""
    n = check_n_links(n_links)
    if n < 2:
        raise ValueError(f"a hinge controller needs a chain: 2 to {MAX_LINKS} links, got {n}")
    return f"Controller{n}"


def documentation(n_links: int) -> str:
    """``documentation/index.html`` of ``Swimmer<N>``: what it computes, its variables, what it needs to run."""
    name = model_name(n_links)
    text = Path(__file__).with_name("documentation.html").read_text()
    drop, keep = ("rigid", "chain") if n_links > 1 else ("chain", "rigid")  # a chain, or one rigid ellipse
    text = re.sub(f"<!--{drop}-->.*?<!--/{drop}-->", "", text, flags=re.S)
    text = text.replace(f"<!--{keep}-->", "").replace(f"<!--/{keep}-->", "")
    tables = (("parameter", interface.parameters(n_links)), ("input", interface.inputs(n_links)),
              ("output", interface.outputs(n_links)))
    return _fill(text, name, n_links, tables, interface.LOG_CATEGORIES).replace(
        "{reference_command}", html.escape(REFERENCE_COMMAND.format(name=name)))


def controller_documentation(n_links: int) -> str:
    """``documentation/index.html`` of ``Controller<N>``: its law, behaviour and variables."""
    from .controller import LOG_CATEGORIES

    tables = (("parameter", interface.controller_parameters(n_links)), ("input", interface.controller_inputs(n_links)),
              ("output", interface.controller_outputs(n_links)))
    text = Path(__file__).with_name("controller_documentation.html").read_text()
    return _fill(text, controller_name(n_links), n_links, tables, LOG_CATEGORIES)


def _fill(text: str, name: str, n_links: int, tables, categories: dict) -> str:
    """Fill a documentation template's common fields: the name, links, Python, variables and log categories."""
    rows = "\n".join(
        f"<tr><td><code>{v.name}</code></td><td>{kind}</td><td>{_start(v.start)}</td>"
        f"<td>{html.escape(v.unit or '')}</td><td>{_range(v)}</td><td>{html.escape(v.description)}</td></tr>"
        for kind, table in tables for v in table)
    listed = "\n".join(f"<li><code>{key}</code>: {html.escape(value)}</li>" for key, value in categories.items())
    python = runtime.describe()
    tail = Path(__file__).with_name("documentation_tail.html").read_text().rstrip("\n")  # the pages' shared end
    return (text.replace("{tail}", tail)
            .replace("{name}", name).replace("{n_links}", str(n_links))
            .replace("{python}", html.escape(python["python"]))
            .replace("{python_version}", python["python_version"])
            .replace("{variables}", rows).replace("{categories}", listed))


def _start(value) -> str:
    return "" if value is None else html.escape(value) if isinstance(value, str) else f"{value:g}"


def _range(var: interface.Variable) -> str:
    if var.min is None and var.max is None:
        return ""
    low, high = ("-inf" if var.min is None else repr(var.min)), ("inf" if var.max is None else repr(var.max))
    return html.escape(f"[{low}, {high}]")


def _glibc_flags() -> tuple[list[str], list[str]]:
    """The compile and link flags that keep the binaries loadable on glibc ``GLIBC_FLOOR`` and newer.

    With glibc (x86-64: ``glibc_compat.h`` binds the symbols that glibc 2.34 moved into libc.so.6 to their old
    versions; other architectures keep their build glibc's versions): force-include ``glibc_compat.h``, and make
    ``libdl.so.2`` and ``libpthread.so.0`` needed libraries, where a glibc before 2.34 has those old versions (on
    2.34 and newer they are stubs, and ``-ldl`` finds only an empty ``libdl.a``). Elsewhere: ``-ldl -lpthread``.
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return [], ["-ldl", "-lpthread"]
    return (["-include", str(NATIVE / "glibc_compat.h")],
            ["-Wl,--no-as-needed", "-l:libdl.so.2", "-l:libpthread.so.0"])


def _compile(source: Path, target: Path, *flags: str) -> None:
    """Compile the C file ``source`` into the shared library ``target``."""
    compiler = shlex.split(os.environ.get("CC") or "cc")
    compat, libraries = _glibc_flags()
    command = [*compiler, "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-I", str(FMI2_HEADERS), "-I", str(NATIVE),
               *compat, *flags, "-o", str(target), str(source), "-Wl,-z,nodelete", *libraries]
    try:
        run = subprocess.run(command, capture_output=True, text=True)
    except FileNotFoundError:
        raise RuntimeError(f"no C compiler: {compiler[0]!r} not found (install gcc, or set CC)") from None
    if run.returncode != 0:
        raise RuntimeError(f"compiling {source.name} failed:\n{shlex.join(command)}\n{run.stderr.strip()}")


def sources_digest(core: Path = CORE) -> str:
    """SHA-256 (hex) of the files an FMU is built from: the core package ``core`` and this adapter
    package, its C sources and pages included (names and contents, ``__pycache__`` left out).
    ``resources/swimmer_fmu.cfg`` records it as ``sources``, so that one can tell whether a built
    FMU is current (the test suite uses the FMUs in ``dist/`` only when they are)."""
    digest = hashlib.sha256()
    for label, folder in (("swimmer", Path(core)), ("swimmer_fmu", ADAPTER)):
        for path in sorted(folder.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc" and not _built(path):
                digest.update(f"{label}/{path.relative_to(folder).as_posix()}".encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _built(path: Path) -> bool:
    """Whether ``path`` is the compiled motion kernel (or one being written): its sources name it."""
    return path.name.startswith(("_kernel_", ".kernel-"))


def _vendor(folder: Path, licenses: Path) -> None:
    """Copy the pure-Python modules of ``bundle.VENDORED`` that the FMU carries into ``folder``, and their
    licences into ``licenses`` (``<module>.txt``)."""
    folder.mkdir(parents=True)
    licenses.mkdir(parents=True)
    for name in bundle.VENDORED:
        shutil.copy(importlib.util.find_spec(name).origin, folder / f"{name}.py")
        texts = [f for f in importlib.metadata.distribution(name).files if f.name.startswith(("LICENSE", "COPYING"))]
        if not texts:
            raise RuntimeError(f"the installed {name} carries no licence file, which the FMU must ship with it")
        shutil.copy(texts[0].locate(), licenses / f"{name}.txt")


def _python_env(resources: Path) -> dict:
    """A fresh process's environment with the staged packages first on ``sys.path``."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(resources), os.environ.get("PYTHONPATH", "")]))


def _stage(root: Path, name: str, script: str, page: str, core: Path) -> str:
    """Lay out the files of the FMU ``name`` under ``root``: the packages, its slave module ``script``,
    the binaries, the model description and the documentation ``page``; return the GUID."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".kernel-*", "_fluid_*", ".fluid-*", *bundle.NOT_BUNDLED)
    resources = root / "resources"
    shutil.copytree(core, resources / "swimmer", ignore=ignore)
    kernel_build.build(resources / "swimmer" / "motion")  # (a copy of the core may have changed kernel.c)
    shutil.copytree(ADAPTER, resources / "swimmer_fmu", ignore=ignore)
    _vendor(resources / bundle.VENDOR, root / "documentation" / "licenses")
    (resources / f"{name}.py").write_text(script)
    binaries = root / "binaries" / PLATFORM
    binaries.mkdir(parents=True)
    _compile(NATIVE / "loader.c", binaries / f"{name}.so")
    _compile(NATIVE / "bridge.c", binaries / "swimmer_fmu_bridge.so", "-fvisibility=hidden",
             "-I", sysconfig.get_paths()["include"])
    run = subprocess.run([sys.executable, "-c", DESCRIBE, str(resources), name, str(root / "modelDescription.xml")],
                         env=_python_env(resources), cwd=root, capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"the model description of {name} could not be written:\n{run.stderr.strip()}")
    guid = run.stdout.strip()
    python = runtime.describe()
    (resources / "swimmer_fmu.cfg").write_text(
        "# written by swimmer_fmu.build: the model, and the Python this FMU was built with, which a non-Python\n"
        "# host runs unless SWIMMER_FMU_PYTHON names another (see documentation/index.html)\n"
        f"model={name}\nguid={guid}\nsources={sources_digest(core)}\n"
        + "".join(f"{key}={value}\n" for key, value in python.items()))
    docs = root / "documentation"
    docs.mkdir(exist_ok=True)  # (its licenses/ is there already)
    (docs / "index.html").write_text(page)
    shutil.copy(ADAPTER.parent.parent / "LICENSE", docs / "LICENSE.txt")
    return guid


def _zip(root: Path, target: Path) -> None:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(root / "modelDescription.xml", "modelDescription.xml")
        for path in sorted(root.rglob("*")):
            if path.is_file() and path.name != "modelDescription.xml":
                z.write(path, path.relative_to(root).as_posix())


def _reference_result(fmu: Path, n_links: int, docs: Path, cwd: Path) -> None:
    """Run ``fmu`` with fmpy over its default experiment into ``docs/reference_result.csv``, and
    draw its angles and energy exchange (``reference_angles.png``, ``reference_energy.png``)."""
    from . import reference_figures

    csv = docs / "reference_result.csv"
    run = subprocess.run([sys.executable, "-c", REFERENCE, str(fmu), str(csv), str(REFERENCE_INTERVAL)], cwd=cwd,
                         capture_output=True, text=True)
    if run.returncode != 0 or not csv.is_file():
        raise RuntimeError(f"the reference run of {fmu.name} failed (exit code {run.returncode}):\n"
                           f"{run.stderr.strip()}")
    reference_figures.draw(csv, n_links, docs, f"{model_name(n_links)}: reference result of the default experiment")


def build_fmu(n_links: int, dest: str | Path = "dist", core: str | Path | None = None,
              reference: bool = True) -> Path:
    """Build ``dest/Swimmer<n_links>.fmu`` and return its path.

    Parameters
    ----------
    n_links : int
        Links in the chain, 1 to ``MAX_LINKS``.
    dest : path
        Output folder (created if missing).
    core : path, optional
        The physics core package folder to bundle (default: this installation's ``swimmer``).
    reference : bool
        Run the default experiment for the reference result in ``documentation/`` (the build fails
        if it fails). ``False`` only for FMUs not meant to run it: the harness's broken variants.
    """
    n_links = check_n_links(n_links)
    core = CORE if core is None else Path(core)
    if not (core / "__init__.py").is_file():
        raise ValueError(f"core must be a folder holding the swimmer package, got {core}")
    dest = Path(dest).resolve()
    dest.mkdir(parents=True, exist_ok=True)
    name = model_name(n_links)
    target = dest / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="swimmer_fmu_build_") as tmp:
        root = Path(tmp) / "fmu"
        _stage(root, name, SCRIPT.format(name=name, n=n_links), documentation(n_links), core)
        if reference:
            draft = Path(tmp) / f"{name}.fmu"
            _zip(root, draft)
            _reference_result(draft, n_links, root / "documentation", Path(tmp))
        part = dest / f".{name}.fmu.part"
        _zip(root, part)
        os.replace(part, target)
    return target


def build_controller(n_links: int, dest: str | Path = "dist") -> Path:
    """Build ``dest/Controller<n_links>.fmu``, the hinge controller of an ``n_links`` chain, and return its path."""
    name = controller_name(n_links)
    dest = Path(dest).resolve()
    dest.mkdir(parents=True, exist_ok=True)
    target = dest / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="swimmer_fmu_build_") as tmp:
        root = Path(tmp) / "fmu"
        _stage(root, name, CONTROLLER_SCRIPT.format(name=name, n=n_links), controller_documentation(n_links), CORE)
        part = dest / f".{name}.fmu.part"
        _zip(root, part)
        os.replace(part, target)
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swimmer_fmu.build", description=__doc__.split("\n\n")[0])
    parser.add_argument("--links", type=int, nargs="+", default=[1, 2, 3],
                        help=f"link counts to build, each in 1..{MAX_LINKS} (default: 1 2 3)")
    parser.add_argument("--controllers", type=int, nargs="*", default=[],
                        help=f"also build the hinge controllers ControllerN for these link counts (2..{MAX_LINKS})")
    parser.add_argument("--systems", type=int, nargs="*", default=[],
                        help="also write ActiveSwimmerN.ssp (SwimmerN with ControllerN) for these link counts; "
                             "both FMUs are built too")
    parser.add_argument("--dest", default="dist", help="output folder (default: dist)")
    parser.add_argument("--core", default=None, help="build from this copy of the swimmer package instead")
    args = parser.parse_args(argv)
    try:
        swimmers = {n: build_fmu(n, args.dest, args.core) for n in dict.fromkeys(args.links + args.systems)}
        controllers = {n: build_controller(n, args.dest) for n in dict.fromkeys(args.controllers + args.systems)}
        for path in [*swimmers.values(), *controllers.values()]:
            print(path)
        for n in args.systems:
            print(ssp.write_ssp(Path(args.dest).resolve() / f"ActiveSwimmer{n}.ssp", swimmers[n], controllers[n],
                                   n))
    except (ValueError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
