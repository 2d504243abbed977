#!/usr/bin/env bash
# Set up everything on a fresh machine: a virtual environment in .venv with the project and its
# test tools installed, then the FMUs dist/Swimmer1.fmu, dist/Swimmer2.fmu and dist/Swimmer3.fmu
# (FMI 2.0 co-simulation, pythonfmu), the hinge controller dist/Controller2.fmu and the coupled system
# dist/ActiveSwimmer2.ssp (SSP 1.0). Needs python3 >= 3.11 on PATH. Safe to run again.
#
# An FMU for any other number of links N (1..12):
#     .venv/bin/python -m swimmer_fmu.build --links N --dest dist
set -euo pipefail
cd "$(dirname "$0")"
PYTHON=${PYTHON:-python3}
"$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "python >= 3.11 is needed, found " + sys.version)'
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[test]"
echo "build.sh: environment ready in .venv ($(.venv/bin/python --version))"
.venv/bin/python -m swimmer_fmu.build --links 1 2 3 --systems 2 --dest dist
