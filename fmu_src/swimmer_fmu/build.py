"""Build ``SwimmerN.fmu`` (FMI 2.0 co-simulation) for any number of links with pythonfmu.

    python -m swimmer_fmu.build --links 1 2 3 --dest dist

For each ``N`` this stages a two-line slave script ``SwimmerN.py`` (a subclass of
``swimmer_fmu.slave.SwimmerSlave`` with ``N_LINKS = N``), copies the packages ``swimmer`` (the
physics core) and ``swimmer_fmu`` (the adapter) beside it, writes ``documentation/index.html``,
and runs pythonfmu's builder in a fresh process whose ``sys.path`` starts with the staged
packages: the builder imports the slave to write the model description, and must import the
copies that go into the FMU. ``core=`` builds from another copy of the core (the validation
harness's deliberately broken variants use it).
"""

from __future__ import annotations

import argparse
import html
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from swimmer.params import MAX_LINKS, check_n_links

from . import interface

ADAPTER = Path(__file__).resolve().parent
CORE = ADAPTER.parent / "swimmer"

SCRIPT = '''"""{name}: the swimmer with {n} link(s), an FMI 2.0 co-simulation slave (made by swimmer_fmu.build)."""
from swimmer_fmu.slave import SwimmerSlave

# pythonfmu 0.7.0's wrapper drops one reference to this module's namespace at every instantiation
_SPARE_REFS = [globals()] * 100_000


class {name}(SwimmerSlave):
    N_LINKS = {n}
'''


def model_name(n_links: int) -> str:
    """The FMU's model name and identifier: ``Swimmer<N>``."""
    return f"Swimmer{check_n_links(n_links)}"


def documentation(n_links: int) -> str:
    """``documentation/index.html``: what the FMU computes, its variables, and what it needs to run."""
    rows = "\n".join(
        f"<tr><td><code>{v.name}</code></td><td>{kind}</td><td>{_start(v.start)}</td>"
        f"<td>{html.escape(v.description)}</td></tr>"
        for kind, table in (("parameter", interface.parameters(n_links)), ("output", interface.outputs(n_links)))
        for v in table)
    categories = "\n".join(f"<li><code>{name}</code>: {html.escape(text)}</li>"
                           for name, text in interface.LOG_CATEGORIES.items())
    return (Path(__file__).with_name("documentation.html").read_text()
            .replace("{name}", model_name(n_links)).replace("{n_links}", str(n_links))
            .replace("{variables}", rows).replace("{categories}", categories))


def _start(value) -> str:
    return "" if value is None else html.escape(value) if isinstance(value, str) else f"{value:g}"


def _stage(folder: Path, n_links: int, core: Path) -> tuple[Path, list[Path], Path]:
    name = model_name(n_links)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    packages = folder / "packages"
    shutil.copytree(core, packages / "swimmer", ignore=ignore)
    shutil.copytree(ADAPTER, packages / "swimmer_fmu", ignore=ignore)
    script = folder / "script" / f"{name}.py"
    script.parent.mkdir()
    script.write_text(SCRIPT.format(name=name, n=n_links))
    docs = folder / "documentation"
    docs.mkdir()
    (docs / "index.html").write_text(documentation(n_links))
    return script, [packages / "swimmer", packages / "swimmer_fmu"], docs


def build_fmu(n_links: int, dest: str | Path = "dist", core: str | Path | None = None) -> Path:
    """Build ``dest/Swimmer<n_links>.fmu`` and return its path.

    Parameters
    ----------
    n_links : int
        Links in the chain, 1 to ``MAX_LINKS``.
    dest : path
        Output folder (created if missing).
    core : path, optional
        The physics core package folder to bundle (default: this installation's ``swimmer``).
    """
    n_links = check_n_links(n_links)
    core = CORE if core is None else Path(core)
    if not (core / "__init__.py").is_file():
        raise ValueError(f"core must be a folder holding the swimmer package, got {core}")
    dest = Path(dest).resolve()
    dest.mkdir(parents=True, exist_ok=True)
    target = dest / f"{model_name(n_links)}.fmu"
    with tempfile.TemporaryDirectory(prefix="swimmer_fmu_build_") as tmp:
        script, projects, docs = _stage(Path(tmp), n_links, core)
        code = ("import sys; from pythonfmu.builder import FmuBuilder; "
                "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], project_files=sys.argv[4:], "
                "documentation_folder=sys.argv[3], canGetAndSetFMUstate=True, canSerializeFMUstate=True)")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(projects[0].parent), os.environ.get("PYTHONPATH", "")]))
        run = subprocess.run([sys.executable, "-c", code, str(script), str(target), str(docs), *map(str, projects)],
                             env=env, cwd=tmp, capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError(f"pythonfmu could not build {target.name}:\n{run.stderr.strip()}")
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swimmer_fmu.build", description=__doc__.split("\n\n")[0])
    parser.add_argument("--links", type=int, nargs="+", default=[1, 2, 3],
                        help=f"link counts to build, each in 1..{MAX_LINKS} (default: 1 2 3)")
    parser.add_argument("--dest", default="dist", help="output folder (default: dist)")
    parser.add_argument("--core", default=None, help="build from this copy of the swimmer package instead")
    args = parser.parse_args(argv)
    try:
        for n in args.links:
            print(build_fmu(n, args.dest, args.core))
    except (ValueError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
