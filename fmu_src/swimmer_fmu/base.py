"""What every slave of this package shares: refusals of wrong calls, the FMU state's serialisation,
the model description's units and ranges, and the check that the packages loaded are the FMU's own.

A subclass sets ``_interface`` (its ``interface.Variable`` list) before ``to_xml`` runs, registers
its variables, and implements the FMI calls of its own. Errors raise ``SwimmerFMUError``
(``errors``), which ``native/bridge.c`` turns into an FMI status and a log message.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Slave, Real, String

import swimmer
from swimmer.cache import tree_digest

from . import interface
from .errors import SwimmerFMUError

# the code this process runs, fingerprinted when it was imported (its folder may since have been
# deleted: fmpy extracts an FMU to a temporary folder and removes it after each simulate_fmu)
_LOADED = {package.__name__: (Path(package.__file__).parent, tree_digest(Path(package.__file__).parent))
           for package in (swimmer, sys.modules[__package__])}



class CheckedSlave(Fmi2Slave):
    """A pythonfmu slave whose calls check value references, kinds and causality (refused, with a
    message, rather than raising ``KeyError``), and whose state serialises as JSON."""

    _interface: list = []  #: the ``interface.Variable`` of every registered variable

    def get_real(self, vrs: list[int]) -> list[float]:
        return [float(self._variable(vr, Real).getter()) for vr in vrs]

    def get_string(self, vrs: list[int]) -> list[str]:
        return [str(self._variable(vr, String).getter()) for vr in vrs]

    def get_integer(self, vrs: list[int]) -> list[int]:
        return [self._variable(vr, None) for vr in vrs]  # there are none: refused

    get_boolean = get_integer

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        for vr, value in zip(vrs, values, strict=True):
            self._settable(vr, Real).setter(value)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        for vr, value in zip(vrs, values, strict=True):
            self._settable(vr, String).setter(value)

    def set_integer(self, vrs: list[int], values: list) -> None:
        for vr in vrs:
            self._variable(vr, None)  # there are none: refused

    set_boolean = set_integer

    def _variable(self, vr: int, kind: type | None):
        """The variable with value reference ``vr``, which must be of ``kind`` (refused otherwise)."""
        var = self.vars.get(vr)
        if var is None:
            self._fail("swimmer.usage", f"value reference {vr} is not a variable of {type(self).__name__} "
                       f"(its value references are 0 to {len(self.vars) - 1})", refused=True)
        if kind is None or not isinstance(var, kind):
            self._fail("swimmer.usage", f"value reference {vr} is {var.name}, a {type(var).__name__} variable, not "
                       f"{'an Integer or Boolean' if kind is None else 'a ' + kind.__name__}", refused=True)
        return var

    def _settable(self, vr: int, kind: type):
        var = self._variable(vr, kind)
        if var.causality not in (Fmi2Causality.parameter, Fmi2Causality.input):
            self._fail("swimmer.usage", f"{var.name} is an output: it cannot be set", refused=True)
        return var

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        return json.dumps(state, allow_nan=False).encode()  # floats as repr: exact on the way back

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> dict:
        try:
            return json.loads(data.decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise SwimmerFMUError("swimmer.usage", f"the serialized FMU state is corrupt or truncated "
                                  f"({len(data)} bytes): {err}", refused=True) from None

    def to_xml(self, model_options=None):
        """pythonfmu's model description with what it leaves out: ``UnitDefinitions``, a ``unit``
        on every real variable, ``min``/``max`` on parameters (what ``swimmer.params`` enforces),
        and ``ModelStructure/InitialUnknowns`` (every output is calculated from the parameters)."""
        root = super().to_xml(model_options or {})
        units = root.makeelement("UnitDefinitions", {})
        for name, rad in interface.UNITS.items():
            unit = units.makeelement("Unit", {"name": name})
            unit.append(unit.makeelement("BaseUnit", {"rad": str(rad)} if rad else {}))
            units.append(unit)
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        declared = {v.name: v for v in self._interface}
        for element in root.find("ModelVariables"):
            var, real = declared[element.get("name")], element.find("Real")
            if real is not None:
                real.set("unit", var.unit)
                for bound in ("min", "max"):
                    if getattr(var, bound) is not None:
                        real.set(bound, repr(getattr(var, bound)))
        structure = root.find("ModelStructure")
        unknowns = structure.makeelement("InitialUnknowns", {})
        for index, var in enumerate(self.vars.values(), start=1):
            if var.causality == Fmi2Causality.output:
                unknowns.append(unknowns.makeelement("Unknown", {"index": str(index)}))
        structure.append(unknowns)
        return root

    @staticmethod
    def _fail(category: str, message: str, refused: bool = False):
        """Raise ``SwimmerFMUError``: the bridge logs ``message`` in ``category`` and prints it (module notes)."""
        raise SwimmerFMUError(category, message, refused)

    def _check_bundle(self) -> None:
        """Refuse to run with another FMU's copy of the packages.

        Inside one Python host all FMUs share ``sys.modules``: the first FMU to load ``swimmer`` and
        ``swimmer_fmu`` decides the code for all. Equal code is harmless; different code (another
        version, a deliberately broken variant) would run silently under this FMU's name.
        """
        problem = self._foreign_code() if self.resources else None
        if problem is not None:
            self._fail("swimmer.python", problem)

    def _foreign_code(self) -> str | None:
        """What in this process is not this FMU's code (``None`` if all is)."""
        for name, module in list(sys.modules.items()):  # every submodule from the same copy
            top, file = name.partition(".")[0], getattr(module, "__file__", None)
            if top in _LOADED and file and not Path(file).resolve().is_relative_to(_LOADED[top][0].resolve()):
                return (f"module {name} was loaded from {file}, outside this FMU's copy of {top} "
                        f"({_LOADED[top][0]}): the FMU is incomplete, or another installation filled a gap")
        for name, (loaded, digest) in _LOADED.items():
            bundled = Path(self.resources) / name
            if bundled.is_dir() and loaded != bundled and digest != tree_digest(bundled):
                return (f"this process already runs a different version of package {name!r} "
                        f"(from {loaded}), and Python cannot load this FMU's own copy ({bundled}) beside it; "
                        "run each FMU in its own process")
        return None
