"""ROS parameters declared, validated and applied from sea_core's parameter tables.

Each node hands its table rows (``ParameterSpec`` and friends) to :class:`ParameterBinding`,
which declares them with descriptors ``ros2 param describe`` shows, refuses a bad change with
the table's one-line reason before anything changes, and applies an accepted one: the
tables stay the one definition of every parameter.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Mapping

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from sea_core.params import SeaParameterError, joint_prefixes

__all__ = ['ParameterBinding', 'descriptor_for', 'StartupParameterError', 'table_specs',
           'joint_table_specs', 'declare_joints']

_ROS_TYPES = {
    float: ParameterType.PARAMETER_DOUBLE,
    int: ParameterType.PARAMETER_INTEGER,
    bool: ParameterType.PARAMETER_BOOL,
    str: ParameterType.PARAMETER_STRING,
    list: ParameterType.PARAMETER_STRING_ARRAY,     # JointNamesSpec
}


class StartupParameterError(SeaParameterError):
    """A parameter given at startup (``--params-file`` or ``-p``) is not acceptable."""


def _spec_type(spec) -> type:
    return getattr(spec, 'type', str)


def descriptor_for(name: str, spec, read_only: bool | None = None) -> ParameterDescriptor:
    """ParameterDescriptor of one table row, with unit and range in the description."""
    kind = _spec_type(spec)
    unit = getattr(spec, 'unit', '-')
    text = spec.description
    if kind in (str, list):
        text = f'{text}; {spec.range_text()}' if hasattr(spec, 'range_text') else text
    elif hasattr(spec, 'range_text'):
        text = f'{text} [{unit}], range {spec.range_text()}'
    descriptor = ParameterDescriptor(
        name=name, type=_ROS_TYPES[kind], description=text,
        read_only=spec.read_only if read_only is None else read_only)
    low, high = getattr(spec, 'low', -math.inf), getattr(spec, 'high', math.inf)
    if kind is float and math.isfinite(low) and math.isfinite(high):
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                              to_value=float(high), step=0.0)]
    elif kind is int and math.isfinite(low) and math.isfinite(high):
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=1)]
    if hasattr(spec, 'choices'):
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return descriptor


def _named(error: Exception, spec, name: str) -> str:
    """The row's message with the ROS name (``k`` becomes ``nominal.k``)."""
    text = str(error)
    if name != spec.name and text.startswith(spec.name + ' '):
        text = name + text[len(spec.name):]
    return text


class ParameterBinding:
    """Declare table rows as ROS parameters and guard every change.

    The binding

    - declares every row with a descriptor (description with unit, ``FloatingPointRange`` or
      ``IntegerRange`` so ``ros2 param describe`` shows the bounds, read-only flag);
    - validates every change through the standard parameter services with the table's own
      messages (name, value, allowed range), before rclpy applies anything: a wrong type, a
      non-finite or out-of-range value is refused and nothing changes;
    - runs the node's cross-parameter ``check`` on the whole candidate set (e.g. closed-loop
      stability) and refuses the change with its reason;
    - calls the node's ``apply`` with the new values once they are set.

    rclpy checks the type against the descriptor before any on-set callback, with a reason
    that does not name the parameter; to give every refusal the table's one-line reason, the
    pre-set callback validates, records a refusal and hands rclpy a placeholder holding the
    parameter's present value, which the on-set callback then refuses. An integer given for
    a float parameter (``ros2 param set /node Kpi 100``) is taken as that float.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the parameters.
    specs : mapping of str to spec
        ROS parameter name (e.g. ``nominal.Jm``) to its table row; a row needs ``type``,
        ``default``, ``read_only``, ``description`` and ``validate(value)``.
    check : callable, optional
        ``check(values)`` with the full candidate mapping; raises ``SeaParameterError`` to
        refuse a change (its message becomes the refusal's reason).
    apply : callable, optional
        ``apply(values)`` with the full mapping after a change was accepted and set.
    read_only : mapping of str to bool, optional
        Overrides of the rows' read-only flag for this node.

    Raises
    ------
    StartupParameterError
        If a value given at startup is invalid or the startup set fails ``check``.
    """

    def __init__(self, node: Node, specs: Mapping[str, Any],
                 check: Callable[[dict], None] | None = None,
                 apply: Callable[[dict], None] | None = None,
                 read_only: Mapping[str, bool] | None = None):
        self._node = node
        self._specs = dict(specs)
        self._check = check
        self._apply = apply
        self._refusals: dict[str, str] = {}
        overrides = read_only or {}
        for name, spec in self._specs.items():
            descriptor = descriptor_for(name, spec, overrides.get(name))
            try:
                # Declared without a range first: a bad override must get the table's
                # message, not rclpy's exception text.
                # (read-only comes with the real descriptor: set_descriptor refuses to
                # touch a read-only parameter.)
                plain = ParameterDescriptor(name=name, type=descriptor.type,
                                            description=descriptor.description,
                                            dynamic_typing=True)
                node.declare_parameter(name, spec.default, plain)
            except Exception as error:   # rclpy raises several types for bad overrides
                raise StartupParameterError(f'{name}: {error}') from None
            value = node.get_parameter(name).value
            try:
                value = spec.validate(self._as_float(spec, value))
            except SeaParameterError as error:
                raise StartupParameterError(_named(error, spec, name)) from None
            node.set_descriptor(name, descriptor, Parameter(name, value=value)
                                .get_parameter_value())
        values = self.values()
        if check is not None:
            try:
                check(values)
            except SeaParameterError as error:
                raise StartupParameterError(str(error)) from None
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    @staticmethod
    def _as_float(spec, value):
        if _spec_type(spec) is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        return value

    def values(self) -> dict[str, Any]:
        """Present value of every bound parameter."""
        return {name: self._node.get_parameter(name).value for name in self._specs}

    # -- callbacks ---------------------------------------------------------------------------

    def _pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        checked = []
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is None or parameter.type_ == Parameter.Type.NOT_SET:
                checked.append(parameter)
                continue
            try:
                value = spec.validate(self._as_float(spec, parameter.value))
            except SeaParameterError as error:
                self._refusals[parameter.name] = _named(error, spec, parameter.name)
                # Placeholder with the present value: passes rclpy's own checks, then the
                # on-set callback refuses it with the reason recorded here.
                value = self._node.get_parameter(parameter.name).value
            checked.append(Parameter(parameter.name, value=value))
        return checked

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        reasons = [self._refusals.pop(p.name) for p in parameters if p.name in self._refusals]
        if reasons:
            return SetParametersResult(successful=False, reason='; '.join(reasons))
        bound = [p for p in parameters if p.name in self._specs]
        if not bound or self._check is None:
            return SetParametersResult(successful=True)
        candidate = self.values()
        candidate.update({p.name: p.value for p in bound})
        try:
            self._check(candidate)
        except SeaParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        if self._apply is not None and any(p.name in self._specs for p in parameters):
            self._apply(self.values())


def table_specs(table: Iterable, prefix: str = '') -> dict[str, Any]:
    """``{prefix + row.name: row}`` for a table."""
    return {prefix + spec.name: spec for spec in table}


def joint_table_specs(joints, table: Iterable, prefix: str = '') -> dict[str, Any]:
    """:func:`table_specs` once per joint: ``{<joint>.<prefix><row>: row}`` for several joints,
    the plain ``{<prefix><row>: row}`` for one (see ``sea_core.params.joint_prefixes``)."""
    return {name: spec for joint_prefix in joint_prefixes(joints)
            for name, spec in table_specs(table, joint_prefix + prefix).items()}


def declare_joints(node: Node, spec) -> list[str]:
    """Declare a node's read-only ``joints`` (a ``JointNamesSpec``) and return its value.

    Declared first and apart from the node's ParameterBinding: the per-joint parameters'
    names depend on it, and a second binding on one node would undo the first one's
    placeholders (rclpy hands every pre-set callback the request and concatenates what they
    return). Read-only, it needs no guard at runtime (rclpy refuses every set). As the
    binding does, it is declared without the range first, so a bad override gets the spec's
    one-line message, not rclpy's.

    Raises
    ------
    StartupParameterError
        If the value given at startup is not a list of valid, unique joint names.
    """
    descriptor = descriptor_for(spec.name, spec)
    plain = ParameterDescriptor(name=spec.name, type=descriptor.type,
                                description=descriptor.description, dynamic_typing=True)
    try:
        node.declare_parameter(spec.name, list(spec.default), plain)
    except Exception as error:   # rclpy raises several types for bad overrides
        raise StartupParameterError(f'{spec.name}: {error}') from None
    try:
        joints = spec.validate(node.get_parameter(spec.name).value)
    except SeaParameterError as error:
        raise StartupParameterError(str(error)) from None
    node.set_descriptor(spec.name, descriptor,
                        Parameter(spec.name, value=joints).get_parameter_value())
    return joints
