"""``ActiveSwimmer<N>.ssp``: the swimmer and its hinge controller as one system (SSP 1.0).

The archive holds ``SystemStructure.ssd`` and the two FMUs under ``resources/``. The description
names the components ``swimmer`` and ``controller``, connects the swimmer's ``theta_i``,
``dtheta_i``, ``beta`` and ``Omega`` to the controller's inputs of the same names and the
controller's ``tau_i`` to the swimmer's inputs, binds each component's parameters (inline
``ParameterValues``, names relative to the component) and gives the default experiment: start and
stop time, and the communication step as libcosim's fixed-step annotation
(``com.opensimulationplatform``). Any SSP 1.0 tool reads it; ``harness cosim`` runs it with fmpy
or libcosim (``docs/model.md``, section 15).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import interface

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
OSP_ANNOTATION = "com.opensimulationplatform"

#: the default system: an open-loop unstable swimmer (b = 0.2, k = 0.2; ``swimmer stability``) held by
#: proportional feedback inside the window the linear theory gives (``docs/active.md``)
SWIMMER_PARAMETERS = {"b": 0.2, "k1": 0.2, "theta1_start": 0.005}
CONTROLLER_PARAMETERS = {"Kp": 0.1, "Kd": 0.0}
START_TIME, STOP_TIME, STEP_SIZE = 0.0, 100.0, 0.0125

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _tag(name: str) -> str:
    prefix, local = name.split(":")
    return f"{{{NS[prefix]}}}{local}"


def connections(n_links: int) -> list[tuple[str, str, str, str]]:
    """``(start element, start connector, end element, end connector)`` of the coupled system."""
    measured = [v.name for v in interface.controller_inputs(n_links)]
    return ([("swimmer", name, "controller", name) for name in measured]
            + [("controller", v.name, "swimmer", v.name) for v in interface.controller_outputs(n_links)])


def description(n_links: int, swimmer: dict, controller: dict, stop_time: float = STOP_TIME,
                step_size: float = STEP_SIZE) -> ET.ElementTree:
    """The ``SystemStructure.ssd`` of the system, with parameter values ``swimmer`` and
    ``controller`` (name -> value, each a parameter of that FMU)."""
    name = f"ActiveSwimmer{n_links}"
    root = ET.Element(_tag("ssd:SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _tag("ssd:System"), {
        "name": name, "description": f"Swimmer{n_links} with the hinge feedback of Controller{n_links}"})
    elements = ET.SubElement(system, _tag("ssd:Elements"))
    ends = connections(n_links)
    for component, model, values in (("swimmer", f"Swimmer{n_links}", swimmer),
                                     ("controller", f"Controller{n_links}", controller)):
        element = ET.SubElement(elements, _tag("ssd:Component"), {
            "name": component, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{model}.fmu"})
        connectors = ET.SubElement(element, _tag("ssd:Connectors"))
        for start, start_name, end, end_name in ends:
            if component in (start, end):
                kind, var = ("output", start_name) if component == start else ("input", end_name)
                ET.SubElement(ET.SubElement(connectors, _tag("ssd:Connector"), {"name": var, "kind": kind}),
                              _tag("ssc:Real"))
        bindings = ET.SubElement(element, _tag("ssd:ParameterBindings"))
        values_element = ET.SubElement(ET.SubElement(bindings, _tag("ssd:ParameterBinding")),
                                       _tag("ssd:ParameterValues"))
        parameter_set = ET.SubElement(values_element, _tag("ssv:ParameterSet"), {"version": "1.0", "name": component})
        parameters = ET.SubElement(parameter_set, _tag("ssv:Parameters"))
        for key, value in values.items():
            ET.SubElement(ET.SubElement(parameters, _tag("ssv:Parameter"), {"name": key}), _tag("ssv:Real"),
                          {"value": repr(float(value))})
    links = ET.SubElement(system, _tag("ssd:Connections"))
    for start, start_name, end, end_name in ends:
        ET.SubElement(links, _tag("ssd:Connection"), {"startElement": start, "startConnector": start_name,
                                                      "endElement": end, "endConnector": end_name})
    experiment = ET.SubElement(root, _tag("ssd:DefaultExperiment"), {"startTime": repr(START_TIME),
                                                                     "stopTime": repr(float(stop_time))})
    annotation = ET.SubElement(ET.SubElement(experiment, _tag("ssd:Annotations")), _tag("ssc:Annotation"),
                               {"type": OSP_ANNOTATION})
    ET.SubElement(ET.SubElement(annotation, _tag("osp:Algorithm")), _tag("osp:FixedStepAlgorithm"),
                  {"baseStepSize": repr(float(step_size))})
    tree = ET.ElementTree(root)
    ET.indent(tree)
    return tree


def write_ssp(target: str | Path, swimmer_fmu: str | Path, controller_fmu: str | Path, n_links: int = 2,
              swimmer: dict | None = None, controller: dict | None = None, **experiment) -> Path:
    """Write the system's archive to ``target`` (through a temporary name: never half a file) and
    return its path. ``swimmer``/``controller``: parameter values (default ``SWIMMER_PARAMETERS``,
    ``CONTROLLER_PARAMETERS``); ``experiment``: ``stop_time``, ``step_size``."""
    target = Path(target)
    tree = description(n_links, SWIMMER_PARAMETERS if swimmer is None else swimmer,
                       CONTROLLER_PARAMETERS if controller is None else controller, **experiment)
    part = target.with_name(f".{target.name}.part")
    with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ET.tostring(tree.getroot(), encoding="UTF-8", xml_declaration=True))
        z.write(swimmer_fmu, f"resources/Swimmer{n_links}.fmu")
        z.write(controller_fmu, f"resources/Controller{n_links}.fmu")
    os.replace(part, target)
    return target
