"""`cosim export-ssp OUT.ssp`: the FMU system as an SSP 1.0 file (System Structure and Parameterization).

The archive holds SystemStructure.ssd (three DCMotor components and the TurtlePlant component, their
connectors and connections), resources/DCMotor.fmu and resources/TurtlePlant.fmu (one FMU file for the
three motors), and resources/parameters.ssv (the scenario's parameters of every component: the FMUs'
start values with the scenario's overrides, named "instance.parameter"). The connections are the
master's own table, `cosim.system.fmu_blocks.CONNECTIONS` (the same list its Gauss-Seidel exchange is derived
from); the motor voltages, which the master's controller computes, are the system's inputs
`U_cmd[1..3]`, and the plant's pose x, y, phi its outputs. Any SSP importer (e.g. fmpy.ssp) can
simulate the open-loop system with it.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from cosim.errors import CosimError
from cosim.run.output import replacing

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SYSTEM_INPUTS = [(f"U_cmd[{i}]", f"motor{i}", "U_cmd") for i in (1, 2, 3)]
SYSTEM_OUTPUTS = [(name, "plant", name) for name in ("x", "y", "phi")]


def _model(instance: str) -> str:
    return "TurtlePlant" if instance == "plant" else "DCMotor"


def _connectors(instance: str, connections) -> list[tuple[str, str]]:
    """(name, kind) of every connector of a component: those the connections and the system's
    inputs and outputs use, in a stable order."""
    found: dict[str, str] = {}
    for (src, out), (dst, inp) in connections:
        if dst == instance:
            found.setdefault(inp, "input")
        if src == instance:
            found.setdefault(out, "output")
    for _, inst, name in SYSTEM_INPUTS:
        if inst == instance:
            found.setdefault(name, "input")
    for _, inst, name in SYSTEM_OUTPUTS:
        if inst == instance:
            found.setdefault(name, "output")
    return sorted(found.items(), key=lambda kv: (kv[1] != "input", kv[0]))


def system_structure(name: str, description: str, instances, connections, stop_time: float) -> str:
    """SystemStructure.ssd (SSP 1.0) of the components and connections."""
    q = quoteattr
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription xmlns:ssc="{SSC}" xmlns:ssd="{SSD}" xmlns:ssv="{SSV}" '
             f'version="1.0" name={q(name)} generationTool="turtle-cosim">',
             f'  <ssd:System name="turtle" description={q(description)}>',
             '    <ssd:Connectors>']
    for cname, _, _ in SYSTEM_INPUTS:
        lines.append(f'      <ssd:Connector name={q(cname)} kind="input"><ssc:Real/></ssd:Connector>')
    for cname, _, _ in SYSTEM_OUTPUTS:
        lines.append(f'      <ssd:Connector name={q(cname)} kind="output"><ssc:Real/></ssd:Connector>')
    lines += ['    </ssd:Connectors>',
              '    <ssd:ParameterBindings>',
              '      <ssd:ParameterBinding source="resources/parameters.ssv"/>',
              '    </ssd:ParameterBindings>',
              '    <ssd:Elements>']
    for inst in instances:
        lines.append(f'      <ssd:Component name={q(inst)} type="{FMU_TYPE}" '
                     f'source="resources/{_model(inst)}.fmu">')
        lines.append('        <ssd:Connectors>')
        for cname, kind in _connectors(inst, connections):
            lines.append(f'          <ssd:Connector name={q(cname)} kind="{kind}"><ssc:Real/></ssd:Connector>')
        lines += ['        </ssd:Connectors>', '      </ssd:Component>']
    lines += ['    </ssd:Elements>', '    <ssd:Connections>']
    for cname, inst, port in SYSTEM_INPUTS:
        lines.append(f'      <ssd:Connection startConnector={q(cname)} endElement={q(inst)} endConnector={q(port)}/>')
    for (src, out), (dst, inp) in connections:
        lines.append(f'      <ssd:Connection startElement={q(src)} startConnector={q(out)} '
                     f'endElement={q(dst)} endConnector={q(inp)}/>')
    for cname, inst, port in SYSTEM_OUTPUTS:
        lines.append(f'      <ssd:Connection startElement={q(inst)} startConnector={q(port)} endConnector={q(cname)}/>')
    lines += ['    </ssd:Connections>', '  </ssd:System>',
              f'  <ssd:DefaultExperiment startTime="0" stopTime="{stop_time!r}"/>',
              '</ssd:SystemStructureDescription>', '']
    return "\n".join(lines)


def parameter_set(name: str, values: dict[str, tuple[str, float]]) -> str:
    """resources/parameters.ssv: {"instance.param": (SSP type "Real" | "Integer", value)}."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssv:ParameterSet xmlns:ssc="{SSC}" xmlns:ssv="{SSV}" version="1.0" name={quoteattr(name)}>',
             '  <ssv:Parameters>']
    for pname, (kind, value) in values.items():
        text = repr(int(value)) if kind == "Integer" else repr(float(value))
        lines.append(f'    <ssv:Parameter name={quoteattr(pname)}><ssv:{kind} value="{text}"/></ssv:Parameter>')
    lines += ['  </ssv:Parameters>', '</ssv:ParameterSet>', '']
    return "\n".join(lines)


def scenario_parameters(sc, fmu_paths: dict[str, Path]) -> dict[str, tuple[str, float]]:
    """Every parameter of every component: the FMU's start value, replaced by the scenario's own
    (plant initial pose from [robot], [plant] and [motor] overrides), checked against the FMU."""
    from fmpy import read_model_description

    robot = dict(sc.section("robot"))
    given = {"plant": {"x0": robot.get("x0", 0.0), "y0": robot.get("y0", 0.0), "phi0": robot.get("phi0", 0.0),
                       **sc.section("plant")},
             "motor": dict(sc.section("motor"))}
    out: dict[str, tuple[str, float]] = {}
    from cosim.system.fmu_blocks import INSTANCES

    for inst in INSTANCES:
        model = _model(inst)
        md = read_model_description(str(fmu_paths[model]), validate=False)
        params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
        overrides = given["plant" if inst == "plant" else "motor"]
        for key in overrides:
            if key not in params:
                raise CosimError(f"{'plant' if inst == 'plant' else 'motor'}.{key}: not a {model} parameter")
        for pname, var in params.items():
            value = overrides.get(pname, var.start)
            if isinstance(value, bool) or not isinstance(value, (int, float, str)):
                raise CosimError(f"{inst}.{pname}: expected a number, got {value!r}")
            try:
                number = float(value)
            except ValueError:
                raise CosimError(f"{inst}.{pname}: expected a number, got {value!r}") from None
            out[f"{inst}.{pname}"] = ("Integer" if var.type == "Integer" else "Real", number)
    return out


def export_ssp(out: str | Path, sc, fmu_paths: dict[str, Path]) -> Path:
    """Write the SSP archive of scenario `sc`'s FMU system to `out`."""
    from cosim.system.fmu_blocks import CONNECTIONS, INSTANCES

    out = Path(out)
    params = scenario_parameters(sc, fmu_paths)
    ssd = system_structure(sc.name, f"turtle-cosim FMU system, scenario {sc.name}: {sc.description}",
                           INSTANCES, CONNECTIONS, sc.duration_s)
    try:
        # written whole or not at all: a full disk leaves no cut-off archive
        with replacing(out) as target, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            z.writestr("resources/parameters.ssv", parameter_set(sc.name, params))
            for model in sorted({_model(i) for i in INSTANCES}):
                z.write(fmu_paths[model], f"resources/{model}.fmu")
    except OSError as exc:
        raise CosimError(f"export-ssp: cannot write {out}: {exc.strerror or exc}") from None
    return out
