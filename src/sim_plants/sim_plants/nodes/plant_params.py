"""The plant nodes' parameters (ilc_topics.parameters specs) and the checks across parameters.

Ranges (issue 13 item 8):
- ``model_error`` in (-1, 1]: a relative error of at most 100 %. Measured on the truth
  simulations: the printhead loop diverges between 1 + E = 4 and 5 (output 8e16 at E = 3 on a
  zero input, an OverflowError at E = 1e3), the inkjet channel between E = 2 and 10 (output
  1e52 at E = 10, NaN at 1e3); ejet takes (-1, 1), msd and cart-pendulum [0, 1) (their own
  checks, a start-up error); lag, lti-nmp and murd run at any E. (-1, 1] is inside every
  stable range.
- times are finite (a NaN or infinite timeout cannot reach a wait); at most one day.
"""

from __future__ import annotations

import math

from ilc_topics.parameters import Param, ParameterError

from sim_plants.registry import plant_names

DAY = 86400.0  # [s] upper bound of every waiting time
PULSE_METHODS = ("", "nominal", "robust-common", "robust-pdlf", "fir")


def plant_specs(default_plant: str, axis: str | None, inkjet: bool) -> list[Param]:
    """The parameters of a plant node: the common ones, ``axis`` (murd) and the pulse ones (inkjet)."""
    specs = [
        Param("plant", default_plant, "built-in plant (sim_plants registry)", choices=tuple(plant_names())),
        Param("model_file", "", "plant description file whose truth block is simulated ('' = the built-in plant)"),
        Param("seed", 0, "noise seed of the truth plant", minimum=0),
        Param("model_error", math.nan, "relative model error of the truth plant (NaN = the plant's documented value)",
              above=-1.0, maximum=1.0, allow_nan=True),
        Param("reference_file", "", "reference samples file ('' = the plant's reference)"),
        Param("n_trials", 0, "trials to run (0 = until stopped)", minimum=0),
        Param("exit_when_done", False, "exit (status 0) after n_trials once every subscriber has the trials"),
        Param("start_trial", -1, "index of the first trial (-1 = the learner's latest Feedforward, else 0)",
              minimum=-1),
        Param("max_trial_lead", 3, "how far ahead of the current trial a Feedforward's index may be",
              unit="trials", minimum=1, maximum=1000),
        Param("feedforward_timeout", 1.0, "wait for a trial's Feedforward, then apply the latest (stale)",
              unit="s", above=0.0, maximum=DAY),
        Param("trial_period", 0.0, "minimum wall time per trial (0 = as fast as feedforward arrives)",
              unit="s", minimum=0.0, maximum=DAY),
        Param("wait_for_subscribers", 1, "start once `trial` has this many subscribers", minimum=0),
        Param("input_min", math.nan, "lower input saturation (NaN = the plant's limit)", allow_nan=True),
        Param("input_max", math.nan, "upper input saturation (NaN = the plant's limit)", allow_nan=True),
    ]
    if axis is not None:
        specs.append(Param("axis", axis, "murd axis: plant murd-<axis>", choices=("x", "y", "z")))
    if inkjet:
        specs += [
            Param("pulse_method", "", "DesignPulse method of the start-up pulse ('' = none)", choices=PULSE_METHODS),
            Param("pulse_preset", "khalate2012", "DesignPulse plant_preset"),
            Param("pulse_length", 0, "pulse samples (0 = the method's default)", minimum=0),
            Param("pulse_service", "/design_pulse", "DesignPulse service name"),
            Param("pulse_timeout", 120.0, "wait for the service and the design", unit="s", above=0.0, maximum=DAY),
        ]
    return specs


def input_limits(values: dict, plant_limits: tuple[float, float]) -> tuple[float, float]:
    """(input_min, input_max) with NaN replaced by the plant's limits; ParameterError unless min < max."""
    lo = plant_limits[0] if math.isnan(values["input_min"]) else values["input_min"]
    hi = plant_limits[1] if math.isnan(values["input_max"]) else values["input_max"]
    if not lo < hi:
        raise ParameterError(f"parameters input_min, input_max: the input limits ({lo:g}, {hi:g}) are empty; "
                             "expected input_min < input_max")
    return lo, hi


def check_pulse(values: dict, n: int) -> None:
    """ParameterError when the start-up pulse parameters cannot work for a trial of ``n`` samples."""
    if not values.get("pulse_method"):
        return
    if values["pulse_length"] > n:
        raise ParameterError(f"parameter pulse_length: {values['pulse_length']} samples, the trial has only {n}")
    for name in ("pulse_preset", "pulse_service"):
        if not values[name].strip():
            raise ParameterError(f"parameter {name}: expected a non-empty string with pulse_method set")
