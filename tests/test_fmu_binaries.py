"""The FMU's own binaries load on glibc ``build.GLIBC_FLOOR`` and newer (issue 21): no symbol of ``<Model>.so``
or ``swimmer_fmu_bridge.so`` needs a newer GLIBC_ version, read with objdump (binutils)."""

import platform
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from swimmer_fmu.build import GLIBC_FLOOR, PLATFORM

ROOT = Path(__file__).resolve().parent.parent
GLIBC_LINUX = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"
X86_64 = platform.machine() == "x86_64"

pytestmark = pytest.mark.skipif(not GLIBC_LINUX, reason="the binaries are built against glibc on Linux only")


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in text.split("."))


def _objdump(*args: str) -> str:
    objdump = shutil.which("objdump")
    if objdump is None:
        pytest.skip("objdump is not installed (it is in binutils): the binaries' symbol versions cannot be read")
    return subprocess.run([objdump, *args], capture_output=True, text=True, check=True).stdout


def glibc_needs(library: Path) -> dict[str, str]:
    """``{symbol: "x.y"}``: the newest GLIBC_ version each undefined symbol of ``library`` needs (a symbol
    referenced from several objects can be bound at two versions: the pinned one and the default)."""
    needs = {}
    for line in _objdump("-T", str(library)).splitlines():
        match = re.search(r"\*UND\*.*\(?GLIBC_([0-9.]+)\)?\s+(\S+)$", line)
        if match:
            version, symbol = match.groups()
            if symbol not in needs or _version(version) > _version(needs[symbol]):
                needs[symbol] = version
    return needs


def _unpacked(fmus, folder: Path, wanted) -> list[Path]:
    """The members of the session's Swimmer1/2/3.fmu whose names ``wanted(name)`` accepts, unpacked under ``folder``."""
    found = []
    for n, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as z:
            found += [Path(z.extract(name, folder / str(n))) for name in z.namelist() if wanted(name)]
    return found


@pytest.fixture(scope="module")
def binaries(fmus, tmp_path_factory) -> list[Path]:
    """Every shared library in ``binaries/linux64`` of the session's Swimmer1/2/3.fmu, unpacked."""
    found = _unpacked(fmus, tmp_path_factory.mktemp("binaries"),
                      lambda name: name.startswith(f"binaries/{PLATFORM}/") and name.endswith(".so"))
    assert sorted(p.name for p in found) == sorted(["Swimmer1.so", "Swimmer2.so", "Swimmer3.so"]
                                                   + 3 * ["swimmer_fmu_bridge.so"])
    return found


@pytest.fixture(scope="module")
def kernels(fmus, tmp_path_factory) -> list[Path]:
    """The motion kernel (``resources/swimmer/motion/_kernel_*.so``) of the session's Swimmer1/2/3.fmu, unpacked."""
    found = _unpacked(fmus, tmp_path_factory.mktemp("kernels"),
                      lambda name: name.startswith("resources/swimmer/motion/_kernel_") and name.endswith(".so"))
    assert len(found) == 3
    return found


def test_no_symbol_needs_a_glibc_above_the_floor(binaries, kernels):
    """The loader, the bridge and the motion kernel the FMU carries (``pow`` and ``log`` pinned in each C source
    of the kernel's library that calls them)."""
    floor = _version(GLIBC_FLOOR)
    for library in binaries + kernels:
        needs = glibc_needs(library)
        assert needs, f"{library.name}: objdump shows no GLIBC_ symbol at all"
        above = {symbol: version for symbol, version in needs.items() if _version(version) > floor}
        assert not above, (f"{library.name} needs glibc newer than GLIBC_FLOOR = {GLIBC_FLOOR}: {above} "
                           "(pin the symbol in native/glibc_compat.h, or raise the floor and its documentation)")


@pytest.mark.skipif(not X86_64, reason="glibc_compat.h pins x86-64's symbol versions only")
def test_the_dl_functions_are_the_old_versions_and_libdl_is_needed(binaries):
    """glibc 2.34 moved dlopen & co. into libc.so.6 as GLIBC_2.34; the loader binds the GLIBC_2.2.5 ones, which
    a glibc before 2.34 has in libdl.so.2: so that library must be a needed one (libpthread.so.0 likewise)."""
    loader = next(p for p in binaries if p.name == "Swimmer2.so")
    needs = glibc_needs(loader)
    for symbol in ("dlopen", "dlsym", "dlerror", "dladdr", "pthread_mutex_lock", "pthread_mutex_unlock"):
        assert needs.get(symbol) == "2.2.5", (symbol, needs.get(symbol))
    for library in binaries:
        needed = re.findall(r"^\s*NEEDED\s+(\S+)", _objdump("-p", str(library)), flags=re.M)
        assert {"libdl.so.2", "libpthread.so.0", "libc.so.6"} <= set(needed), (library.name, needed)


def test_the_floor_is_the_documented_one():
    for doc in ("README.md", "docs/fmi_notes.md"):
        assert f"glibc {GLIBC_FLOOR}" in (ROOT / doc).read_text(), f"{doc} does not state the floor glibc {GLIBC_FLOOR}"
