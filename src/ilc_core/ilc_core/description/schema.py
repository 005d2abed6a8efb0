"""The plant description file: a user's SISO plant channel in YAML (issue 11; docs/your_machine.md).

``load_description(path)`` checks every key and returns a ``PlantDescription``; any malformed file
raises ``DescriptionError`` with the message ``<file>: <key path>: <what was expected>``.
Relative paths inside the file are relative to the file's folder. ``dump_description`` writes a
file (and the arrays it refers to) that loads back.
"""

from __future__ import annotations

import math
import numbers
import os
import pathlib
import re
import tempfile
from dataclasses import dataclass

import numpy as np
import yaml

from ilc_core.lti import DiscreteLTI, ModelError, check_law
from ilc_core.reference import load_signal, min_jerk

TOP_KEYS = ("name", "sample_time", "model", "input_limits", "rate_limit", "reference", "truth", "units")
REQUIRED_TOP_KEYS = ("name", "sample_time", "model", "reference")
MODEL_TYPES = {  # type -> (required keys, optional keys) besides "type"
    "transfer_function": (("domain", "num", "den"), ("delay",)),
    "state_space": (("domain", "A", "B", "C"), ("D", "delay")),
    "impulse_response": (("file",), ("delay", "order")),
}
TRUTH_KEYS = ("model", "noise_std")
REFERENCE_KINDS = ("file", "min_jerk")
MIN_JERK_KEYS = (("stroke", "samples"), ("dwell", "lead"))
UNIT_KEYS = ("input", "output")


class DescriptionError(ValueError):
    """A malformed description file: ``<file>: <key path>: <what was expected>``."""

    def __init__(self, file, key: str, message: str):
        super().__init__(f"{file}: {key}: {message}")
        self.file, self.key, self.detail = str(file), key, message


@dataclass(frozen=True, eq=False)
class PlantDescription:
    """A loaded, checked plant description (SI units inside, as written in the file).

    Attributes
    ----------
    path : pathlib.Path
        The file.
    name : str
        Plant name carried in Trial / Feedforward messages.
    sample_time : float
        T [s].
    model : DiscreteLTI
        What the learner knows.
    truth : DiscreteLTI
        The simulated plant (the model when the file has no ``truth.model``).
    noise_std : float
        Measurement noise standard deviation of the simulation [output units].
    input_limits : (float, float)
        Actuator range (lo, hi) [input units]; (-inf, inf) when absent.
    rate_limit : float or None
        Largest |u(k+1) - u(k)| [input units per sample]; None when absent.
    reference : ndarray
        r(0..N-1) [output units].
    units : dict
        {"input": str, "output": str} labels for plots and reports.
    raw : dict
        The parsed YAML.
    """

    path: pathlib.Path
    name: str
    sample_time: float
    model: DiscreteLTI
    truth: DiscreteLTI
    noise_std: float
    input_limits: tuple[float, float]
    rate_limit: float | None
    reference: np.ndarray
    units: dict
    raw: dict

    def check_law(self, law: str) -> None:
        """DescriptionError naming the law and why when ``law`` cannot be built on ``model`` for this reference."""
        try:
            check_law(self.model, law, self.reference.size)
        except ModelError as exc:
            raise DescriptionError(self.path, "model", exc.detail) from None


def load_description(path) -> PlantDescription:
    """Read and check a plant description file; DescriptionError (``<file>: <key>: ...``) on any problem."""
    path = pathlib.Path(path)
    raw = _read_yaml(path)
    where = _Where(path)
    where.keys("", raw, TOP_KEYS, REQUIRED_TOP_KEYS)
    T = where.number("sample_time", raw["sample_time"], lambda v: v > 0, "a finite number > 0 [s]")
    name = where.text("name", raw["name"])
    model = where.model("model", raw["model"], T)
    truth_block = where.mapping("truth", raw.get("truth", {}))
    where.keys("truth", truth_block, TRUTH_KEYS, ())
    truth = where.model("truth.model", truth_block["model"], T) if "model" in truth_block else model
    noise = where.number("truth.noise_std", truth_block.get("noise_std", 0.0), lambda v: v >= 0,
                         "a finite number >= 0 [output units]")
    reference = where.reference(raw["reference"], max(model.relative_degree, truth.relative_degree))
    return PlantDescription(path=path, name=name, sample_time=T, model=model, truth=truth, noise_std=noise,
                            input_limits=where.limits(raw.get("input_limits")), rate_limit=where.rate(raw),
                            reference=reference, units=where.units(raw.get("units", {})), raw=raw)


def dump_description(path, name: str, sample_time: float, model_block: dict, reference_block: dict, *,
                     truth_block: dict | None = None, input_limits=None, rate_limit: float | None = None,
                     units: dict | None = None, arrays: dict | None = None) -> PlantDescription:
    """Write a plant description file (and the arrays it names) and return it loaded back.

    Parameters
    ----------
    path : str or path-like
        The .yaml file to write; written atomically and only when it loads back without error.
    name, sample_time : str, float
        Plant name and T [s].
    model_block : dict
        The ``model`` mapping, e.g. ``{"type": "impulse_response", "file": "joint1.npy"}`` or
        ``{"type": "state_space", "domain": "discrete", "A": A, "B": B, "C": C, "D": 0.0}``
        (numpy arrays are written as lists).
    reference_block : dict
        ``{"file": "ref.csv"}`` or ``{"min_jerk": {"stroke": ..., "samples": ..., "dwell": ...}}``.
    truth_block, input_limits, rate_limit, units : optional
        The optional keys of the schema.
    arrays : dict, optional
        File name (relative to the file's folder) -> 1-D array, written as .npy or one-column .csv
        before the file is checked (e.g. the impulse response named by ``model_block["file"]``).

    Raises
    ------
    DescriptionError
        If the written content does not load (nothing is left behind then).
    """
    path = pathlib.Path(path)
    doc = {"name": name, "sample_time": sample_time, "model": model_block}
    optional = {"input_limits": input_limits, "rate_limit": rate_limit, "reference": reference_block,
                "truth": truth_block, "units": units}
    doc.update({key: value for key, value in optional.items() if value is not None})
    written = [_write_array(path.parent / file, values) for file, values in (arrays or {}).items()]
    handle, temporary = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".yaml", dir=path.parent)
    try:
        with os.fdopen(handle, "w") as out:
            yaml.safe_dump(_plain(doc), out, sort_keys=False, default_flow_style=None)
        load_description(temporary)
        os.replace(temporary, path)
    except BaseException as exc:
        os.unlink(temporary)
        for file in written:
            file.unlink(missing_ok=True)
        if isinstance(exc, DescriptionError):
            raise DescriptionError(path, exc.key, exc.detail) from None
        raise
    return load_description(path)


# --- reading -------------------------------------------------------------------------------------
class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and reads YAML 1.2 floats such as 1e-6 (YAML 1.1: a string)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_implicit_resolver(  # 1e-6, 2E3: exponent without a dot (SafeLoader's float needs one)
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def _read_yaml(path: pathlib.Path) -> dict:
    try:
        text = path.read_text()
    except OSError as exc:
        raise DescriptionError(path, "file", f"cannot be read ({exc.strerror or exc})") from None
    try:
        raw = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise DescriptionError(path, "file", f"is not valid YAML: {problem}{at}") from None
    if not isinstance(raw, dict):
        raise DescriptionError(path, "file", "expected a mapping of keys (name, sample_time, model, reference, ...), "
                                             f"got {type(raw).__name__}")
    return raw


class _Where:
    """Checks of one file's values; every failure names the file and the key path."""

    def __init__(self, path: pathlib.Path):
        self.path = path
        self.folder = path.parent

    def fail(self, key: str, message: str):
        raise DescriptionError(self.path, key, message)

    def keys(self, prefix: str, block: dict, allowed, required) -> None:
        for key in block:
            if key not in allowed:
                where = f" of type {block['type']}" if prefix.endswith("model") else ""
                self.fail(_join(prefix, str(key)), f"unknown key{where}; expected one of {', '.join(allowed)}")
        for key in required:
            if key not in block:
                self.fail(_join(prefix, key), "missing (required)")

    def mapping(self, key: str, value) -> dict:
        if not isinstance(value, dict):
            self.fail(key, f"expected a mapping, got {value!r}")
        return value

    def text(self, key: str, value) -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(key, f"expected a non-empty string, got {value!r}")
        return value

    def number(self, key: str, value, ok, expected: str) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or not ok(value):
            self.fail(key, f"expected {expected}, got {value!r}")
        return float(value)

    def model(self, key: str, block, T: float) -> DiscreteLTI:
        block = self.mapping(key, block)
        kind = block.get("type")
        if kind not in MODEL_TYPES:
            self.fail(f"{key}.type", f"expected one of {', '.join(MODEL_TYPES)}, got {kind!r}")
        required, optional = MODEL_TYPES[kind]
        self.keys(key, block, ("type",) + required + optional, required)
        try:
            return self._build(key, kind, block, T)
        except ModelError as exc:
            self.fail({"sample_time": "sample_time", "h": f"{key}.file", "model": key}.get(exc.key, f"{key}.{exc.key}"),
                      exc.detail)

    def _build(self, key: str, kind: str, block: dict, T: float) -> DiscreteLTI:
        delay = block.get("delay", 0)
        if kind == "transfer_function":
            return DiscreteLTI.from_transfer_function(block["num"], block["den"], T, block["domain"], delay)
        if kind == "state_space":
            return DiscreteLTI.from_state_space(block["A"], block["B"], block["C"], block.get("D", 0.0), T,
                                                block["domain"], delay)
        h = self.signal(f"{key}.file", block["file"], "impulse response")
        return DiscreteLTI.from_impulse_response(h, T, delay, block.get("order"))

    def signal(self, key: str, value, what: str) -> np.ndarray:
        file = self.text(key, value)
        p = pathlib.Path(file).expanduser()
        p = p if p.is_absolute() else self.folder / p
        try:
            return load_signal(p, what)
        except OSError as exc:
            self.fail(key, f"cannot read {p} ({exc.strerror or exc})")
        except ValueError as exc:  # includes LawError (non-finite samples)
            self.fail(key, str(exc))

    def reference(self, block, relative_degree: int) -> np.ndarray:
        block = self.mapping("reference", block)
        self.keys("reference", block, REFERENCE_KINDS, ())
        if len(block) != 1:
            self.fail("reference", f"expected exactly one of {', '.join(REFERENCE_KINDS)}, got {sorted(block)}")
        if "file" in block:
            r, key = self.signal("reference.file", block["file"], "reference"), "reference.file"
        else:
            r, key = self.min_jerk(self.mapping("reference.min_jerk", block["min_jerk"])), "reference.min_jerk"
        if r.size < relative_degree + 2:
            self.fail(key, f"{r.size} samples; expected at least relative degree + 2 = {relative_degree + 2}")
        return r

    def min_jerk(self, block: dict) -> np.ndarray:
        required, optional = MIN_JERK_KEYS
        self.keys("reference.min_jerk", block, required + optional, required)
        try:
            return min_jerk(**block)
        except ValueError as exc:
            self.fail(f"reference.min_jerk.{str(exc).split(':', 1)[0]}", str(exc).split(": ", 1)[1])

    def limits(self, value) -> tuple[float, float]:
        if value is None:
            return (-math.inf, math.inf)
        if not (isinstance(value, list) and len(value) == 2
                and all(isinstance(v, numbers.Real) and not isinstance(v, bool) and not math.isnan(v) for v in value)):
            self.fail("input_limits", f"expected [lo, hi], two numbers [input units], got {value!r}")
        lo, hi = float(value[0]), float(value[1])
        if not lo < hi:
            self.fail("input_limits", f"expected lo < hi, got [{lo:g}, {hi:g}]")
        return (lo, hi)

    def rate(self, raw: dict) -> float | None:
        if raw.get("rate_limit") is None:
            return None
        return self.number("rate_limit", raw["rate_limit"], lambda v: v > 0,
                           "a finite number > 0 [input units per sample]")

    def units(self, block) -> dict:
        block = self.mapping("units", block)
        self.keys("units", block, UNIT_KEYS, ())
        return {key: self.text(f"units.{key}", block[key]) if key in block else "" for key in UNIT_KEYS}


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


# --- writing -------------------------------------------------------------------------------------
def _plain(value):
    """Numpy arrays and scalars -> lists and Python numbers, recursively (for yaml.safe_dump)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _write_array(file: pathlib.Path, values) -> pathlib.Path:
    data = np.asarray(values, dtype=np.float64)
    if data.ndim != 1:
        raise ValueError(f"array for {file.name} must be 1-D, got shape {data.shape}")
    if file.suffix == ".npy":
        np.save(file, data)
    elif file.suffix == ".csv":
        np.savetxt(file, data, delimiter=",", fmt="%.17g")
    else:
        raise ValueError(f"array file {file.name} must end in .npy or .csv")
    return file
