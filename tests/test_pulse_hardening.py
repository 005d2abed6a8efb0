"""Issue 13 items 11-14 for the pulse service: size model before any work, time budget and memory limit
enforced in a worker process, field bounds, concurrency (quick answers while designs run, busy, no drops),
no retention of huge string fields, parameters with one-line errors; issue 16: progress in the server log."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
import pytest

from ilc_core.pulse import budget, cache
from ilc_core.pulse.request import PulseRequest, PulseRequestError, design_pulse
from ilc_nodes.graph import node_command, ros_args

WHITE_NOISE = np.random.default_rng(0).standard_normal(300)  # its order-40 ERA realisation is stable
WHITE_NOISE[0] = 0.0


def resolved(**fields):
    return PulseRequest(plant_preset="khalate2012", **fields).validate()


# ---- size model ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["nominal", "robust-common", "robust-pdlf"])
def test_white_noise_order_40_is_refused_before_any_work(method):
    """The red-team's 2.4 KB request (300 white-noise samples, reference_order 40) grew the server to 12.7 GB:
    now refused by the size model in well under a second, naming the field and what fits."""
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = design_pulse(PulseRequest(method=method, plant_preset="khalate2012", reference=WHITE_NOISE.tolist(),
                                    reference_order=40), cache=False)
    assert time.perf_counter() - t0 < 2.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 50_000  # [KiB]
    assert not out["success"] and out["message"].startswith(f"request too large: {method} with reference_order 40")
    assert "of the available memory" in out["message"] and "lower reference_order (at most" in out["message"]


def test_suggested_reference_order_fits_and_the_next_does_not():
    req = resolved(method="robust-pdlf", reference=WHITE_NOISE.tolist(), reference_order=40)
    with pytest.raises(budget.BudgetError) as info:
        budget.check(req, time_budget=60.0)
    best = int(info.value.args[0].split("at most ")[1].split()[0])
    import dataclasses

    budget.check(dataclasses.replace(req, reference_order=best), time_budget=60.0)  # fits
    with pytest.raises(budget.BudgetError):
        budget.check(dataclasses.replace(req, reference_order=best + 1), time_budget=60.0)


def test_grid_costs_in_chunks_equal_the_whole_batch():
    """design.grid_costs (chunks of budget.GRID_CHUNK, which bounds the grid's memory) gives the numbers of one
    batched h2.waveform_costs call over the whole grid."""
    from ilc_core.pulse.design import grid_costs, reference_for
    from ilc_core.pulse.grid import polytope_grid
    from ilc_core.pulse.h2 import waveform_costs
    from ilc_core.pulse.model import build_model

    req = resolved(method="nominal", reference_order=4)
    ref = reference_for(req)
    model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators, ref)
    grid = polytope_grid(req.vertex_numerators, req.vertex_denominators, req.grid_points)
    m1 = req.denominator.size
    A_g, B_g = model.plants(grid.coefficients[:, :m1], grid.coefficients[:, m1:])
    assert A_g.shape[0] > 2 * budget.GRID_CHUNK
    u = np.random.default_rng(0).standard_normal(60) * 0.1
    r = (model.A_R, model.B_R, model.C_R)
    np.testing.assert_allclose(grid_costs(u, r, A_g, B_g, model.C_S), waveform_costs(u, r, A_g, B_g, model.C_S),
                               rtol=1e-12)


def test_fir_1000_samples_within_the_memory_model():
    """Red team: FIR with pulse_length 1000 took 954 MB and 121 s. The model predicts the same order of
    magnitude, and with a 30 s time budget the request is refused at once, naming pulse_length."""
    est = budget.estimate(resolved(method="fir", pulse_length=1000))
    assert 0.5 * 954e6 < est.bytes < 3 * 954e6 and 40 < est.seconds < 400 and est.memory_field == "pulse_length"
    out = design_pulse(PulseRequest(method="fir", plant_preset="khalate2012", pulse_length=1000), cache=False,
                       time_budget=30.0)
    assert not out["success"] and "fir with pulse_length 1000 would take" in out["message"]
    assert "lower pulse_length (at most" in out["message"]


def _peak_rss_of_design(method: str, **fields) -> tuple[float, float]:
    """(peak RSS of a fresh process that ran the design, of the same process before it) [bytes]. The peak is
    the process's own VmHWM [kB]: ru_maxrss keeps the pytest parent's RSS across the fork and exec (a parent
    of 895 MB once made a 258 MB design's peak look like 895 MB)."""
    code = ("import json, sys\n"
            "import cvxpy\n"
            "from ilc_core.pulse.request import PulseRequest, design_pulse\n"
            "from ilc_core.pulse import design\n"
            "def hwm():\n"
            "    return int(next(l for l in open('/proc/self/status') if l.startswith('VmHWM:')).split()[1])\n"
            "base = hwm()\n"
            f"out = design_pulse(PulseRequest(method={method!r}, plant_preset='khalate2012', **{fields!r}), "
            "cache=False)\n"
            "print(json.dumps([out['success'], base, hwm()]))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    ok, base, peak = json.loads(res.stdout.strip().splitlines()[-1])
    assert ok, res.stderr
    return peak * 1024.0, base * 1024.0


@pytest.mark.parametrize("method, fields", [("nominal", {"reference_order": 12}),
                                            ("fir", {"pulse_length": 300})])
def test_predicted_peak_memory_against_a_measured_design(method, fields):
    """The size model against the peak RSS of a real design in a fresh process (factor 3 either way)."""
    peak, base = _peak_rss_of_design(method, **fields)
    predicted = budget.estimate(resolved(method=method, **fields)).bytes
    assert peak / 3 < predicted < 3 * peak, (predicted, peak, base)


def test_model_order_and_lengths_bounded_before_root_finding():
    """Red team: a denominator of order 2000 spent 104 s in root finding before any check."""
    den = np.r_[1.0, np.full(2000, 1e-4)].tolist()
    t0 = time.perf_counter()
    with pytest.raises(PulseRequestError, match="denominator has 2001 coefficients; channel order is at most 20"):
        PulseRequest(method="nominal", numerator=[0.0, 1.0], denominator=den, sample_time=1e-6).validate()
    with pytest.raises(PulseRequestError, match="reference has 100001 samples; at most 100000"):
        PulseRequest(method="nominal", plant_preset="khalate2012", reference=[0.0] * 100_001).validate()
    with pytest.raises(PulseRequestError, match="method has 1000000 characters; at most 64"):
        PulseRequest(method="x" * 1_000_000, plant_preset="khalate2012").validate()
    assert time.perf_counter() - t0 < 0.5


# ---- worker process --------------------------------------------------------------------------------------------

def sleeper(seconds, progress=None):
    progress("sleeping")
    time.sleep(seconds)
    return os.getpid()


def hog(megabytes, progress=None):
    block = np.ones(int(megabytes * 1e6 / 8))
    time.sleep(30)
    return float(block[0])


def test_worker_abandoned_past_its_time_budget():
    budget.warm_up()  # the forkserver's imports are not part of a design's time
    stages = []
    t0 = time.perf_counter()
    with pytest.raises(budget.BudgetError, match=r"design abandoned after 1 s \(time budget\)"):
        budget.run_bounded(sleeper, (30.0,), 1.0, 1e12, stages.append)
    assert time.perf_counter() - t0 < 5.0 and stages == ["sleeping"]
    assert budget.run_bounded(sleeper, (0.0,), 20.0, 1e12) != os.getpid()  # ran in another process


def test_worker_abandoned_past_its_memory_limit():
    budget.warm_up()
    t0 = time.perf_counter()
    with pytest.raises(budget.BudgetError, match="its memory reached .* more than the limit 200 MB"):
        budget.run_bounded(hog, (400.0,), 25.0, 200e6)
    assert time.perf_counter() - t0 < 20.0


def test_cache_pruned_oldest_first(tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    payload = {"waveform": [0.5] * 1000}
    size = len(json.dumps({**payload, "key": "k0"}))
    for i in range(5):
        cache.store(f"k{i}", payload, max_bytes=3.5 * size)
        os.utime(tmp_path / f"k{i}.json", (1000 + i, 1000 + i))
    assert sorted(p.stem for p in tmp_path.glob("*.json")) == ["k2", "k3", "k4"]
    assert cache.load("k4") is not None and cache.load("k0") is None


# ---- the live service ------------------------------------------------------------------------------------------

def start_server(procs, tmp_path, **params):
    log = open(tmp_path / "pulse_server.log", "w")
    procs.start(node_command("pulse_server") + ros_args("", params), stdout=log,
                env={**procs.env, "ILC_CACHE_DIR": str(tmp_path / "cache")})
    log.close()
    return tmp_path / "pulse_server.log"


def client(monitor, depth=100):
    from rclpy.qos import QoSProfile

    from ilc_msgs.srv import DesignPulse

    c = monitor.node.create_client(DesignPulse, "/design_pulse", qos_profile=QoSProfile(depth=depth))
    assert c.wait_for_service(timeout_sec=60)
    return c


def wait(future, timeout):
    deadline = time.monotonic() + timeout
    while not future.done():
        assert time.monotonic() < deadline, "no answer"
        time.sleep(0.01)
    return future.result()


def rss_of_server(procs) -> float:
    """RSS [bytes] of the pulse server: the Python process started by procs (its only child)."""
    return budget.rss(procs.procs[-1].pid)


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_quick_requests_answered_while_designs_run(procs, monitor, tmp_path):
    """Red team: 4 slow requests blocked every other request for 20 s. With 2 design workers, 4 slow designs:
    2 run, 2 are answered busy at once; an invalid request, a cache hit and a size refusal come within 2 s;
    the server log shows the designs' progress (issue 16)."""
    from ilc_msgs.srv import DesignPulse

    log = start_server(procs, tmp_path, workers=2, threads=2)
    c = client(monitor)
    cached_req = DesignPulse.Request(method="nominal", plant_preset="khalate2012", reference_order=2)
    assert wait(c.call_async(cached_req), 90).success  # primes the cache
    # fir designs of 600+ samples take ~6 s each here (robust-pdlf at orders 3-6 now ends in 0.5-1 s, too soon
    # to overlap the quick requests)
    slow = [c.call_async(DesignPulse.Request(method="fir", plant_preset="khalate2012", pulse_length=n))
            for n in (600, 610, 620, 630)]
    time.sleep(1.0)
    quick = {"invalid": DesignPulse.Request(method="nope", plant_preset="khalate2012"),
             "cached": cached_req,
             "too large": DesignPulse.Request(method="nominal", plant_preset="khalate2012", reference_order=40,
                                              reference=WHITE_NOISE.tolist())}
    answers = {}
    for name, req in quick.items():
        t0 = time.monotonic()
        answers[name] = wait(c.call_async(req), 10)
        assert time.monotonic() - t0 < 2.0, name
    assert sum(not f.done() for f in slow) >= 1, "the slow designs were still running"
    assert "unknown method 'nope'" in answers["invalid"].message and answers["cached"].cached
    assert answers["too large"].message.startswith("request too large")
    results = [wait(f, 150) for f in slow]
    busy = [r for r in results if r.message == "busy: 2 designs running, retry later"]
    assert len(busy) == 2 and all(r.success for r in results if r not in busy)
    pdlf = DesignPulse.Request(method="robust-pdlf", plant_preset="khalate2012", reference_order=3)
    assert wait(c.call_async(pdlf), 90).success  # its progress lines
    text = log.read_text()
    assert "started: robust-pdlf, predicted" in text and "synthesis solved (Theorem 2" in text
    assert "done in" in text


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_burst_of_25_requests_gets_25_answers(procs, monitor, tmp_path):
    """Red team: a burst of 25 lost 15 silently (service queue depth 10, every thread in a design)."""
    from ilc_msgs.srv import DesignPulse

    start_server(procs, tmp_path, workers=1, threads=1)
    c = client(monitor)
    design = DesignPulse.Request(method="robust-pdlf", plant_preset="khalate2012", reference_order=4)
    futures = [c.call_async(design)] + [c.call_async(DesignPulse.Request(method=f"bad{i}")) for i in range(12)] + \
        [c.call_async(design) for _ in range(12)]
    results = [wait(f, 100) for f in futures]
    assert len(results) == 25
    assert sum(r.message.startswith("invalid request: unknown method 'bad") for r in results) == 12
    assert sum(r.success or r.message.startswith("busy: 1 designs running") for r in results) == 13


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_megabyte_string_fields_refused_without_retention(procs, monitor, tmp_path):
    """Red team: memory grew ~1.7 MB per request carrying a 1 MB string field (the reason and the log line
    quoted it whole). Now the field is refused by its length, never echoed, and nothing is kept."""
    from ilc_msgs.srv import DesignPulse

    log = start_server(procs, tmp_path)
    c = client(monitor)
    huge = "m" * 1_000_000
    for _ in range(5):  # warm-up: DDS buffers for 1 MB samples
        wait(c.call_async(DesignPulse.Request(method=huge, plant_preset="khalate2012")), 30)
    before = rss_of_server(procs)
    for _ in range(20):
        r = wait(c.call_async(DesignPulse.Request(method=huge, plant_preset="khalate2012")), 30)
        assert r.message == "invalid request: method has 1000000 characters; at most 64 are accepted"
    growth = rss_of_server(procs) - before
    assert growth < 8e6, f"server grew {growth / 1e6:.1f} MB over 20 requests"
    assert log.stat().st_size < 100_000


@pytest.mark.ros
@pytest.mark.timeout(60)
@pytest.mark.parametrize("params, line", [
    ({"threads": 0}, "pulse_server: parameter threads: 0 is out of range (>= 1, <= 64)"),
    ({"workers": -2}, "pulse_server: parameter workers: -2 is out of range (>= 1, <= 64)"),
    ({"time_budget": "long"}, "pulse_server: parameter time_budget: expected a double, got str 'long'"),
    ({"thread": 3}, "pulse_server: unknown parameter thread for node pulse_server"),
])
def test_bad_parameters_end_start_up_with_one_line(procs, params, line):
    p = procs.start(node_command("pulse_server") + ros_args("", params), stderr=subprocess.PIPE,
                    stdout=subprocess.DEVNULL)
    _, err = p.communicate(timeout=45)
    assert p.returncode == 1 and err.strip().splitlines()[-1].startswith(line) and "Traceback" not in err
