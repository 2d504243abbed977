#!/usr/bin/env bash
# Set up everything on a fresh machine: a virtual environment in .venv with the project and its
# test tools installed, then the FMUs dist/Swimmer1.fmu, dist/Swimmer2.fmu and dist/Swimmer3.fmu
# (FMI 2.0 co-simulation, pythonfmu), the hinge controller dist/Controller2.fmu and the coupled system
# dist/ActiveSwimmer2.ssp (SSP 1.0). Safe to run again.
#
# Needs:
# - python3 >= 3.11 on PATH (or PYTHON=/path/to/python), with its C headers (Python.h; the package
#   python3-dev or python3.11-dev where the distribution splits them off);
# - a C compiler that takes gcc's options: $CC, default cc (gcc or clang). It compiles the motion
#   kernel (swimmer/motion/kernel.c, with its DOP853 tables written from scipy's by
#   swimmer/motion/kernel_build.py), and swimmer_fmu/build.py compiles each FMU's binaries with it, native/loader.c and native/bridge.c (against Python.h),
#   as shared libraries (-shared -fPIC -O2 -Wall -Wextra; on glibc, native/glibc_compat.h
#   force-included so that they load on glibc 2.17 and newer);
# - pip's access to the packages of pyproject.toml (an index, or PIP_FIND_LINKS / PIP_INDEX_URL).
#   pip itself is the one the virtual environment comes with: it is not upgraded.
#
# An FMU for any other number of links N (1..12):
#     .venv/bin/python -m swimmer_fmu.build --links N --dest dist
set -euo pipefail
cd "$(dirname "$0")"
PYTHON=${PYTHON:-python3}
"$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "python >= 3.11 is needed, found " + sys.version)'
compiler=${CC:-cc}
read -r -a compiler_words <<< "$compiler"
if ! command -v "${compiler_words[0]:-cc}" > /dev/null; then
    echo "build.sh: no C compiler: '${compiler_words[0]:-cc}' not found; install gcc (or clang), or set CC" >&2
    exit 1
fi
"$PYTHON" -c 'import os, sys, sysconfig
header = os.path.join(sysconfig.get_paths()["include"], "Python.h")
sys.exit(0 if os.path.isfile(header) else "build.sh: " + header + " not found: the FMU bridge is compiled against "
         "the Python C API; install the Python development headers (python3-dev), or set PYTHON")'
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install --quiet -e ".[test]"
echo "build.sh: environment ready in .venv ($(.venv/bin/python --version))"
.venv/bin/python -m swimmer.motion.kernel_build
.venv/bin/python -m swimmer_fmu.build --links 1 2 3 --systems 2 --dest dist
