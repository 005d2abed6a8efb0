"""The study file: which plant, which laws, how many trials, which model errors and seeds (YAML).

Example (the Table 4.2 study of Spiegel Sec. 4.4.3)::

    name: table-4.2
    plant: cart-pendulum          # a built-in plant, or model_file: FILE.yaml [truth_file: FILE2.yaml]
    laws: {ililc: {}, gradient: {gamma: 1.1}}   # or a list of names
    trials: 50
    tolerance: 5.0e-4             # NRMSE below which a trial counts as converged
    model_error: {range: [0.0, 0.1], bins: 20, models_per_bin: 50}
    seeds: [0]

Every key is checked; an unknown or malformed one raises ``SpecError`` as ``<file>: <key>: <expected>``.
Relative file paths are relative to the study file's folder.
"""

from __future__ import annotations

import math
import numbers
import pathlib
from dataclasses import dataclass

import yaml

TOP_KEYS = ("name", "plant", "model_file", "truth_file", "laws", "trials", "tolerance", "model_error", "seeds")
REQUIRED_KEYS = ("laws", "trials", "tolerance", "model_error")
MODEL_ERROR_KEYS = ("range", "bins", "models_per_bin")


class SpecError(ValueError):
    """A malformed study file: ``<file>: <key>: <what was expected>``."""

    def __init__(self, source, key: str, message: str):
        super().__init__(f"{source}: {key}: {message}")


@dataclass(frozen=True)
class StudySpec:
    """A checked study.

    Attributes
    ----------
    name : str
        Label of the study (the file's stem unless given).
    plant : str or None
        Built-in plant name (checked against the registry when the study runs).
    model_file, truth_file : str or None
        Absolute paths of a plant description file and its optional truth file (instead of ``plant``).
    laws : tuple of (str, dict)
        Law names with their options, in the file's order.
    trials : int
        Trials per task, the first with u_0 = 0 (Sec. 4.4.3: 50).
    tolerance : float
        NRMSE convergence threshold [-] (Sec. 4.4.3: 5e-4).
    error_range : (float, float)
        Range of the truth model's relative error norm ||e_theta||_2 [-] (eq. 4.58; Ch. 4: [0, 0.1]).
    bins, models_per_bin : int
        Equal-width bins of that range and truth models drawn per bin (Ch. 4: 20 x 50).
    seeds : tuple of int
        Replicas of the whole study; each seed draws other truth models and other noise.
    """

    name: str
    plant: str | None
    model_file: str | None
    truth_file: str | None
    laws: tuple[tuple[str, dict], ...]
    trials: int
    tolerance: float
    error_range: tuple[float, float]
    bins: int
    models_per_bin: int
    seeds: tuple[int, ...]

    @property
    def law_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.laws)

    @property
    def plant_label(self) -> str:
        return self.plant or pathlib.Path(self.model_file).stem


def load_spec(path) -> StudySpec:
    """Read and check a study file; SpecError (naming the file) for anything unreadable or malformed."""
    path = pathlib.Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SpecError(path, "file", f"cannot read it ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise SpecError(path, "file", f"not valid YAML ({str(exc).splitlines()[0]})") from None
    return parse_spec(data, path, path.stem, path.parent)


def parse_spec(data, source="study", default_name: str = "study", folder=".") -> StudySpec:
    """Check the parsed YAML ``data`` of a study; ``source`` names it in errors, ``folder`` anchors its paths."""
    if not isinstance(data, dict):
        raise SpecError(source, "file", f"expected a mapping of keys ({', '.join(TOP_KEYS)})")
    _known_keys(source, "", data, TOP_KEYS)
    for key in REQUIRED_KEYS:
        if key not in data:
            raise SpecError(source, key, "required key is missing")
    plant, model_file, truth_file = _plant(source, data, pathlib.Path(folder))
    lo, hi, bins, per_bin = _model_error(source, data["model_error"])
    return StudySpec(
        name=_text(source, "name", data.get("name", default_name)),
        plant=plant, model_file=model_file, truth_file=truth_file,
        laws=_laws(source, data["laws"]),
        trials=_whole(source, "trials", data["trials"], minimum=2),
        tolerance=_positive(source, "tolerance", data["tolerance"]),
        error_range=(lo, hi), bins=bins, models_per_bin=per_bin,
        seeds=_seeds(source, data.get("seeds", [0])))


def _known_keys(source, prefix: str, data: dict, known) -> None:
    unknown = [str(k) for k in data if k not in known]
    if unknown:
        raise SpecError(source, prefix + unknown[0], f"unknown key; expected one of {', '.join(known)}")


def _plant(source, data: dict, folder: pathlib.Path):
    has_plant, has_file = "plant" in data, "model_file" in data
    if has_plant == has_file:
        raise SpecError(source, "plant", "give exactly one of plant (a built-in plant) or model_file")
    if "truth_file" in data and not has_file:
        raise SpecError(source, "truth_file", "needs model_file")
    if has_plant:
        return _text(source, "plant", data["plant"]), None, None
    files = [str((folder / _text(source, key, data[key])).resolve()) if key in data else None
             for key in ("model_file", "truth_file")]
    for key, file in zip(("model_file", "truth_file"), files):
        if file is not None and not pathlib.Path(file).is_file():
            raise SpecError(source, key, f"no such file {file}")
    return None, files[0], files[1]


def _laws(source, value) -> tuple[tuple[str, dict], ...]:
    if isinstance(value, list):
        value = {_text(source, f"laws[{i}]", name): {} for i, name in enumerate(value)}
    if not isinstance(value, dict) or not value:
        raise SpecError(source, "laws", "expected a non-empty list of law names or a mapping law -> options")
    laws = []
    for name, options in value.items():
        _text(source, "laws", name)
        options = {} if options is None else options
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise SpecError(source, f"laws.{name}", "expected a mapping of option names to values")
        laws.append((name, dict(options)))
    return tuple(laws)


def _model_error(source, value):
    if not isinstance(value, dict):
        raise SpecError(source, "model_error", f"expected a mapping with keys {', '.join(MODEL_ERROR_KEYS)}")
    _known_keys(source, "model_error.", value, MODEL_ERROR_KEYS)
    for key in MODEL_ERROR_KEYS:
        if key not in value:
            raise SpecError(source, f"model_error.{key}", "required key is missing")
    bounds = value["range"]
    if not (isinstance(bounds, list) and len(bounds) == 2 and all(_is_number(b) for b in bounds)):
        raise SpecError(source, "model_error.range", "expected [lo, hi], two numbers")
    lo, hi = float(bounds[0]), float(bounds[1])
    if not 0.0 <= lo <= hi < 1.0:  # 1 + e_i must keep every parameter's sign (eq. 4.58)
        raise SpecError(source, "model_error.range", f"expected 0 <= lo <= hi < 1, got [{lo}, {hi}]")
    return (lo, hi, _whole(source, "model_error.bins", value["bins"], minimum=1),
            _whole(source, "model_error.models_per_bin", value["models_per_bin"], minimum=1))


def _seeds(source, value) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not value:
        raise SpecError(source, "seeds", "expected a whole number or a non-empty list of them")
    seeds = tuple(_whole(source, f"seeds[{i}]", s, minimum=0) for i, s in enumerate(value))
    if len(set(seeds)) != len(seeds):
        raise SpecError(source, "seeds", f"expected distinct seeds, got {list(seeds)}")
    return seeds


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _text(source, key: str, value) -> str:
    if not isinstance(value, str) or not value.strip():
        raise SpecError(source, key, f"expected a non-empty string, got {value!r}")
    return value.strip()


def _whole(source, key: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise SpecError(source, key, f"expected a whole number >= {minimum}, got {value!r}")
    return int(value)


def _positive(source, key: str, value) -> float:
    if not _is_number(value) or value <= 0:
        raise SpecError(source, key, f"expected a finite number > 0, got {value!r}")
    return float(value)
