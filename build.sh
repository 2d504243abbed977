#!/usr/bin/env bash
# Set up everything on a fresh machine: a virtual environment in .venv with the project and its
# test tools installed. Needs python3 >= 3.11 on PATH. Safe to run again (it reuses .venv).
# The FMUs (dist/Swimmer{1,2,3}.fmu) are built here once their slaves exist (issue 4).
set -euo pipefail
cd "$(dirname "$0")"
PYTHON=${PYTHON:-python3}
"$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "python >= 3.11 is needed, found " + sys.version)'
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[test]"
echo "build.sh: environment ready in .venv ($(.venv/bin/python --version))"
