"""Node parameters declared the way a ROS 2 user expects, with one-line errors.

Every node lists its parameters as ``Param`` specs and calls ``declare(node, specs)``:

- each parameter gets a ``ParameterDescriptor`` (description with its unit, range, read-only);
- an integer is accepted where a double is expected (``-p max_input:=5``);
- a wrong type, a value out of range or a value not among the choices is a ``ParameterError``
  naming the parameter and what was expected (one line, no rclpy traceback);
- a parameter override the node does not declare (``-p modle:=printhead``) is refused by name;
- parameters are read-only unless the node registers a handler that applies a change at run
  time (``on_change``), so ``set_parameters`` is either applied or rejected, never ignored.

``init_or_exit`` wraps ``rclpy.init`` so that an unparsable ``--ros-args`` (e.g. an unquoted JSON
value) is one line on stderr and exit status 2.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter

# Parameters every rclpy node may receive without declaring them itself.
_IMPLICIT = ("use_sim_time", "start_type_description_service")
_IMPLICIT_PREFIXES = ("qos_overrides.",)

_TYPE_NAMES = {bool: "a bool (true/false)", int: "an integer", float: "a double",
               str: "a string", list: "a list of strings"}


class ParameterError(ValueError):
    """A parameter value the node cannot use; the message is one line naming the parameter."""


@dataclass(frozen=True)
class Param:
    """One node parameter: name, default (its type is the parameter's type) and constraints."""

    name: str
    default: Any
    description: str
    unit: str = ""
    minimum: float | None = None      # inclusive
    maximum: float | None = None      # inclusive
    above: float | None = None        # exclusive lower bound (e.g. a period > 0)
    allow_nan: bool = False           # NaN means "not set" (e.g. the plant's own limit)
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    @property
    def kind(self) -> type:
        return list if isinstance(self.default, (list, tuple)) else type(self.default)

    def descriptor(self) -> ParameterDescriptor:
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        constraints = self.constraint_text()
        d = ParameterDescriptor(name=self.name, description=text, read_only=self.read_only,
                                additional_constraints=constraints)
        lo = self.minimum if self.minimum is not None else self.above
        finite = lo is not None and self.maximum is not None and math.isfinite(lo) and math.isfinite(self.maximum)
        if finite and self.above is None and not self.allow_nan:
            if self.kind is float:
                d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(self.maximum))]
            elif self.kind is int:
                d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(self.maximum), step=1)]
        return d

    def constraint_text(self) -> str:
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        if self.above is not None:
            parts.append(f"> {self.above:g}")
        if self.minimum is not None:
            parts.append(f">= {self.minimum:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        if self.allow_nan:
            parts.append("NaN = not set")
        return ", ".join(parts)

    def check(self, value: Any) -> Any:
        """The value converted to this parameter's type, or a ParameterError saying why not."""
        value = self._convert(value)
        if self.kind in (int, float):
            self._check_number(value)
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"parameter {self.name}: {value!r} is not one of "
                                 + ", ".join(repr(c) for c in self.choices))
        return value

    def _convert(self, value: Any) -> Any:
        kind = self.kind
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if kind is list and isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            return list(value)
        if isinstance(value, kind) and not (kind is int and isinstance(value, bool)):
            return value
        raise ParameterError(f"parameter {self.name}: expected {_TYPE_NAMES[kind]}, got "
                             f"{type(value).__name__} {_short(value)}")

    def _check_number(self, value: float) -> None:
        if isinstance(value, float) and math.isnan(value):
            if not self.allow_nan:
                raise ParameterError(f"parameter {self.name}: NaN is not allowed"
                                     + (f" ({self.constraint_text()})" if self.constraint_text() else ""))
            return
        ok = ((self.minimum is None or value >= self.minimum)
              and (self.maximum is None or value <= self.maximum)
              and (self.above is None or value > self.above))
        if not ok:
            raise ParameterError(f"parameter {self.name}: {value!r} is out of range ({self.constraint_text()})")


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def _is_implicit(name: str) -> bool:
    return name in _IMPLICIT or name.startswith(_IMPLICIT_PREFIXES)


def declare(node, specs: list[Param], on_change: dict[str, Callable[[Any], str | None]] | None = None) -> dict:
    """Declare ``specs`` on ``node``; the checked values by name. Raises ParameterError.

    ``on_change`` maps a (non read-only) parameter to a function applying a new value at run
    time; it returns None when applied or a reason when refused.
    """
    on_change = on_change or {}
    overrides = node._parameter_overrides  # rclpy keeps -p / YAML overrides here until declared
    values = {}
    for spec in specs:
        value = spec.check(overrides[spec.name].value if spec.name in overrides else spec.default)
        overrides.pop(spec.name, None)  # declared with the checked (converted) value below
        node.declare_parameter(spec.name, value, spec.descriptor())
        values[spec.name] = value
    unknown = sorted(n for n in overrides if not _is_implicit(n) and not node.has_parameter(n))
    if unknown:
        known = ", ".join(s.name for s in specs)
        raise ParameterError(f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} "
                             f"for node {node.get_name()} (it takes: {known})")
    by_name = {s.name: s for s in specs}

    def on_set(params: list[Parameter]) -> SetParametersResult:
        for param in params:
            spec = by_name.get(param.name)
            if spec is None or param.name not in on_change:
                continue  # read-only and undeclared parameters are refused by rclpy itself
            try:
                value = spec.check(param.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            reason = on_change[param.name](value)
            if reason:
                return SetParametersResult(successful=False, reason=f"parameter {param.name}: {reason}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values


def init_or_exit(program: str, args=None, **kwargs) -> None:
    """rclpy.init, with an unparsable --ros-args reported in one line (exit status 2)."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    try:
        rclpy.init(args=args, **kwargs)
    except RCLError as exc:
        reason = str(exc).split(", at ")[0].removeprefix("failed to initialize rcl: ")
        print(f"{program}: cannot parse the ROS arguments: {reason}. A JSON value must be passed as a "
              "YAML string, e.g. -p 'law_options:=\"{\\\"gain\\\": 0.5}\"'", file=sys.stderr)
        sys.exit(2)
