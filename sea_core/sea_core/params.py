"""Typed parameters of the SEA stack, one table for all of them.

Every parameter is declared once in :data:`PLANT_TABLE` or :data:`CONTROLLER_TABLE` with its
type, default, SI unit, allowed range and whether it may change at runtime. The same table
validates values loaded from a ROS parameter file, builds the frozen configs that the plant,
the controller and the model consume, and (later) declares the ROS parameters of the nodes.

Defaults are Table I of Mehling, Holley, O'Malley ("Leveraging disturbance observer based
torque control for improved impedance rendering with series elastic actuators"), with the
impedance gains of its Fig. 5 (Kpi = 100 N*m/rad, Kdi = 7.36 N*m*s/rad).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass
from typing import Any, ClassVar, Iterable, Mapping, NamedTuple

import yaml

__all__ = [
    'SeaParameterError',
    'ParameterSpec',
    'ChoiceSpec',
    'TextSpec',
    'JointNamesSpec',
    'joints_spec',
    'joint_prefixes',
    'joint_mappings',
    'NameMatch',
    'match_names',
    'PLANT_TABLE',
    'CONTROLLER_TABLE',
    'TableConfig',
    'PlantParameters',
    'ControllerConfig',
    'load_parameter_file',
    'read_yaml_file',
    'flatten',
    'plant_from_mapping',
    'controller_from_mapping',
]


class SeaParameterError(ValueError):
    """A parameter value, a combination of values or a parameter file is not acceptable."""


@dataclass(frozen=True)
class ParameterSpec:
    """One row of the parameter table.

    Everything after ``name`` and ``type`` is a keyword argument, so a row reads as
    ``ParameterSpec('rate_hz', float, default=5000.0, unit='Hz', low=10.0, high=1e5,
    read_only=True, description=...)``, never as a row of bare numbers and booleans.

    Parameters
    ----------
    name : str
        Parameter name as seen by ROS (dots separate groups, e.g. ``nominal.Jm``).
    type : type
        ``float``, ``int`` or ``bool``.
    default : float or int or bool
        Value used when a parameter file does not set it.
    unit : str
        SI unit (REP 103), ``'-'`` when unitless.
    low, high : float
        Inclusive range; ``low_open``/``high_open`` make a bound exclusive.
    read_only : bool
        True when a change at runtime makes no sense (the loop rate, the plant).
    description : str
        One line for ``ros2 param describe`` and the README.
    """

    name: str
    type: type
    _: dataclasses.KW_ONLY
    default: Any
    unit: str
    low: float = -math.inf
    high: float = math.inf
    read_only: bool = False
    description: str = ''
    low_open: bool = False

    def range_text(self) -> str:
        """Human-readable allowed range, e.g. ``'(0, 10] kg*m^2'``."""
        if self.type is bool:
            return 'true or false'
        left = '(' if self.low_open else '['
        return f'{left}{self.low:g}, {self.high:g}] {self.unit}'.rstrip(' -')

    def validate(self, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise.

        Raises
        ------
        SeaParameterError
            If the value has the wrong type, is not finite or lies outside the range; the
            message names the parameter, the value and the allowed range.
        """
        if self.type is bool:
            if not isinstance(value, bool):
                raise SeaParameterError(
                    f'{self.name} = {value!r} must be a bool (true or false)')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SeaParameterError(
                f'{self.name} = {value!r} must be a number in {self.range_text()}')
        if self.type is int and (not float(value).is_integer()):
            raise SeaParameterError(
                f'{self.name} = {value!r} must be an integer in {self.range_text()}')
        number = float(value)
        if not math.isfinite(number):
            raise SeaParameterError(
                f'{self.name} = {value!r} must be finite, in {self.range_text()}')
        too_low = number <= self.low if self.low_open else number < self.low
        if too_low or number > self.high:
            raise SeaParameterError(
                f'{self.name} = {value!r} is out of range {self.range_text()}')
        return int(number) if self.type is int else number


@dataclass(frozen=True, kw_only=True)
class ChoiceSpec(ParameterSpec):
    """A string parameter with a fixed set of values (a row of the parameter table).

    Same fields as :class:`~sea_core.params.ParameterSpec` (``type`` is ``str``, ``low`` and
    ``high`` are unused) plus ``choices``, the allowed values.
    """

    choices: tuple[str, ...] = ()

    def __post_init__(self):
        if self.type is not str or self.default not in self.choices:
            raise ValueError(f'ChoiceSpec {self.name}: default {self.default!r} must be a str '
                             f'in {self.choices!r}')

    def range_text(self) -> str:
        """The allowed values, e.g. ``"one of 'none', 'step'"``."""
        return 'one of ' + ', '.join(repr(choice) for choice in self.choices)

    def validate(self, value: Any) -> str:
        """Return ``value`` if it is one of the choices, else raise.

        Raises
        ------
        SeaParameterError
            If the value is not a str or not one of the choices; the message lists them.
        """
        if not isinstance(value, str) or value not in self.choices:
            raise SeaParameterError(f'{self.name} = {value!r} must be {self.range_text()}')
        return value


@dataclass(frozen=True, kw_only=True)
class TextSpec(ParameterSpec):
    """A free string parameter (a joint name): ``type`` is ``str``, any non-empty value."""

    def range_text(self) -> str:
        """What the value may be."""
        return 'a non-empty string'

    def validate(self, value: Any) -> str:
        """Return ``value`` if it is a non-empty string, else raise SeaParameterError."""
        if not isinstance(value, str) or not value.strip():
            raise SeaParameterError(f'{self.name} = {value!r} must be {self.range_text()}')
        return value


#: A joint name: what may stand before the dot of a per-joint parameter (``knee.Kpi``), as
#: ROS parameter names allow (letters, digits and underscores, a letter first).
_JOINT_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


class JointNamesSpec(ParameterSpec):
    """The joints a node serves, a string array: ``type`` is ``list``; non-empty, unique, each
    name a letter then letters, digits or underscores (it prefixes the joint's parameters)."""

    def range_text(self) -> str:
        """What the value may be."""
        return 'a non-empty list of unique names, each a letter then letters, digits or _'

    def validate(self, value: Any) -> list[str]:
        """Return ``value`` as a list if it names joints as :meth:`range_text` says, else raise
        SeaParameterError (naming the offending entry)."""
        if not isinstance(value, (list, tuple)) or not value:
            raise SeaParameterError(f'{self.name} = {value!r} must be {self.range_text()}')
        for name in value:
            if not isinstance(name, str) or not _JOINT_NAME.fullmatch(name):
                raise SeaParameterError(f'{self.name}: joint {name!r} is not a valid name '
                                        '(a letter, then letters, digits or _)')
        repeated = sorted({name for name in value if list(value).count(name) > 1})
        if repeated:
            raise SeaParameterError(f'{self.name}: joint {repeated[0]!r} is named more than once')
        return list(value)


def joints_spec(description: str = 'the joints served, in the order of their arrays'
                ) -> JointNamesSpec:
    """The ``joints`` row every node reads first (it names each per-joint parameter): one
    definition of its name, default (the one joint ``sea_joint``) and range, with the node's
    own ``description`` for ``ros2 param describe`` and the README."""
    return JointNamesSpec('joints', list, default=['sea_joint'], unit='-', read_only=True,
                          description=description)


def joint_prefixes(joints: Iterable[str]) -> list[str]:
    """The prefix of each joint's parameters: ``''`` for a single joint (the plain names, as a
    one-joint node has always had them), ``'<joint>.'`` for each of several."""
    joints = list(joints)
    return [''] if len(joints) == 1 else [f'{joint}.' for joint in joints]


def joint_mappings(values: Mapping[str, Any], joints: Iterable[str],
                   per_joint: Iterable[str]) -> list[dict[str, Any]]:
    """Each joint's parameters under their plain names, in the order of ``joints``.

    Parameters
    ----------
    values : mapping
        A node's flat parameters: ``<prefix><name>`` for the per-joint names (prefixes from
        :func:`joint_prefixes`) and the node-wide ones.
    joints : iterable of str
        The node's joints.
    per_joint : iterable of str
        The plain names that exist once per joint (e.g. ``Kpi``, ``nominal.k``).

    Returns
    -------
    list of dict
        One mapping per joint: the node-wide values, and that joint's per-joint values under
        their plain names (so ``controller_from_mapping(mapping, others='ignore')`` builds the
        joint's config as for a one-joint node).
    """
    per_joint = list(per_joint)
    prefixed = {prefix + name for prefix in joint_prefixes(joints) for name in per_joint}
    shared = {name: value for name, value in values.items() if name not in prefixed}
    return [{**shared, **{name: values[prefix + name] for name in per_joint
                          if prefix + name in values}}
            for prefix in joint_prefixes(joints)]


class NameMatch(NamedTuple):
    """Where the entries of a message's ``name[]`` go among a node's joints.

    Attributes
    ----------
    entry : tuple of int, one per joint
        The entry of each joint in the message; -1 for a joint it does not name, or names
        more than once (such a joint has no valid entry).
    targets : tuple of int, one per entry
        The joint of each entry; -1 for a name of no joint, or of a joint named twice.
    unknown : tuple of str
        The names of no joint, every occurrence, in the message's order.
    twice : tuple of str
        The joints named more than once, in the order they first appear.
    missing : tuple of str
        The joints not named at all, in the node's order.
    in_order : bool
        The names are the joints in order, or none (the convention: the joints in order).
    """

    entry: tuple
    targets: tuple
    unknown: tuple
    twice: tuple
    missing: tuple
    in_order: bool


def match_names(names: Iterable[str], joints: Iterable[str]) -> NameMatch:
    """Match a message's ``name[]`` to a node's joints (an empty list: the joints in order).

    The nodes cache the result per distinct name list: it is the part of reading a
    JointState-like message that does not change from sample to sample.
    """
    names, joints = tuple(names), tuple(joints)
    if not names or names == joints:
        every = tuple(range(len(joints)))
        return NameMatch(every, every, (), (), (), True)
    position = {joint: j for j, joint in enumerate(joints)}
    entries: dict[int, list[int]] = {}
    for i, name in enumerate(names):
        if name in position:
            entries.setdefault(position[name], []).append(i)
    twice = tuple(joints[j] for j, where in entries.items() if len(where) > 1)
    entry = tuple(where[0] if len(where := entries.get(j, ())) == 1 else -1
                  for j in range(len(joints)))
    targets = tuple(position[name] if name in position and name not in twice else -1
                    for name in names)
    return NameMatch(entry, targets, tuple(name for name in names if name not in position),
                     twice, tuple(joint for j, joint in enumerate(joints) if j not in entries),
                     False)


#: Physical parameters of the SEA (Table I, left). The simulator uses them as ``plant.<name>``,
#: the controller's nominal model (Pn^-1, eq. 9) as ``nominal.<name>``. The ranges span what
#: an SEA can be (a small servo to a large joint), closed at both ends: inside them the
#: stability check's polynomials stay finite (an open (0, ...] range let wq = 1e-300 through,
#: whose 1/wq^2 is inf).
PLANT_TABLE: tuple[ParameterSpec, ...] = (
    ParameterSpec('Jm', float, default=0.00013, unit='kg*m^2', low=1.0e-7, high=1.0,
                  read_only=True, description='motor inertia J_m, motor side of the gear'),
    ParameterSpec('bm', float, default=0.0076, unit='N*m*s/rad', low=0.0, high=10.0,
                  read_only=True, description='motor viscous damping b_m, motor side of the gear'),
    ParameterSpec('JL', float, default=0.15, unit='kg*m^2', low=1.0e-4, high=1000.0,
                  read_only=True, description='load (output) inertia J_L'),
    ParameterSpec('bL', float, default=0.0, unit='N*m*s/rad', low=0.0, high=1000.0, read_only=True,
                  description='load (output) viscous damping b_L'),
    ParameterSpec('k', float, default=3700.0, unit='N*m/rad', low=10.0, high=1.0e6, read_only=True,
                  description='series spring rate k'),
    ParameterSpec('kt', float, default=0.05, unit='N*m/A', low=1.0e-3, high=10.0, read_only=True,
                  description='motor torque constant k_t'),
    ParameterSpec('N', float, default=120.0, unit='-', low=1.0, high=1000.0, read_only=True,
                  description='gear ratio N (motor angle / output angle)'),
)

#: Parameters of the DOB impedance controller of Fig. 4 (Table I right, Fig. 5 impedance gains).
CONTROLLER_TABLE: tuple[ParameterSpec, ...] = (
    ParameterSpec('Kpi', float, default=100.0, unit='N*m/rad', low=0.0, high=1.0e5,
                  description='impedance stiffness K_pi of I(s), eq. (11)'),
    ParameterSpec('Kdi', float, default=7.36, unit='N*m*s/rad', low=0.0, high=1.0e4,
                  description='impedance damping K_di of I(s), eq. (11)'),
    ParameterSpec('Kpt', float, default=1.0, unit='A/(N*m)', low=0.0, high=1000.0,
                  description='torque-loop proportional gain K_pt of T(s), eq. (8)'),
    ParameterSpec('Kdt', float, default=0.0143, unit='A*s/(N*m)', low=0.0, high=100.0,
                  description='torque-loop derivative gain K_dt of T(s), eq. (8)'),
    ParameterSpec('wq', float, default=188.5, unit='rad/s', low=0.1, high=1.0e6,
                  description='cutoff of the DOB low-pass Q(s), eq. (10); must stay below '
                  'pi*control_rate_hz'),
    ParameterSpec('dob_enabled', bool, default=True, unit='-',
                  description='disturbance observer on (bumpless switch)'),
    ParameterSpec('derivative_cutoff_hz', float, default=250.0, unit='Hz', low=0.1, high=1.0e5,
                  description='cutoff of the first-order filters on the derivative terms of '
                  'I(s) and T(s); must stay below control_rate_hz/2'),
    ParameterSpec('current_limit', float, default=30.0, unit='A', low=1.0e-3, high=1.0e5,
                  description='largest motor current command magnitude'),
    ParameterSpec('control_rate_hz', float, default=5000.0, unit='Hz', low=10.0, high=100000.0,
                  read_only=True, description='controller tick rate (the paper runs at 5 kHz)'),
)


def _table_defaults(table: Iterable[ParameterSpec]) -> dict[str, Any]:
    return {spec.name: spec.default for spec in table}


def _validated(table: Iterable[ParameterSpec], values: Mapping[str, Any],
               prefix: str) -> dict[str, Any]:
    specs = {spec.name: spec for spec in table}
    unknown = sorted(set(values) - set(specs))
    if unknown:
        names = ', '.join(prefix + name for name in unknown)
        raise SeaParameterError(
            f'unknown parameter(s) {names}; known: {", ".join(prefix + n for n in specs)}')
    result = _table_defaults(table)
    for name, value in values.items():
        try:
            result[name] = specs[name].validate(value)
        except SeaParameterError as error:
            raise SeaParameterError(prefix + str(error)) from None
    return result


class TableConfig:
    """Base of the frozen configs whose fields are the rows of one parameter table.

    A subclass names its table and message prefix in the class statement,
    ``class PlantParameters(TableConfig, table=PLANT_TABLE)``; each row becomes a keyword-only
    dataclass field whose type and default are the row's, so a default is written once, in
    the table (the way generate_parameter_library builds a struct from its YAML). Fields the
    subclass annotates itself (``ControllerConfig.nominal``) come after the rows. Every
    instance is validated against the table when it is made, also by :meth:`replace`.
    """

    TABLE: ClassVar[tuple[ParameterSpec, ...]] = ()
    PREFIX: ClassVar[str] = ''

    def __init_subclass__(cls, *, table: Iterable[ParameterSpec], prefix: str = '', **kwargs):
        super().__init_subclass__(**kwargs)
        cls.TABLE, cls.PREFIX = tuple(table), prefix
        own = cls.__dict__.get('__annotations__', {})
        twice = sorted(set(own) & {spec.name for spec in cls.TABLE})
        if twice:
            raise TypeError(f'{cls.__name__}: field(s) {", ".join(twice)} are table rows; '
                            'their type and default come from the table')
        cls.__annotations__ = {**{spec.name: spec.type for spec in cls.TABLE}, **own}
        for spec in cls.TABLE:
            setattr(cls, spec.name, spec.default)
        dataclass(frozen=True, kw_only=True)(cls)

    def __post_init__(self):
        rows = {spec.name: getattr(self, spec.name) for spec in self.TABLE}
        for name, value in _validated(self.TABLE, rows, self.PREFIX).items():
            object.__setattr__(self, name, value)

    def replace(self, **changes):
        """Return a copy with some fields changed (validated as a whole)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], group: str):
        """Build from flat ``<group>.<name>`` entries (others ignored).

        Raises
        ------
        SeaParameterError
            If a value is invalid or a name unknown; the message names ``<group>.<name>``.
        """
        inside, _ = _split_group(values, group)
        return cls(**_validated(cls.TABLE, inside, group + '.'))


class PlantParameters(TableConfig, table=PLANT_TABLE):
    """Physical SEA parameters of eqs. (1)-(2), SI units (Table I defaults).

    The fields, their defaults and ranges are the rows of :data:`PLANT_TABLE`.

    Attributes
    ----------
    Jm : float > 0
        Motor inertia [kg*m^2].
    bm : float >= 0
        Motor viscous damping [N*m*s/rad].
    JL : float > 0
        Load inertia [kg*m^2].
    bL : float >= 0
        Load viscous damping [N*m*s/rad].
    k : float > 0
        Spring rate [N*m/rad].
    kt : float > 0
        Motor torque constant [N*m/A].
    N : float >= 1
        Gear ratio [-].
    """


class ControllerConfig(TableConfig, table=CONTROLLER_TABLE):
    """Frozen configuration of the DOB impedance controller (Fig. 4).

    The fields, their defaults and ranges are the rows of :data:`CONTROLLER_TABLE`, then
    ``nominal``.

    Attributes
    ----------
    Kpi : float >= 0
        Impedance stiffness [N*m/rad], eq. (11).
    Kdi : float >= 0
        Impedance damping [N*m*s/rad], eq. (11).
    Kpt : float >= 0
        Torque proportional gain [A/(N*m)], eq. (8).
    Kdt : float >= 0
        Torque derivative gain [A*s/(N*m)], eq. (8).
    wq : float > 0
        DOB filter cutoff [rad/s], eq. (10); below pi * control_rate_hz (Nyquist).
    dob_enabled : bool
        Disturbance observer on.
    derivative_cutoff_hz : float > 0
        Cutoff of the derivative filters [Hz]; below control_rate_hz / 2.
    current_limit : float > 0
        Largest current command magnitude [A].
    control_rate_hz : float > 0
        Tick rate [Hz].
    nominal : PlantParameters
        Nominal plant the DOB inverts (Pn^-1, eq. 9) and feed-forward FF = 1/(N kt) uses.
    """

    # Not a row: the nominal plant is a config of its own (PLANT_TABLE, as nominal.<name>).
    nominal: PlantParameters = PlantParameters()

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.nominal, PlantParameters):
            raise SeaParameterError(
                f'nominal = {self.nominal!r} must be PlantParameters')
        nyquist = math.pi * self.control_rate_hz
        if self.wq >= nyquist:
            raise SeaParameterError(
                f'wq = {self.wq:g} rad/s must be < pi*control_rate_hz = {nyquist:g} rad/s '
                '(the Nyquist frequency)')
        if self.derivative_cutoff_hz >= self.control_rate_hz / 2.0:
            raise SeaParameterError(
                f'derivative_cutoff_hz = {self.derivative_cutoff_hz:g} Hz must be < '
                f'control_rate_hz/2 = {self.control_rate_hz / 2.0:g} Hz (the Nyquist frequency)')

    @property
    def period(self) -> float:
        """Tick period [s]."""
        return 1.0 / self.control_rate_hz

    @property
    def feedforward(self) -> float:
        """FF = 1/(N kt) of the nominal plant [A/(N*m)], Section II-B."""
        return 1.0 / (self.nominal.N * self.nominal.kt)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *,
                     others: str = 'refuse') -> 'ControllerConfig':
        """Same as :func:`controller_from_mapping` (its rows have no group; ``nominal.*``)."""
        return controller_from_mapping(values, others=others)


def read_yaml_file(path: str, what: str, error: type = SeaParameterError) -> Any:
    """The YAML document in ``path``, or ``error`` with one line naming ``what`` and the path.

    Raises
    ------
    SeaParameterError (or ``error``)
        If the file is missing, cannot be read or is not valid YAML.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except FileNotFoundError:
        raise error(f'{what} {path!r} does not exist') from None
    except OSError as failure:
        raise error(f'{what} {path!r} cannot be read: {failure.strerror}') from None
    except yaml.YAMLError as failure:
        first_line = str(failure).splitlines()[0] if str(failure) else 'invalid YAML'
        raise error(f'{what} {path!r} is not valid YAML: {first_line}') from None


def load_parameter_file(path: str | os.PathLike, node: str) -> dict[str, Any]:
    """Read the ``ros__parameters`` of one node from a ROS 2 parameter file.

    The file has the format ``ros2 run ... --ros-args --params-file`` reads: top-level keys are
    node names (or ``/**`` for all nodes), each holding ``ros__parameters``. Nested maps become
    dotted names (``nominal: {Jm: ...}`` -> ``nominal.Jm``), as rclpy does. Entries under ``/**``
    apply first, the node's own entries override them.

    Parameters
    ----------
    path : path-like
        The YAML file.
    node : str
        Node name, with or without a leading ``/`` or namespace.

    Returns
    -------
    dict
        Flat mapping of parameter name to value.

    Raises
    ------
    SeaParameterError
        If the file is missing, is not valid YAML or has no parameters for the node.
    """
    path = os.fspath(path)
    document = read_yaml_file(path, 'parameter file')
    if not isinstance(document, dict):
        raise SeaParameterError(
            f'parameter file {path!r} must map node names to "ros__parameters"')
    wanted = {node, node.lstrip('/'), '/' + node.lstrip('/'), node.rsplit('/', 1)[-1]}
    flat: dict[str, Any] = {}
    found = False
    for key in ['/**'] + [k for k in document if k in wanted]:
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise SeaParameterError(
                f'parameter file {path!r}: section {key!r} has no "ros__parameters" map')
        found = True
        flat.update(flatten(section['ros__parameters'] or {}))
    if not found:
        raise SeaParameterError(
            f'parameter file {path!r} has no section for node {node!r} '
            f'(sections: {", ".join(map(str, document))})')
    return flat


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested mappings as one level of dotted names (``{'plant': {'k': 1}}`` ->
    ``{'plant.k': 1}``), as ROS 2 parameter files nest them."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def _split_group(values: Mapping[str, Any], group: str) -> tuple[dict, dict]:
    inside = {name[len(group) + 1:]: value for name, value in values.items()
              if name.startswith(group + '.')}
    outside = {name: value for name, value in values.items()
               if not name.startswith(group + '.')}
    return inside, outside


def plant_from_mapping(values: Mapping[str, Any], group: str = 'plant') -> PlantParameters:
    """Build :class:`PlantParameters` from flat ``<group>.<name>`` entries (others ignored).

    Raises
    ------
    SeaParameterError
        If a value is invalid or a name unknown; the message names ``<group>.<name>``.
    """
    return PlantParameters.from_mapping(values, group)


def controller_from_mapping(values: Mapping[str, Any], *,
                            others: str = 'refuse') -> ControllerConfig:
    """Build a :class:`ControllerConfig` from flat parameters (``nominal.*`` for the plant).

    Parameters
    ----------
    values : mapping
        Flat parameters: the controller table's names and ``nominal.<plant name>``.
    others : {'refuse', 'ignore'}
        What to do with any other name: refuse it (a typo in a controller parameter), or
        ignore it (a node's whole parameter set, e.g. ``joint_name``, or a parameter file's).

    Raises
    ------
    SeaParameterError
        If a value is invalid, a name unknown (``others='refuse'``) or a cross-parameter
        bound is violated.
    """
    if others not in ('refuse', 'ignore'):
        raise ValueError(f"others = {others!r}: must be 'refuse' or 'ignore'")
    if others == 'ignore':
        known = {spec.name for spec in CONTROLLER_TABLE}
        values = {name: value for name, value in values.items()
                  if name in known or name.startswith('nominal.')}
    inside, outside = _split_group(values, 'nominal')
    nominal = PlantParameters(**_validated(PLANT_TABLE, inside, 'nominal.'))
    return ControllerConfig(**_validated(CONTROLLER_TABLE, outside, ''), nominal=nominal)
