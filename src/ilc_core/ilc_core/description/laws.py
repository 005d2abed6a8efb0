"""Every learning law on a user's LTI model: options, defaults derived from the model, ``build_law``.

``build_law(system, reference, law, options, input_limits, rate_limit)`` builds one of

==================  ==========================================================================  ===========
law                 what                                                                        model needs
==================  ==========================================================================  ===========
none                the same feedforward every trial                                            --
ptype               u+ = Q (u + gamma e(k+m)) (Bristow eq. 5, L = gamma), zero-phase Gaussian Q  --
pd                  u+ = Q (u + L_e e_hat), l_e = [kp + kd, -kd] (Bristow eq. 5, 8)              --
norm-optimal        NormOptimalLaw, Riccati-solved                                              no growth
constrained         ConstrainedNormOptimalLaw with the file's input and rate limits             no growth
gradient            GradientLaw (Spiegel eq. 4.47) on the FFT Toeplitz map of the model         no growth
ililc               IlilcLaw (Spiegel eq. 4.19) on the LTI stable inverse (eq. 4.38-4.42)       zeros off |z| = 1
stable-inversion    StableInversionLaw on the same inverse                                      zeros off |z| = 1
adaptive-q          AdaptiveQLaw (Bristow eq. 12-15), causal Q, eigenvalue certificate          stable
==================  ==========================================================================  ===========

"no growth" = no pole outside the unit circle, "stable" = all poles inside; the rules (and the
messages naming the poles or zeros) are those of ``ilc_core.lti.analysis.applicable_laws``.

Defaults from the model (every option can be given instead, ``LAW_OPTIONS`` lists them):

* ptype: gamma = half the largest monotone gain (``ptype_monotone``). When Re P(e^{j theta}) <= 0
  somewhere on the aligned plant no gain is monotone on the whole band: gamma is then designed on
  the band up to half the first frequency where Re P <= 0, and the widest zero-phase Gaussian Q
  (Bristow eq. 11, non-causal) with max_theta |Q (1 - g gamma P)| <= 0.999 for plant gain errors
  g in [0.5, 1.5] is chosen, so the error falls monotonically inside the Q band; the law's
  ``message`` says so.
* pd: the same design for L(theta) = kp (1 + rho (1 - e^{-j theta})), rho = kd / kp from a grid on
  [0, 2] (the derivative term may raise the high-frequency learning gain |L(pi)| to 5 |L(0)| at most,
  for noise): the widest monotone band, then the largest kp.
* norm-optimal, constrained: q_e = 1, r = 0, s = 0.01 max|P|^2 (the plant gain squared): the
  predicted error falls by |P|^2 / (|P|^2 + s) per trial wherever |P| > 0.1 max|P|.
* gradient: gamma = 1 / max|P|^2 (monotone for gain errors below 2x).
* adaptive-q: kp, kd as for pd; the bandwidth range of AdaptiveQConfig clipped to pi / T (and
  to the designed Q band when the plant is not monotone on the whole band).

Options are refused (LawError) when unknown for the law (the known ones are listed) or not of
their kind (numbers: finite and not booleans; integers; certificate names).
"""

from __future__ import annotations

import math

import numpy as np

from ilc_core.inversion import LtiStableInverse
from ilc_core.law import Law, LawError, as_trial_vector
from ilc_core.laws.adaptive_q import CERTIFICATES, AdaptiveQConfig, AdaptiveQLaw
from ilc_core.laws.constrained import ConstrainedNormOptimalLaw
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.none import NoLearningLaw
from ilc_core.laws.norm_optimal import NormOptimalLaw
from ilc_core.laws.pd import PDTypeLaw
from ilc_core.laws.stable_inversion import StableInversionLaw
from ilc_core.lifted import LiftedLTI
from ilc_core.lifted.toeplitz_map import ToeplitzLiftedMap
from ilc_core.lti import DiscreteLTI, applicable_laws, ptype_monotone
from ilc_core.qfilter import TimeVaryingQ, default_width, gaussian_taps

Q_MARGIN = 0.999  # designed Q: max_theta |Q (1 - g L P)| at most this ...
GAIN_RANGE = (0.5, 1.5)  # ... for every true/model gain ratio g in this range
MIN_GRID = 4096   # fewest FFT points of the design grid over [0, 2 pi)
KD_RATIOS = np.r_[0.0, np.geomspace(0.05, 2.0, 11)]  # rho = kd / kp tried by the pd design: |L(pi)| <= 5 |L(0)|
WEIGHT_CHANGE_FRACTION = 1e-2  # default s = this * q_e * max|P|^2

_Q_HELP = ("bandwidth of the zero-phase Gaussian Q filter (Bristow eq. 11) [Hz]; 0 = no Q; default 0 when "
           "the law is monotone on the whole band, else the widest Q keeping max|Q (1 - L P)| < 1")
_WEIGHT_HELP = {
    "weight_error": "q_e, weight of the predicted error ||e||^2 [1 / output unit^2]; default 1",
    "weight_input": "r, weight of ||u||^2 [1 / input unit^2]; default 0",
    "weight_change": "s, weight of ||u - u_j||^2 [1 / input unit^2]; default 0.01 q_e max|P(e^{j theta})|^2",
}
_ADAPTIVE_HELP = {
    "omega0_hz": "initial bandwidth Omega_0 [Hz]; default 5 Hz (clipped to the Q range)",
    "omega_min_hz": "lowest bandwidth [Hz]; default 5 Hz (clipped to the Q range)",
    "omega_max_hz": "highest bandwidth [Hz]; default 100 Hz clipped to Nyquist and to the designed Q band",
    "omega0": "initial bandwidth Omega_0 [rad/s] (instead of omega0_hz)",
    "omega_min": "lowest bandwidth [rad/s] (instead of omega_min_hz)",
    "omega_max": "highest bandwidth [rad/s] (instead of omega_max_hz)",
    "width": "Q taps per side M [samples]; default ceil(4 sqrt(ln 4) / (T max(omega_min, omega0 / 2)))",
    "dwell": "trials between Q switches [trials]; default 15",
    "level": "level c of eq. 13 [output unit^2]; default: level_fraction of the first adapted error's WVD",
    "level_fraction": "c as a fraction of max W of the first adapted error [-]; default 0.05",
    "sten_half_width": "N_S of eq. 14 [samples]; default 40",
    "smoothing_time": "standard deviation of the bandwidth smoothing L(q) [s]; default 0.02",
    "pseudo_half_width": "pseudo-WVD lag half-width [samples]; default none (literal WVD)",
    "sign_at_zero": "sgn(0) in eq. 15 [-]; default -1",
    "certificate": "switch certificate: none | eigenvalue | direct | lyapunov; default eigenvalue",
}
LAW_OPTIONS: dict[str, dict[str, str]] = {
    "none": {},
    "ptype": {"gain": "learning gain gamma [input unit / output unit]; default half the largest monotone gain",
              "q_hz": _Q_HELP},
    "pd": {"kp": "proportional learning gain [input unit / output unit]; default from the monotone design",
           "kd": "gain on the per-sample error difference [input unit / output unit]; default from the design",
           "q_hz": _Q_HELP},
    "norm-optimal": dict(_WEIGHT_HELP),
    "constrained": {**_WEIGHT_HELP,
                    "tolerance": "QP gap / feasibility tolerance on the scaled problem [-]; default 1e-10"},
    "gradient": {"gamma": "step size [input unit^2 / output unit^2]; default 1 / max|P(e^{j theta})|^2"},
    "ililc": {},
    "stable-inversion": {},
    "adaptive-q": {"kp": "proportional learning gain [input unit / output unit]; default as for pd",
                   "kd": "per-sample difference gain [input unit / output unit]; default as for pd",
                   **_ADAPTIVE_HELP},
}
_INTEGER = {"width", "dwell", "sten_half_width", "pseudo_half_width"}
_NULLABLE = {"width", "level", "pseudo_half_width"}


def build_law(system: DiscreteLTI, reference, law: str, options: dict | None = None,
              input_limits=(-math.inf, math.inf), rate_limit: float | None = None) -> Law:
    """The law ``law`` on the model ``system`` for the trial reference ``reference``.

    Parameters
    ----------
    system : DiscreteLTI
        The learner's model.
    reference : array_like
        r(0..N-1) [output units].
    law : str
        One of ``LAW_OPTIONS``.
    options : dict, optional
        Law options (``LAW_OPTIONS[law]``); values as numbers (JSON-decoded CLI values work).
    input_limits : (float, float)
        (lo, hi) [input units], used by "constrained".
    rate_limit : float, optional
        Largest |u(k+1) - u(k)| [input units per sample], used by "constrained".

    Raises
    ------
    LawError
        Unknown law or option, bad option value, or a model the law does not apply to.
    """
    if law not in LAW_OPTIONS:
        raise LawError(f"unknown law {law!r}; choose one of {', '.join(LAW_OPTIONS)}")
    reference = as_trial_vector("reference", reference)
    opts = parse_options(law, options)
    reason = applicable_laws(system, reference.size).reasons.get(law)
    if reason:
        raise LawError(f"law {law!r} does not apply to this model: {reason}")
    if law == "none":
        return NoLearningLaw(reference)
    if law in ("ililc", "stable-inversion"):
        return _inversion_law(system, reference, law)
    builders = {"ptype": _ptype, "pd": _pd, "adaptive-q": _adaptive_q, "norm-optimal": _norm_optimal,
                "constrained": _constrained, "gradient": _gradient}
    return builders[law](system, system.lifted(reference.size), reference, opts, input_limits, rate_limit)


def parse_options(law: str, options: dict | None) -> dict:
    """The options of ``law`` checked by name and kind (LawError naming the key otherwise)."""
    options = dict(options or {})
    known = LAW_OPTIONS[law]
    unknown = sorted(set(options) - set(known))
    if unknown:
        listed = ", ".join(known) if known else "none"
        raise LawError(f"unknown option(s) {', '.join(map(repr, unknown))} for law {law!r}; known options: {listed}")
    return {key: _option_value(law, key, value) for key, value in options.items()}


def _option_value(law: str, key: str, value):
    if key == "certificate":
        if value is not None and value not in CERTIFICATES:
            raise LawError(f"law {law!r} option 'certificate' must be one of {', '.join(CERTIFICATES)}, got {value!r}")
        return value
    if value is None and key in _NULLABLE:
        return None
    kind = "an integer" if key in _INTEGER else "a finite number"
    try:
        if isinstance(value, bool | np.bool_):
            raise TypeError
        number = float(value)
    except (TypeError, ValueError):
        raise LawError(f"law {law!r} option {key!r} must be {kind}, got {value!r}") from None
    if not math.isfinite(number) or (key in _INTEGER and not number.is_integer()):
        raise LawError(f"law {law!r} option {key!r} must be {kind}, got {value!r}")
    return int(number) if key in _INTEGER else number


# --- frequency-domain design (aligned plant, the ptype_monotone grid) ------------------------------
class _Design:
    """Monotone design of L(theta) = kp + kd (1 - e^{-j theta}) and a zero-phase Q on the aligned plant.

    The condition is max_theta |Q(theta) (1 - L P(theta))| < 1 (Bristow extraction section 2.3 with the
    zero-phase Q of eq. 11): as in ilc_core.lti.analysis it bounds ||Q (I - L P)||_2, so the input of
    eq. 5 converges monotonically to its fixed point (and with Q = I the error to zero).
    """

    def __init__(self, lifted: LiftedLTI):
        self.lifted, self.sample_time = lifted, lifted.sample_time
        self.size = max(MIN_GRID, 1 << math.ceil(math.log2(8 * lifted.markov.size)))
        self.P = np.fft.rfft(lifted.markov, self.size)  # aligned P_N(e^{j theta_k})
        self.theta = 2.0 * np.pi * np.arange(self.P.size) / self.size

    def hz(self, theta: float) -> float:
        return theta / (2 * math.pi * self.sample_time)

    def symbol(self, kp: float, kd: float) -> np.ndarray:
        return kp + kd * (1.0 - np.exp(-1j * self.theta))  # eq. 8: l_e = [kp + kd, -kd]

    def edge(self, kp: float, kd: float) -> float:
        """pi when Re(L P) > 0 at every theta, else half the first theta where Re(L P) <= 0 [rad/sample]."""
        bad = np.flatnonzero((self.symbol(kp, kd) * self.P).real <= 0)
        return math.pi if bad.size == 0 else 0.5 * float(self.theta[bad[0]])

    def largest_gain(self, kd_ratio: float) -> tuple[float, float]:
        """(band edge, largest monotone kp on it) for kd = kd_ratio kp, the sign of kp that of Re P(1)."""
        sign = 1.0 if self.P[0].real >= 0 else -1.0
        edge = self.edge(sign, sign * kd_ratio)
        if edge == 0.0:
            return 0.0, 0.0
        LP = (self.symbol(sign, sign * kd_ratio) * self.P)[self.theta <= edge]
        return edge, sign * float(np.min(2.0 * LP.real / np.abs(LP) ** 2))  # |1 - kp L P| < 1 below this

    def q_symbol(self, q_hz: float) -> np.ndarray:
        """Q(e^{j theta}) of the interior rows of the non-causal Gaussian Q at q_hz (real: zero phase)."""
        if q_hz <= 0:
            return np.ones(self.theta.size)
        omega = 2 * math.pi * q_hz
        width = default_width(self.sample_time, omega)
        taps = gaussian_taps(omega, self.sample_time, width, causal=False)[0]  # lags -M..M
        ratio = 1 << max(0, math.ceil(math.log2((2 * width + 1) / self.size)))  # wide kernels: a finer grid
        circular = np.zeros(ratio * self.size)
        circular[: width + 1] = taps[width:]
        circular[circular.size - width:] = taps[:width]
        return np.fft.rfft(circular)[::ratio].real  # at the design grid theta_k

    def bound(self, kp: float, kd: float, q_hz: float) -> float:
        """max over theta and over plant gains g in GAIN_RANGE of |Q (1 - g L P)|: below 1 means a monotone
        contraction for every such gain (|.| is convex in g, so the range's ends suffice)."""
        LP, q = self.symbol(kp, kd) * self.P, self.q_symbol(q_hz)
        return max(float(np.max(np.abs(q * (1.0 - g * LP)))) for g in GAIN_RANGE)

    def widest_q(self, kp: float, kd: float, law: str) -> float:
        """The largest Q bandwidth [Hz] with bound <= Q_MARGIN, searched between the lowest bandwidth whose
        kernel fits in the trial and Nyquist (bisection on a log scale)."""
        lowest = 4.0 * math.sqrt(math.log(4.0)) / (2 * math.pi * self.sample_time * self.lifted.n_samples)
        if self.bound(kp, kd, lowest) > Q_MARGIN:
            raise LawError(f"law {law!r}: no Q bandwidth down to {lowest:.4g} Hz keeps kp = {kp:.6g}, kd = {kd:.6g} "
                           f"monotone on this model; give the gains and q_hz explicitly")
        lo, hi = lowest, self.hz(math.pi)
        if self.bound(kp, kd, hi) <= Q_MARGIN:
            return hi
        for _ in range(40):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if self.bound(kp, kd, mid) <= Q_MARGIN else (lo, mid)
        return lo


def _gains(design: _Design, law: str, opts: dict, ratios) -> tuple[float, float, str]:
    """(kp, kd, text): the options where given, else the monotone design (widest band, then largest kp)."""
    best = max((design.largest_gain(rho) + (rho,) for rho in ratios), key=lambda c: (c[0], abs(c[1])))
    edge, gain, rho = best
    if edge == 0.0 and not ("kp" in opts and "kd" in opts):
        raise LawError(f"law {law!r}: Re L P <= 0 at zero frequency on this model (DC gain {design.P[0].real:.6g}): "
                       f"no monotone default; give the gains explicitly")
    kp = opts.get("kp", gain / 2.0)
    kd = opts.get("kd", rho * kp)
    edge = design.edge(kp, kd)
    if edge >= math.pi:
        return kp, kd, "monotone on the whole band"
    return kp, kd, f"not monotone on the whole band (Re L P <= 0 from {design.hz(2 * edge):.4g} Hz)"


def _learning_q(design: _Design, law: str, opts: dict, ratios):
    """(kp, kd, Q bandwidth [Hz] (0: no Q), message) of ptype / pd / adaptive-q, defaults from the design."""
    kp, kd, text = _gains(design, law, opts, ratios)
    if "q_hz" in opts:
        q_hz = opts["q_hz"]
        if q_hz < 0:
            raise LawError(f"law {law!r} option 'q_hz' must be >= 0 [Hz], got {q_hz}")
    else:
        q_hz = 0.0 if design.edge(kp, kd) >= math.pi else design.widest_q(kp, kd, law)
    bound = design.bound(kp, kd, q_hz)
    where = "without Q" if q_hz <= 0 else f"inside the Q band (zero-phase Gaussian Q at {q_hz:.4g} Hz)"
    verdict = "monotone" if bound < 1 else "NOT monotone for every such gain error (check the gains)"
    gains = f"gain = {kp:.6g}" if law == "ptype" else f"kp = {kp:.6g}, kd = {kd:.6g}"
    message = (f"{law}: {gains}; {text}; max|Q (1 - g L P)| = {bound:.4g} for gain errors g in {GAIN_RANGE}: "
               f"{verdict} {where}")
    return kp, kd, q_hz, message


def _zero_phase_q(q_hz: float, lifted: LiftedLTI) -> TimeVaryingQ | None:
    """The constant-bandwidth non-causal Gaussian Q (Bristow eq. 11) at q_hz; None for 0 (Q = I)."""
    if q_hz <= 0:
        return None
    omega = 2 * math.pi * q_hz
    width = default_width(lifted.sample_time, omega)
    return TimeVaryingQ(omega, lifted.sample_time, width, causal=False, n_samples=lifted.n_samples)


class FilteredPTypeLaw(PDTypeLaw):
    """P-type ILC u+ = Q (u + gamma e(k + m)): the PD law (Bristow eq. 5, 8) with kd = 0, so the
    relative-degree shift is the lifted model's (``LiftedLTI.align``) and Assumption 1 is checked."""

    name = "ptype"

    def __init__(self, reference, model: LiftedLTI, gain: float, qfilter: TimeVaryingQ | None = None):
        super().__init__(reference, model, gain, 0.0, qfilter)


# --- the builders ----------------------------------------------------------------------------------
def _ptype(system, lifted, reference, opts, *_):
    gains = {"kp": opts["gain"]} if "gain" in opts else {}
    if not gains:
        recommended = ptype_monotone(system, reference.size)["gamma_recommended"]  # monotone on the whole band
        gains = {} if recommended is None else {"kp": recommended}
    q_opts = {"q_hz": opts["q_hz"]} if "q_hz" in opts else {}
    kp, _, q_hz, message = _learning_q(_Design(lifted), "ptype", {**gains, "kd": 0.0, **q_opts}, [0.0])
    law = _checked("ptype", message, lambda: FilteredPTypeLaw(reference, lifted, kp, _zero_phase_q(q_hz, lifted)))
    law.message = message
    return law


def _pd(system, lifted, reference, opts, *_):
    kp, kd, q_hz, message = _learning_q(_Design(lifted), "pd", opts, KD_RATIOS)
    law = _checked("pd", message, lambda: PDTypeLaw(reference, lifted, kp, kd, _zero_phase_q(q_hz, lifted)))
    law.message = message
    return law


def _adaptive_q(system, lifted, reference, opts, *_):
    design = _Design(lifted)
    gains = {k: v for k, v in opts.items() if k in ("kp", "kd")}
    kp, kd, q_hz, text = _learning_q(design, "adaptive-q", gains, KD_RATIOS)
    nyquist = math.pi / lifted.sample_time
    top = nyquist if q_hz <= 0 else min(2 * math.pi * q_hz, nyquist)
    config = _adaptive_config({k: v for k, v in opts.items() if k not in gains}, top)
    law = _checked("adaptive-q", text, lambda: AdaptiveQLaw(reference, lifted, kp, kd, config))
    law.message = f"{text}; adaptive Q bandwidth {config.omega_min:.6g}..{config.omega_max:.6g} rad/s"
    return law


def _checked(law: str, design: str, build):
    """build() with a LawError of the PD law (e.g. its Assumption 1) prefixed by the design that chose the gains."""
    try:
        return build()
    except LawError as exc:
        raise LawError(f"{exc} [{design}]") from None


def _adaptive_config(opts: dict, top: float) -> AdaptiveQConfig:
    """AdaptiveQConfig (causal) from the options, the bandwidth defaults clipped to ``top`` [rad/s]."""
    for name in ("omega0", "omega_min", "omega_max"):
        if name in opts and f"{name}_hz" in opts:
            raise LawError(f"law 'adaptive-q': give {name} [rad/s] or {name}_hz [Hz], not both")
    given = {key.removesuffix("_hz") for key in opts}
    base = AdaptiveQConfig()
    defaults = {"omega_max": min(base.omega_max, top)}
    defaults.update({name: min(getattr(base, name), defaults["omega_max"]) for name in ("omega0", "omega_min")})
    return AdaptiveQConfig.from_options({**{k: v for k, v in defaults.items() if k not in given}, **opts,
                                         "causal": True})


def _peak_gain(column: np.ndarray) -> float:
    """max_theta |P(e^{j theta})| of the lifted plant's aligned Markov parameters (FFT on 2N points)."""
    return float(np.max(np.abs(np.fft.rfft(column, 2 * column.size))))


def _weights(lifted: LiftedLTI, opts: dict) -> tuple[float, float, float]:
    """(q_e, r, s) from the options; default s = 0.01 q_e max|P|^2."""
    qe = opts.get("weight_error", 1.0)
    default_s = WEIGHT_CHANGE_FRACTION * qe * _peak_gain(lifted.markov) ** 2
    return qe, opts.get("weight_input", 0.0), opts.get("weight_change", default_s)


def _norm_optimal(system, lifted, reference, opts, *_):
    return NormOptimalLaw(reference, lifted, *_weights(lifted, opts))


def _constrained(system, lifted, reference, opts, input_limits, rate_limit):
    extra = {"tolerance": opts["tolerance"]} if "tolerance" in opts else {}
    return ConstrainedNormOptimalLaw(reference, lifted, *_weights(lifted, opts), input_limits=input_limits,
                                     rate_limit=rate_limit, **extra)


def _gradient(system, lifted, reference, opts, *_):
    model = ToeplitzLiftedMap(lifted)
    return GradientLaw(reference, model, opts.get("gamma", 1.0 / _peak_gain(model.column) ** 2))  # eq. 4.47


def _inversion_law(system: DiscreteLTI, reference, law: str) -> Law:
    try:
        inverse = LtiStableInverse(system.A, system.B, system.C, reference.size, D=system.D)
    except LawError as exc:
        raise LawError(f"law {law!r}: no stable inverse of this model: {exc}") from None
    return IlilcLaw(reference, inverse) if law == "ililc" else StableInversionLaw(reference, inverse)
