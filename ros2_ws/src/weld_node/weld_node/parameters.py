"""Parameter tables: one per node, the single source of its parameters. Pure (no rclpy).

A node's table names each parameter with its type, default, unit, valid range (or choices),
description and whether it is read-only (ports, ids, files: what names hardware or is read
once), as generate_parameter_library does. From the table come the node's ROS parameter
declarations (weld_node.node_runner.declare_parameters), its ``--help`` (help_text), the test
that its ``config/<executable>.yaml`` holds the defaults (config_file_problems) and the entry
script's check of a user's parameter file before anything starts (check_params_file).

Each package lists its tables under the entry-point group ``weld_node.parameters``
(``<node name> = <module>:<table>``), so that check_params_file finds them without importing
any node; the modules holding tables import no rclpy and do no work at import time.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib.metadata
import math
import pathlib
import textwrap
from typing import Any, Iterable, Iterator, Mapping

import yaml

#: Entry-point group under which packages list their nodes' tables.
ENTRY_POINT_GROUP = 'weld_node.parameters'

#: The ROS type names of the table types, as `ros2 param describe` prints them.
TYPE_NAMES = {float: 'double', int: 'integer', bool: 'bool', str: 'string',
              list: 'string array'}

#: Parameters rclpy declares on every node (accepted in a parameter file for any node).
BUILTIN_PARAMETERS = {'use_sim_time': bool, 'start_type_description_service': bool}
#: Name prefixes rclpy reads itself (QoS overrides of publishers and subscriptions).
BUILTIN_PREFIXES = ('qos_overrides.',)

#: The key under a node name that holds its parameters in a ROS parameter file.
ROS_PARAMETERS = 'ros__parameters'


class ParameterTableError(ValueError):
    """A parameter table that contradicts itself (a default outside its range, ...)."""


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a node.

    :param name: the ROS parameter name
    :param type: float (double), int (integer), bool, str (string) or list (string array)
    :param default: the value when nothing overrides it
    :param unit: SI unit of a number ('m/s', 'rad', 'px', '1' for a ratio); '' for none
    :param low, high: valid range of a number, inclusive; None = unbounded
    :param description: what it does, without the unit (the unit is added in brackets)
    :param read_only: read once at start-up (hardware names, files); cannot be set later
    :param choices: the accepted values of a string; () = any
    """

    name: str
    type: type
    default: Any
    unit: str = ''
    low: float | int | None = None
    high: float | int | None = None
    description: str = ''
    read_only: bool = False
    choices: tuple[str, ...] = ()

    def __post_init__(self):
        if self.type not in TYPE_NAMES:
            raise ParameterTableError(f'{self.name}: type {self.type!r} is not one of '
                                      f'{", ".join(TYPE_NAMES.values())}')
        if (self.low is None) != (self.high is None):
            raise ParameterTableError(f'{self.name}: give both ends of the range or neither')
        if self.low is not None and self.type not in (float, int):
            raise ParameterTableError(f'{self.name}: a range needs a number type')
        if self.choices and self.type is not str:
            raise ParameterTableError(f'{self.name}: choices need a string type')
        if self.type is float:
            # Doubles are written 1.0 (an int default would declare an integer parameter).
            object.__setattr__(self, 'default', float(self.default))
        if self.type is list:
            object.__setattr__(self, 'default', list(self.default))
        problem = self.problem(self.default)
        if problem:
            raise ParameterTableError(f'default of {problem}')

    @property
    def type_name(self) -> str:
        """'double', 'integer', 'bool', 'string' or 'string array'."""
        return TYPE_NAMES[self.type]

    @property
    def full_description(self) -> str:
        """The description with the unit in brackets (what ParameterDescriptor carries)."""
        text = self.description
        if self.choices:
            text += f" (one of {', '.join(repr(c) for c in self.choices)})"
        return f'{text} [{self.unit}]' if self.unit else text

    def describe_range(self) -> str:
        """'0.0005..0.2 m/s', "one of 'dark', 'bright'" or ''."""
        if self.low is not None:
            unit = f' {self.unit}' if self.unit and self.unit != '1' else ''
            return f'{self.low}..{self.high}{unit}'
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        return ''

    def problem(self, value: Any) -> str:
        """'' when value is acceptable, else what is wrong with it (naming the parameter).

        An int is fine where a double is expected (YAML and ``-p`` write 1 for 1.0); a bool is
        never a number, and a string is never a number.
        """
        unit = f' {self.unit}' if self.unit and self.unit != '1' else ''
        expected = f'expected {"a" if self.type is not int else "an"} {self.type_name}'
        if self.unit and self.type in (float, int):
            expected += f' [{self.unit}]'
        if self.type is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        elif self.type is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif self.type is list:
            ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
        else:
            ok = isinstance(value, self.type)
        if not ok:
            return f'{self.name} = {value!r}: {expected}'
        if self.type is float and not math.isfinite(value):
            return f'{self.name} = {value!r}: {expected}, finite'
        if self.low is not None and not self.low <= value <= self.high:
            return (f'{self.name} = {value!r}{unit}: out of range {self.low}..{self.high}'
                    f'{unit}')
        if self.choices and value not in self.choices:
            return f'{self.name} = {value!r}: {self.describe_range()}'
        return ''


def double(name: str, default: float, unit: str, low: float | None, high: float | None,
           description: str, read_only: bool = False) -> ParameterSpec:
    """A double parameter with its unit and inclusive range."""
    return ParameterSpec(name, float, default, unit, low, high, description, read_only)


def integer(name: str, default: int, unit: str, low: int | None, high: int | None,
            description: str, read_only: bool = False) -> ParameterSpec:
    """An integer parameter with its unit and inclusive range."""
    return ParameterSpec(name, int, default, unit, low, high, description, read_only)


def boolean(name: str, default: bool, description: str,
            read_only: bool = False) -> ParameterSpec:
    """A bool parameter."""
    return ParameterSpec(name, bool, default, description=description, read_only=read_only)


def string(name: str, default: str, description: str, read_only: bool = False,
           choices: Iterable[str] = (), unit: str = '') -> ParameterSpec:
    """A string parameter; choices, when given, are the only accepted values."""
    return ParameterSpec(name, str, default, unit, description=description,
                         read_only=read_only, choices=tuple(choices))


def string_array(name: str, description: str, read_only: bool = False,
                 default: Iterable[str] = ()) -> ParameterSpec:
    """A string-array parameter (default empty)."""
    return ParameterSpec(name, list, list(default), description=description,
                         read_only=read_only)


class ParameterTable:
    """The parameters of one node, in declaration order."""

    def __init__(self, node_name: str, specs: Iterable[ParameterSpec], config_file: str = ''):
        """
        :param node_name: the ROS node name (the key in a parameter file)
        :param specs: the parameters
        :param config_file: where the user-facing defaults live, for --help
            (e.g. 'weld_kinematics/config/trajectory_planner.yaml')
        """
        self.node_name = node_name
        self.config_file = config_file
        self._specs: dict[str, ParameterSpec] = {}
        for spec in specs:
            if spec.name in self._specs:
                raise ParameterTableError(f'{node_name}: parameter {spec.name!r} twice')
            self._specs[spec.name] = spec

    def __getitem__(self, name: str) -> ParameterSpec:
        return self._specs[name]

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[str]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def items(self):
        return self._specs.items()

    def values(self):
        return self._specs.values()

    def defaults(self) -> dict[str, Any]:
        """name -> default."""
        return {name: spec.default for name, spec in self._specs.items()}

    def suggestion(self, name: str) -> str:
        """"(did you mean 'travel_speed'?)" for a near miss of a parameter name, else ''."""
        close = difflib.get_close_matches(name, list(self._specs), n=1, cutoff=0.6)
        return f" (did you mean {close[0]!r}?)" if close else ''

    def problems(self, values: Mapping[str, Any], where: str = '') -> list[str]:
        """Every unknown name, wrong type and out-of-range value in values, each named.

        :param values: parameter name -> value (dotted names for nested parameters)
        :param where: prefix of each problem (e.g. 'weld.yaml: trajectory_planner')
        """
        prefix = f'{where}: ' if where else ''
        out = []
        for name, value in values.items():
            if name in self._specs:
                problem = self._specs[name].problem(value)
                if problem:
                    out.append(prefix + problem)
            elif not is_builtin(name, value):
                out.append(f'{prefix}{name!r} is not a parameter of {self.node_name}'
                           f'{self.suggestion(name)}')
        return out

    def help_text(self) -> str:
        """The parameter part of --help: each with type, default, unit, range, description."""
        lines = ['parameters (--ros-args -p name:=value, or --params-file FILE'
                 + (f';\n  defaults in {self.config_file}' if self.config_file else '') + '):']
        for spec in self._specs.values():
            facts = [spec.type_name, f'default {yaml_value(spec.default)}']
            if spec.low is not None:
                facts.append(f'range {spec.describe_range()}')
            elif spec.choices:
                facts.append(spec.describe_range())
            if spec.read_only:
                facts.append('read-only')
            unit = f' [{spec.unit}]' if spec.unit else ''
            lines.append(f'  {spec.name}{unit}  {", ".join(facts)}')
            lines.append(textwrap.fill(spec.description, 99, initial_indent=' ' * 6,
                                       subsequent_indent=' ' * 6))
        return '\n'.join(lines)


def yaml_value(value: Any) -> str:
    """A value as it is written in a parameter file (true, 0.008, '', [a, b])."""
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix('...').strip()


def is_builtin(name: str, value: Any = None) -> bool:
    """True for parameters rclpy itself declares or reads on every node."""
    if name in BUILTIN_PARAMETERS:
        return value is None or isinstance(value, BUILTIN_PARAMETERS[name])
    return name.startswith(BUILTIN_PREFIXES)


def flatten(params: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested parameter dictionaries as dotted names, as rcl reads a parameter file."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


# --- finding the tables ---------------------------------------------------------------------

def node_tables() -> dict[str, ParameterTable]:
    """Every node's table that an installed package lists under ENTRY_POINT_GROUP."""
    tables = {}
    for entry in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        table = entry.load()
        if not isinstance(table, ParameterTable):
            raise ParameterTableError(f'entry point {entry.name} = {entry.value} is a '
                                      f'{type(table).__name__}, not a ParameterTable')
        tables[table.node_name] = table
    return tables


# --- checking parameter files ---------------------------------------------------------------

def _node_sections(data: Mapping, path: str, namespace: str = ''
                   ) -> tuple[list[tuple[str, str, Mapping]], list[str]]:
    """(pattern, printed name, parameters) of each node section, and structural problems.

    A section is ``<node>: ros__parameters: {...}``; the node key may carry a namespace
    (``/ns/node``) or nest it (``ns: node: ros__parameters``), or be a wildcard (``/**``).
    """
    sections, problems = [], []
    for key, body in data.items():
        name = f'{namespace}/{str(key).strip("/")}' if namespace else f'/{str(key).strip("/")}'
        if not isinstance(body, dict):
            problems.append(f'{path}: {key}: expected a mapping with {ROS_PARAMETERS}, found '
                            f'{body!r}')
            continue
        if ROS_PARAMETERS in body:
            params = body[ROS_PARAMETERS]
            others = [k for k in body if k != ROS_PARAMETERS]
            if others:
                problems.append(f'{path}: {key}: {others} beside {ROS_PARAMETERS} (indented '
                                'one level too little?)')
            if params is None:
                params = {}
            if not isinstance(params, dict):
                problems.append(f'{path}: {key}: {ROS_PARAMETERS} must be a mapping of '
                                f'parameter names, found {params!r}')
                continue
            sections.append((name, str(key), params))
        elif not body or any(not isinstance(v, dict) for v in body.values()):
            problems.append(f'{path}: {key}: no {ROS_PARAMETERS} under it (expected '
                            f'"{key}: {ROS_PARAMETERS}: {{name: value}}", found {body!r})')
        else:                   # a namespace: 'cell: trajectory_planner: ros__parameters'
            inner, inner_problems = _node_sections(body, path, name)
            sections += inner
            problems += inner_problems
    return sections, problems


def _matching_tables(pattern: str, tables: Mapping[str, ParameterTable]) -> list[str]:
    """Node names a section key applies to: '/**' and '/*' all, '/ns/node' the node."""
    last = pattern.rstrip('/').rsplit('/', 1)[-1]
    if last in ('**', '*'):
        return list(tables)
    return [last] if last in tables else []


def check_params(data: Any, path: str,
                 tables: Mapping[str, ParameterTable] | None = None) -> list[str]:
    """Problems of a loaded ROS parameter file (see check_params_file)."""
    tables = node_tables() if tables is None else tables
    if not isinstance(data, dict):
        return [f'{path}: expected node names at the top, e.g. "trajectory_planner: '
                f'{ROS_PARAMETERS}: {{travel_speed: 0.008}}", found {type(data).__name__}']
    sections, problems = _node_sections(data, path)
    for pattern, key, params in sections:
        names = _matching_tables(pattern, tables)
        values = flatten(params)
        if not names:
            close = difflib.get_close_matches(pattern.rsplit('/', 1)[-1], list(tables), n=1)
            hint = f' (did you mean {close[0]!r}?)' if close else \
                f' (nodes: {", ".join(sorted(tables))})'
            problems.append(f'{path}: {key}: no node of the stack is called that{hint}')
            continue
        if len(names) == 1:
            problems += tables[names[0]].problems(values, f'{path}: {key}')
            continue
        # A wildcard section: each name must belong to some node and suit every node it does.
        for name, value in values.items():
            owners = [tables[n] for n in names if name in tables[n]]
            if not owners:
                if is_builtin(name, value):
                    continue
                close = difflib.get_close_matches(
                    name, sorted({s for n in names for s in tables[n]}), n=1, cutoff=0.6)
                hint = f' (did you mean {close[0]!r}?)' if close else ''
                problems.append(f'{path}: {key}: {name!r} is not a parameter of any node'
                                f'{hint}')
            for table in owners:
                problem = table[name].problem(value)
                if problem:
                    problems.append(f'{path}: {key} ({table.node_name}): {problem}')
    return problems


def check_params_file(path: str | pathlib.Path,
                      tables: Mapping[str, ParameterTable] | None = None) -> list[str]:
    """Check a ROS parameter YAML against the nodes' tables; [] when it is good.

    Every key must be a parameter of its node (a near-miss gets a suggestion), of the right
    type (an int where a double is expected is fine, "fast" is not) and in range. Sections may
    name a node (``trajectory_planner:``, ``/trajectory_planner:``, ``/ns/trajectory_planner:``)
    or every node (``/**:``). Each problem names the file, the node and the key.

    :param path: the file
    :param tables: node name -> table; None = every installed node's (node_tables())
    """
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        return [f'{path}: cannot read it: {exc.strerror or exc}']
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' (line {where.line + 1})' if where is not None else ''
        return [f'{path}: not YAML{line}: {getattr(exc, "problem", exc)}']
    if data is None:
        return [f'{path}: the file is empty']
    return check_params(data, str(path), tables)


def config_file_problems(table: ParameterTable, path: str | pathlib.Path) -> list[str]:
    """Where a node's config YAML differs from its table's defaults (for each package's test).

    The file must hold exactly the table's parameters under the table's node name, each at
    its default (a double written as 1.0, not 1; an empty string array may be left out).
    """
    path = pathlib.Path(path)
    data = yaml.safe_load(path.read_text()) or {}
    if list(data) != [table.node_name]:
        return [f'{path}: expected one node {table.node_name!r}, found {list(data)}']
    values = flatten((data[table.node_name] or {}).get(ROS_PARAMETERS) or {})
    problems = table.problems(values, f'{path}: {table.node_name}')
    for name, spec in table.items():
        if name not in values:
            if spec.type is list and not spec.default:
                continue        # rcl cannot read an empty array from YAML
            problems.append(f'{path}: {table.node_name}: {name} is missing (default '
                            f'{yaml_value(spec.default)})')
        elif values[name] != spec.default or type(values[name]) is not type(spec.default):
            # Exact type too: a double is written 1.0 in the file, not 1.
            problems.append(f'{path}: {table.node_name}: {name} = {values[name]!r}, but the '
                            f'table default is {spec.default!r}')
    return problems
