"""Read an SSP 1.0 system: an .ssp archive, a directory holding SystemStructure.ssd, or an .ssd
file. FMPy's `read_ssd` drops connector types and units, DefaultExperiment and annotations, so
this reader keeps them; it validates against the schemas FMPy ships."""

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import fmpy.ssp
from lxml import etree

from .errors import CosimError
from .ssd_write import NS, OSP_ANNOTATION

SCHEMA_DIR = Path(fmpy.ssp.__file__).parent / "schema"
CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


@dataclass
class Connector:
    name: str
    kind: str
    type: str
    unit: str | None


@dataclass
class Component:
    name: str
    source: Path                # the FMU file, extracted from the archive if need be
    source_name: str            # the SSD's source attribute
    connectors: dict            # name -> Connector
    parameter_sets: dict        # set name -> {variable: (type, value text)}, in binding order


@dataclass
class Connection:
    start: tuple                # (component, connector)
    end: tuple


@dataclass
class SystemStructure:
    path: Path                  # the .ssd file (inside a temporary extraction for an archive)
    origin: Path                # what was read: the archive, directory or .ssd file
    shown: str                  # the .ssd as messages name it: never the temporary extraction
    name: str
    components: dict            # name -> Component
    connections: list
    start_time: float
    stop_time: float | None
    step_size: float | None     # the osp:FixedStepAlgorithm baseStepSize, if any
    units: set = field(default_factory=set)


def read_system_structure(path, workdir):
    """Parse and check the system at `path`; an archive is extracted into `workdir`."""
    path = Path(path)
    if not path.exists():
        raise CosimError(f"{path}: no such SSP file or directory")
    if path.is_dir():
        ssd_file = path / "SystemStructure.ssd"
        shown = str
    elif path.suffix == ".ssd":
        ssd_file = path
        shown = str
    else:
        ssd_file = _extract(path, Path(workdir))
        shown = lambda file: f"{path}:{Path(file).relative_to(workdir).as_posix()}"  # noqa: E731
    if not ssd_file.is_file():
        raise CosimError(f"{path}: no SystemStructure.ssd")
    root = _parse(ssd_file, "SystemStructureDescription.xsd", shown)
    return _system(path, ssd_file, root, shown)


def _extract(archive, workdir):
    try:
        with zipfile.ZipFile(archive) as z:
            if "SystemStructure.ssd" not in z.namelist():
                raise CosimError(f"{archive}: the archive has no SystemStructure.ssd at its root")
            z.extractall(workdir)
    except (zipfile.BadZipFile, OSError) as e:
        raise CosimError(f"{archive}: not a readable SSP archive ({e})") from e
    return workdir / "SystemStructure.ssd"


def _parse(file, schema_name, shown):
    try:
        root = etree.parse(str(file)).getroot()
    except etree.XMLSyntaxError as e:
        raise CosimError(f"{shown(file)}: XML syntax error: {e}") from e
    schema = etree.XMLSchema(file=str(SCHEMA_DIR / schema_name))
    if not schema.validate(root):
        errors = list(schema.error_log)
        first = errors[0]
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise CosimError(f"{shown(file)}: line {first.line}: not valid SSP 1.0: {first.message}{more}")
    return root


def _system(origin, ssd_file, root, shown):
    where = shown(ssd_file)
    system = root.find("ssd:System", NS)
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise CosimError(f"{where}: nested systems are not supported")
    components = {}
    for element in system.findall("ssd:Elements/ssd:Component", NS):
        name = element.get("name")
        components[name] = Component(
            name=name,
            source=ssd_file.parent / element.get("source"),
            source_name=element.get("source"),
            connectors=_connectors(element, f"{where}: component {name}"),
            parameter_sets=_parameter_sets(element, ssd_file, name, shown))
    connections = [_connection(c, components, where) for c in system.findall("ssd:Connections/ssd:Connection", NS)]
    start_time, stop_time, step_size = _default_experiment(root)
    return SystemStructure(path=ssd_file, origin=origin, shown=where, name=system.get("name"), components=components,
                           connections=connections, start_time=start_time, stop_time=stop_time,
                           step_size=step_size,
                           units={u.get("name") for u in root.findall("ssd:Units/ssc:Unit", NS)})


def _connectors(element, where):
    connectors = {}
    for c in element.findall("ssd:Connectors/ssd:Connector", NS):
        typed = [t for t in CONNECTOR_TYPES if c.find(f"ssc:{t}", NS) is not None]
        if not typed:
            raise CosimError(f"{where}: connector {c.get('name')} has no type (ssc:Real, …)")
        unit = c.find(f"ssc:{typed[0]}", NS).get("unit")
        connectors[c.get("name")] = Connector(c.get("name"), c.get("kind"), typed[0], unit)
    return connectors


def _connection(c, components, shown_ssd):
    where = f"{shown_ssd}: connection {c.get('startElement')}.{c.get('startConnector')} -> " \
            f"{c.get('endElement')}.{c.get('endConnector')}"
    ends = []
    for side in ("start", "end"):
        element, connector = c.get(f"{side}Element"), c.get(f"{side}Connector")
        if element is None:
            raise CosimError(f"{where}: connections to the system's own connectors are not supported")
        if element not in components:
            raise CosimError(f"{where}: unknown component {element}")
        if connector not in components[element].connectors:
            raise CosimError(f"{where}: component {element} has no connector {connector}")
        ends.append((element, connector))
    start = components[ends[0][0]].connectors[ends[0][1]]
    end = components[ends[1][0]].connectors[ends[1][1]]
    if start.kind != "output" or end.kind != "input":
        raise CosimError(f"{where}: must run from an output to an input, not {start.kind} to {end.kind}")
    if (start.type, start.unit) != (end.type, end.unit):
        raise CosimError(f"{where}: {start.type} [{start.unit}] connected to {end.type} [{end.unit}]")
    return Connection(start=ends[0], end=ends[1])


def _parameter_sets(element, ssd_file, component, shown):
    sets = {}
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if binding.get("prefix"):
            raise CosimError(f"{shown(ssd_file)}: component {component}: ParameterBinding prefixes are not supported")
        source = binding.get("source")
        if source is None:
            parameter_set = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            where = f"{shown(ssd_file)}: component {component}"
        else:
            file = ssd_file.parent / source
            if not file.is_file():
                raise CosimError(f"{shown(ssd_file)}: component {component}: parameter set {source} does not "
                                 f"exist{_ssv_hint(ssd_file, source)}")
            parameter_set = _parse(file, "SystemStructureParameterValues.xsd", shown)
            where = shown(file)
        values = {}
        for p in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
            typed = p[0]
            values[p.get("name")] = (etree.QName(typed).localname, typed.get("value"))
        name = parameter_set.get("name")
        if name in sets:
            raise CosimError(f"{where}: component {component} binds two parameter sets named {name}")
        sets[name] = values
    return sets


def _default_experiment(root):
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is None:
        return 0.0, None, None
    stop = experiment.get("stopTime")
    steps = [a.get("baseStepSize") for a in experiment.findall(
        f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:Algorithm/osp:FixedStepAlgorithm", NS)]
    return (float(experiment.get("startTime", 0.0)), None if stop is None else float(stop),
            float(steps[0]) if steps else None)


def _ssv_hint(ssd_file, source):
    """ssp/SystemStructure.ssd names its parameter sets and FMUs as the packed archive holds
    them (resources/…): the source file in a checkout is not runnable as it stands."""
    if (ssd_file.parent / Path(source).name).is_file() and not (ssd_file.parent / "resources").is_dir():
        return (" (this looks like the source SSD of a repository: run the archive that "
                "`python -m cosim.build` packs from it, build/uvms_rac.ssp)")
    return ""
