"""What the harness needs of an FMU: the swimmer interface's variable names, read through fmpy.

Any FMU with these names can be validated, ours or someone else's. The number of links is read
off the hinge outputs ``theta1 .. thetan``.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description

PARAMETERS = ("b", "rtol", "x_start", "y_start", "beta_start", "u_start", "v_start", "Omega_start")
OUTPUTS = ("x", "y", "beta", "u", "v", "Omega", "E", "T_body", "T_fluid", "px", "py", "h")
WITH_HINGES = ("l", "V")  #: what a chain has and one rigid link does not


class InterfaceError(ValueError):
    """The file is not a co-simulation FMU with the swimmer interface; the message says why."""


@dataclass(frozen=True)
class SwimmerFMU:
    """An FMU file and what its model description says: links, and the start value of ``l`` (1.1
    for one link, which has no hinge)."""

    path: Path
    model_name: str
    n_links: int
    l: float

    @property
    def n(self) -> int:
        """Hinges."""
        return self.n_links - 1

    @property
    def state_names(self) -> list[str]:
        """The reduced state ``eta`` in the core's order, then the pose."""
        n = self.n
        return (["u", "v", "Omega"] + [f"theta{i}" for i in range(1, n + 1)]
                + [f"dtheta{i}" for i in range(1, n + 1)] + ["x", "y", "beta"])


def inspect_fmu(path: str | Path) -> SwimmerFMU:
    """Read ``path``'s model description and check it has the swimmer interface.

    Raises
    ------
    InterfaceError
        Not a file, not a zip archive, no model description, not co-simulation, or variables
        missing (all of them are named).
    """
    path = Path(path).resolve()  # the scenarios run in other working directories
    if not path.is_file():
        raise InterfaceError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise InterfaceError(f"{path}: not an FMU (an FMU is a zip archive; this file is not one)")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as err:  # fmpy raises plain exceptions of several kinds for bad archives
        raise InterfaceError(f"{path}: not an FMU: cannot read its modelDescription.xml ({err})") from None
    if md.coSimulation is None:
        raise InterfaceError(f"{path}: not a co-simulation FMU (the harness drives co-simulation FMUs)")
    variables = {v.name: v for v in md.modelVariables}
    n = 0
    while f"theta{n + 1}" in variables:
        n += 1
    wanted = list(PARAMETERS) + list(OUTPUTS) + (list(WITH_HINGES) if n else [])
    wanted += [f"{p}{i}" for i in range(1, n + 1) for p in ("k", "theta", "dtheta")]
    wanted += [f"{p}{i}_start" for i in range(1, n + 1) for p in ("theta", "dtheta")]
    missing = [name for name in wanted if name not in variables]
    if missing:
        raise InterfaceError(f"{path}: the FMU lacks variables of the swimmer interface: {', '.join(missing)}")
    start = variables["l"].start if n else None  # (one link: l plays no part)
    return SwimmerFMU(path, md.modelName, n + 1, float(start) if start is not None else 1.1)
