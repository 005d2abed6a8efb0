"""The budget of one pulse design: a size model checked before any work, and a worker process that enforces it.

Size model (``estimate``): from the channel order m, the vertex count V, the reference order n_R, the number
of reference samples L, the pulse length K and the method, the sizes of the matrices the design builds give
the predicted peak memory [bytes] and a rough time [s]. The terms (n = m + n_R, the filter order, eq. 11):

* grid costs (h2.waveform_costs, evaluated in chunks of GRID_CHUNK models): per model the Kronecker system of
  X = A_R X A_S^T + Q, (m n_R)^2 doubles, and the Gramian system (m^2)^2 doubles, about 3 copies each;
* SDP (Lemma 1, Theorem 1, Theorem 2 and the analysis LMIs of the certificate): per PSD block of order
  4n + 1 the interior-point method keeps 3 dense (4n+1)^2 x m_k arrays over the block's m_k variables, plus
  the Schur matrices; the variable counts are those of lmi_common.py / lmi_pdlf.py / analysis.py;
* FIR: per design model a dense K x K cost matrix, its square root and the solver's copies (~100 bytes per
  entry, measured: 954 MB at K = 1000).

Time: flop counts of the same terms at FLOPS (effective, single-threaded BLAS on a shared core), and the FIR
solve as FIR_SECONDS_PER_K3 K^3 (121 s at K = 1000, measured). Both are rough (a factor ~3 either way); they
decide only whether a request is refused up front. The worker (``run_bounded``) enforces the budget at run
time: a design past its time budget or its memory limit is terminated and answered with a clear error.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

GRID_POINTS_MAX = 101 * 101     # upper bound of the masked box grid (grid.py), plus edges and vertices below
GRID_CHUNK = 500                # grid models per batched cost evaluation (design.py)
FLOPS = 1e10                    # effective flop rate of the dense SDP work [1/s] (rough)
GRID_FLOPS = 1e9                # effective rate of the batched small solves of the grid [1/s] (rough)
FIR_BYTES_PER_ENTRY = 100       # [bytes] per K x K entry and design model (measured 954 MB at K = 1000)
FIR_SECONDS_PER_K3 = 1.2e-7     # [s] FIR minimax solve (measured 121 s at K = 1000)
FIR_MODELS = 8                  # exchange rounds added to the vertices (design.FIR_ROUNDS)
IPM_ITERATIONS = 30
BASELINE_BYTES = 150e6          # [bytes] a design process with numpy, scipy and cvxpy imported
BASELINE_SECONDS = 0.5          # [s] set-up, ERA, certificate bookkeeping
DEFAULT_MEMORY_FRACTION = 0.25  # of the available memory, per design


class BudgetError(ValueError):
    """A request refused by the size model, or a design abandoned past its budget; the message says why."""


@dataclass(frozen=True)
class Estimate:
    """Predicted peak memory and time of one design and the request field that drives each."""

    bytes: float              # [bytes] peak, including the design process itself (BASELINE_BYTES)
    seconds: float            # [s] rough wall time
    memory_field: str         # request field of the largest memory term
    time_field: str           # request field of the largest time term
    terms: dict               # term name -> (bytes, seconds)

    def describe(self) -> str:
        return f"~{_size(self.bytes)}, ~{self.seconds:.3g} s"


def _grid_models(vertices: int) -> int:
    """Upper bound of the uncertainty grid's size (grid.py: box or Dirichlet points, edge points, vertices)."""
    return vertices + GRID_POINTS_MAX + vertices * (vertices - 1) // 2 * 99


def _grid_term(m: int, n_r: int, vertices: int, length: int) -> tuple[float, float]:
    models = _grid_models(vertices)
    chunk = min(models, GRID_CHUNK)
    per_model = (m * n_r) ** 2 + m ** 4
    memory = 3 * 8 * chunk * per_model + 16 * 3 * models * m
    flops = models * (2 * ((m * n_r) ** 3 + m ** 6) + 8 * m * length) + 2 * length * length
    return memory, flops / GRID_FLOPS


def _sdp_blocks(method: str, n: int, vertices: int) -> list[tuple[int, int, int, int]]:
    """(blocks, order, shared variables, private variables per block) of the synthesis and the analysis LMIs."""
    order = 4 * n + 1
    blocks = 1 if method == "nominal" else vertices
    if method == "robust-pdlf":   # lmi_pdlf: L11, L12, L22, Z11, L13, L31, L32, Z12, Z21, L33, Z22; P_i per vertex
        synthesis = (blocks, order, 4 * n * n + 5 * n + 2, n * (2 * n + 1))
    else:                         # lmi_common: Q, Z, At_F, B_F, Ct_F, D_F (W only in a linear row)
        synthesis = (blocks, order, 2 * n * n + 3 * n + 1, 0)
    n_e = 2 * n                   # analysis.py: error system of filter, plant and reference; full slack L
    analysis = (blocks, 2 * n_e + 1, n_e * n_e + 2 * n_e + 1, n_e * (n_e + 1) // 2)
    return [synthesis, analysis]


def _sdp_term(method: str, n: int, vertices: int) -> tuple[float, float]:
    memory, seconds = 0.0, 0.0
    for blocks, order, shared, private in _sdp_blocks(method, n, vertices):
        per_block = shared + private
        arrays = blocks * 3 * order * order * per_block * 8
        schur = (shared * shared + blocks * (private * private + private * shared)) * 8
        memory = max(memory, arrays + schur)
        flops = blocks * (2 * order ** 3 * per_block + 16 * n * per_block ** 2) + shared ** 3 / 3 \
            + blocks * private ** 3 / 3
        seconds += IPM_ITERATIONS * flops / FLOPS
    return memory, seconds


def _fir_term(length: int, vertices: int) -> tuple[float, float]:
    models = vertices + FIR_MODELS
    return FIR_BYTES_PER_ENTRY * models * length * length, FIR_SECONDS_PER_K3 * length ** 3


def estimate(req) -> Estimate:
    """The size model of a ResolvedRequest (request.resolve); module doc."""
    m = req.denominator.size - 1
    vertices = req.vertex_denominators.shape[0]
    samples = req.reference.size if req.reference is not None else int(req.surrogate["horizon"])
    terms = {"grid": _grid_term(m, req.reference_order, vertices, req.pulse_length),
             "samples": (8.0 * (vertices + 1) * samples, 2e-6 * samples)}
    if req.method == "fir":
        terms["fir"] = _fir_term(req.pulse_length, vertices)
    else:
        terms["sdp"] = _sdp_term(req.method, m + req.reference_order, vertices)
    fields = {"grid": "reference_order", "sdp": "reference_order", "fir": "pulse_length", "samples": "reference"}
    memory_term = max(terms, key=lambda k: terms[k][0])
    time_term = max(terms, key=lambda k: terms[k][1])
    peak = BASELINE_BYTES + max(v[0] for v in terms.values())
    seconds = BASELINE_SECONDS + sum(v[1] for v in terms.values())
    return Estimate(peak, seconds, fields[memory_term], fields[time_term], terms)


def available_memory() -> float:
    """[bytes] MemAvailable of /proc/meminfo, or less if a cgroup (v2) limit leaves less."""
    available = math.inf
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    available = float(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as fh:
            limit = fh.read().strip()
        with open("/sys/fs/cgroup/memory.current", encoding="ascii") as fh:
            current = float(fh.read().strip())
        if limit != "max":
            available = min(available, float(limit) - current)
    except (OSError, ValueError):
        pass
    return available if math.isfinite(available) else 4e9


def memory_limit(fraction: float = DEFAULT_MEMORY_FRACTION) -> float:
    """[bytes] what one design may use: ``fraction`` of the memory available now."""
    return fraction * available_memory()


def check(req, time_budget: float | None = None, fraction: float = DEFAULT_MEMORY_FRACTION) -> Estimate:
    """The Estimate of ``req``; BudgetError naming the field when it exceeds the memory limit or ``time_budget``."""
    est = estimate(req)
    limit = memory_limit(fraction)

    def fits(e: Estimate) -> bool:
        return e.bytes <= limit and (time_budget is None or e.seconds <= time_budget)

    if est.bytes > limit:
        raise BudgetError(_refusal(req, f"needs {_size(est.bytes)} of memory, more than the limit {_size(limit)} "
                                        f"({fraction:.0%} of the available memory)", est.memory_field, fits))
    if not fits(est):
        raise BudgetError(_refusal(req, f"would take ~{est.seconds:.3g} s, more than the time budget "
                                        f"{time_budget:g} s", est.time_field, fits))
    return est


def _refusal(req, what: str, field: str, fits: Callable[[Estimate], bool]) -> str:
    value = {"reference_order": req.reference_order, "pulse_length": req.pulse_length,
             "reference": req.reference.size if req.reference is not None else 0}[field]
    text = f"request too large: {req.method} with {field} {value} {what}"
    if field in ("reference_order", "pulse_length"):
        best = _largest_fitting(req, field, value, fits)
        text += f"; lower {field} (at most {best} fits)" if best else f"; no {field} fits"
    return text


def _largest_fitting(req, field: str, value: int, fits: Callable[[Estimate], bool]) -> int:
    """The largest value of ``field`` below ``value`` whose estimate fits (bisection; the model is monotone)."""
    lo, hi = 0, value
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if fits(estimate(dataclasses.replace(req, **{field: mid}))):
            lo = mid
        else:
            hi = mid
    return lo


def _size(n: float) -> str:
    return f"{n / 1e9:.3g} GB" if n >= 1e9 else f"{n / 1e6:.3g} MB"


# ---- the worker process ---------------------------------------------------------------------------------------

PRELOAD = ("numpy", "scipy.linalg", "cvxpy", "ilc_core.pulse.request", "ilc_core.pulse.design", "ilc_core.pulse.sdp",
           "ilc_core.pulse.analysis", "ilc_core.pulse.lmi_common", "ilc_core.pulse.lmi_pdlf", "ilc_core.pulse.fir")
_context = None


def worker_context():
    """The forkserver context (started once, modules preloaded): a design process forks from a clean server,
    never from a process with ROS threads, and starts in milliseconds."""
    global _context
    if _context is None:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(PRELOAD))
        _context = ctx
    return _context


def _worker(send, fn, args) -> None:
    try:
        result = fn(*args, progress=lambda text: send.send(("stage", text)))
        send.send(("result", result))
    except BaseException as exc:  # reported to the parent; the process ends here anyway
        send.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        send.close()


def rss(pid: int) -> float:
    """[bytes] resident set size of process ``pid`` (0 if gone)."""
    try:
        with open(f"/proc/{pid}/statm", encoding="ascii") as fh:
            return float(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0.0


def run_bounded(fn, args: tuple, seconds: float, memory: float, progress: Callable[[str], None] | None = None,
                poll: float = 0.1):
    """``fn(*args, progress=...)`` in a worker process; its return value.

    BudgetError when it runs past ``seconds`` or its resident memory passes ``memory`` [bytes] (the process is
    terminated), or when it ends without an answer; RuntimeError("Type: message") for an exception in ``fn``.
    ``progress(text)`` receives the stages ``fn`` reports."""
    ctx = worker_context()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_worker, args=(send, fn, args), daemon=True)
    proc.start()
    send.close()
    deadline, peak = time.monotonic() + seconds, 0.0
    try:
        while True:
            if recv.poll(poll):
                try:
                    kind, value = recv.recv()
                except EOFError:
                    proc.join(1.0)
                    raise BudgetError(f"the design process ended without an answer (exit code {proc.exitcode}, "
                                      f"peak memory ~{_size(peak)})") from None
                if kind == "stage":
                    if progress is not None:
                        progress(value)
                    continue
                if kind == "error":
                    raise RuntimeError(value)
                return value
            peak = max(peak, rss(proc.pid))
            if peak > memory:
                raise BudgetError(f"design abandoned: its memory reached {_size(peak)}, more than the limit "
                                  f"{_size(memory)}")
            if time.monotonic() > deadline:
                raise BudgetError(f"design abandoned after {seconds:g} s (time budget); lower reference_order or "
                                  "pulse_length, or raise the time budget")
    finally:
        recv.close()
        if proc.is_alive():
            proc.terminate()
            proc.join(2.0)
            if proc.is_alive():
                proc.kill()
                proc.join()


def _ready(progress=None) -> str:
    return "ready"


def warm_up(seconds: float = 60.0) -> None:
    """Start the forkserver (importing PRELOAD once) and run one empty worker, so the first design does not
    wait for it."""
    run_bounded(_ready, (), seconds, math.inf)
