"""Monte Carlo studies (issue 14 part 3): the study file, seeded tasks, eq. 4.60 statistics, the result table,
`ilc study` on a local Dask cluster of 2 workers (determinism, resume), an engine that does not answer, and a
worker killed mid-study (its tasks rerun elsewhere, nothing counted twice)."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import time

import numpy as np
import pytest
import yaml
from conftest import wait_for

from ilc_core.study.aggregate import first_converged_trial, pooled, summarise, task_statistics
from ilc_core.study.results import FIELDS, ResultsError, append_row, open_table, read_rows
from ilc_core.study.spec import SpecError, load_spec, parse_spec
from ilc_core.study.tasks import task_list

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ILC = os.path.join(ROOT, "ilc")
SMALL = {"name": "small", "plant": "cart-pendulum", "laws": {"ililc": {}, "gradient": {"gamma": 1.1}},
         "trials": 10, "tolerance": 5e-4, "model_error": {"range": [0.0, 0.1], "bins": 2, "models_per_bin": 3}}
TIMING = ("wall_s", "update_s")  # the only columns that depend on where a task ran


def write_spec(tmp_path, data, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def without_timing(row):
    return {k: v for k, v in row.items() if k not in TIMING}


def same_row(a, b):
    """Equal rows apart from timing; NaN equals NaN (a run that did not converge has no rate)."""
    a, b = without_timing(a), without_timing(b)
    return a.keys() == b.keys() and all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
                                        for x, y in ((a[k], b[k]) for k in a))


# --- the study file -------------------------------------------------------------------------------------------

def test_spec_parses_the_table_4_2_example():
    spec = load_spec(os.path.join(ROOT, "examples/studies/table_4_2.yaml"))
    assert spec.plant == "cart-pendulum" and spec.law_names == ("ililc", "gradient")
    assert (spec.bins, spec.models_per_bin, spec.trials, spec.tolerance) == (20, 50, 50, 5e-4)
    assert spec.error_range == (0.0, 0.1) and spec.laws[1][1] == {"gamma": 1.1}
    assert len(task_list(spec)) == 2000  # 20 x 50 truth models x 2 laws


def test_every_example_study_is_runnable():
    from sim_plants.study.engine import check_study

    folder = os.path.join(ROOT, "examples/studies")
    names = sorted(f for f in os.listdir(folder) if f.endswith(".yaml"))
    assert "table_4_2.yaml" in names
    for name in names:
        check_study(load_spec(os.path.join(folder, name)))  # plant, laws and options exist


@pytest.mark.parametrize("change, key", [
    ({"bins_per_model": 3}, "bins_per_model"),                          # unknown top-level key
    ({"model_error": {"range": [0, 0.1], "bins": 2, "models": 3}}, "model_error.models"),   # unknown nested key
    ({"trials": 1}, "trials"),
    ({"tolerance": -1.0}, "tolerance"),
    ({"model_error": {"range": [0.0, 1.5], "bins": 2, "models_per_bin": 3}}, "model_error.range"),
    ({"laws": {"ililc": [1]}}, "laws.ililc"),
    ({"seeds": [1, 1]}, "seeds"),
    ({"model_file": "machine.yaml"}, "plant"),                          # both plant and model_file
])
def test_spec_errors_name_the_key(change, key):
    with pytest.raises(SpecError) as err:
        parse_spec({**SMALL, **change}, "s.yaml")
    assert str(err.value).startswith(f"s.yaml: {key}: ")


def test_spec_missing_key_and_unreadable_file(tmp_path):
    data = dict(SMALL)
    del data["tolerance"]
    with pytest.raises(SpecError, match=r"^s.yaml: tolerance: required key is missing$"):
        parse_spec(data, "s.yaml")
    with pytest.raises(SpecError, match="nope.yaml: file: cannot read it"):
        load_spec(tmp_path / "nope.yaml")
    (tmp_path / "bad.yaml").write_text("laws: [ililc\n")
    with pytest.raises(SpecError, match="bad.yaml: file: not valid YAML"):
        load_spec(tmp_path / "bad.yaml")


# --- tasks ----------------------------------------------------------------------------------------------------

def test_tasks_cover_the_grid_with_model_errors_in_their_bins_shared_by_the_laws():
    spec = parse_spec({**SMALL, "seeds": [0, 7], "model_error": {"range": [0.02, 0.1], "bins": 4,
                                                                   "models_per_bin": 5}})
    tasks = task_list(spec)
    assert len(tasks) == 2 * 4 * 5 * 2 and len({t.task_id for t in tasks}) == len(tasks)
    width = 0.08 / 4
    for t in tasks:
        assert 0.02 + t.bin * width <= t.model_error <= 0.02 + (t.bin + 1) * width
    by_model = {}
    for t in tasks:
        by_model.setdefault((t.seed, t.bin, t.model), set()).add((t.model_error, t.truth_seed))
    assert all(len(v) == 1 for v in by_model.values())  # both laws meet the same truth model
    assert len({t.truth_seed for t in tasks}) == 2 * 4 * 5   # and different models differ
    again = task_list(spec)
    assert [(t.task_id, t.task_hash) for t in again] == [(t.task_id, t.task_hash) for t in tasks]
    longer = task_list(parse_spec({**SMALL, "trials": 11}))
    assert longer[0].task_id == task_list(parse_spec(SMALL))[0].task_id
    assert longer[0].task_hash != task_list(parse_spec(SMALL))[0].task_hash


# --- statistics (eq. 4.60) -------------------------------------------------------------------------------------

def test_first_converged_trial_and_ratios():
    tol = 1e-3
    assert first_converged_trial([1e-2, 5e-3, 9e-4, 8e-4], tol) == 2
    assert first_converged_trial([1e-2, 9e-4, 2e-3, 8e-4], tol) == 3   # dipped below, came back: l* is later
    assert first_converged_trial([1e-2, 9e-4, 2e-3], tol) is None      # last trial above
    assert first_converged_trial([1e-2, float("nan")], tol) is None
    assert first_converged_trial([5e-4, 4e-4], tol) == 0
    nr = [0.2, 0.05, 0.01, 2e-3, 9e-4, 8e-4]
    s = task_statistics(nr, tol, 6)
    ratios = [0.05 / 0.2, 0.01 / 0.05, 2e-3 / 0.01, 9e-4 / 2e-3]
    assert (s.converged, s.first_converged_trial, s.rate_count) == (True, 4, 4)
    assert s.rate == pytest.approx(np.mean(ratios), rel=1e-12) and s.rate_sd == pytest.approx(np.std(ratios), rel=1e-12)
    stopped = task_statistics(nr[:3], tol, 6)   # the run ended early (a law refused, the truth fell)
    assert not stopped.converged and stopped.final_nrmse == 0.01 and math.isnan(stopped.rate)


def test_pooled_mean_and_sd_equal_those_of_the_union():
    rng = np.random.default_rng(3)
    groups = [rng.uniform(0, 1, n) for n in (1, 4, 9, 30)]
    mean, sd, count = pooled([g.size for g in groups] + [0], [g.mean() for g in groups] + [math.nan],
                             [g.std() for g in groups] + [math.nan])
    union = np.concatenate(groups)
    assert count == union.size and mean == pytest.approx(union.mean(), rel=1e-12)
    assert sd == pytest.approx(union.std(), rel=1e-12)


def _row(law, model, nrmse, tol=1e-3, task_id=None):
    s = task_statistics(nrmse, tol, len(nrmse))
    return {"task_id": task_id or f"{law}-{model}", "law": law, "seed": 0, "bin": 0, "model": model,
            "converged": s.converged, "first_converged_trial": s.first_converged_trial, "rate": s.rate,
            "rate_sd": s.rate_sd, "rate_count": s.rate_count}


def test_summary_pools_over_the_models_where_every_law_converged_and_counts_a_task_once():
    fast = {0: [1.0, 0.1, 1e-4], 1: [1.0, 0.3, 0.02, 1e-4], 2: [1.0, 0.5, 0.6]}   # model 2: not converged
    slow = {0: [1.0, 0.5, 0.2, 1e-4], 1: [1.0, 0.4, 0.5], 2: [1.0, 0.9, 1e-4]}     # model 1: not converged
    rows = [_row("a", m, v) for m, v in fast.items()] + [_row("b", m, v) for m, v in slow.items()]
    rows.append(dict(rows[0]))  # the same task again (a rerun after a worker loss)
    out = summarise(rows, ["a", "b"])
    assert out["models"] == 3 and out["common_converged"] == 1   # only model 0 is in C
    a, b = out["laws"]["a"], out["laws"]["b"]
    assert (a["tasks"], a["converged"], b["converged"]) == (3, 2, 2)
    assert a["rate_mean"] == pytest.approx(np.mean([0.1, 1e-3]))            # model 0 of law a
    assert b["rate_mean"] == pytest.approx(np.mean([0.5, 0.4, 5e-4]))
    assert b["rate_sd"] == pytest.approx(np.std([0.5, 0.4, 5e-4]))
    assert (a["mean_first_converged_trial"], b["mean_first_converged_trial"]) == (2.0, 3.0)


# --- the result table -------------------------------------------------------------------------------------------

def test_result_table_round_trip_torn_line_and_foreign_file(tmp_path):
    path = tmp_path / "r.csv"
    rows = [{**{k: None for k in FIELDS}, "task_id": "a", "task_hash": "h", "plant": "p", "law": "ililc", "seed": 0,
             "bin": 1, "model": 2, "model_error": 0.1 / 3, "truth_seed": 5, "trials": 10, "converged": flag,
             "first_converged_trial": star, "rate": rate, "rate_sd": 0.0, "rate_count": 3, "final_nrmse": 1e-4 / 3,
             "error": 'update after trial 1: "angle", 30 deg', "update_s": 0.5, "wall_s": 0.25}
            for flag, star, rate in ((True, 3, 0.2 / 7), (False, None, math.nan))]
    handle, writer = open_table(path)
    for row in rows:
        append_row(handle, writer, row)
    handle.close()
    back = read_rows(path)
    assert len(back) == 2 and all(same_row(a, b) for a, b in zip(rows, back))
    assert back[0]["rate"] == rows[0]["rate"] and back[1]["first_converged_trial"] is None
    with path.open("a") as f:
        f.write("b,h,p,ililc,0,1")  # a study killed mid-write leaves a torn last line
    assert len(read_rows(path)) == 2
    (tmp_path / "other.csv").write_text("trial,nrmse\n0,1.0\n")
    with pytest.raises(ResultsError, match="other.csv: not a study result table"):
        read_rows(tmp_path / "other.csv")


# --- tasks on plants ----------------------------------------------------------------------------------------------

def test_a_task_row_is_its_own_and_matches_an_offline_experiment():
    from sim_plants.experiment import run_experiment
    from sim_plants.study.run import run_task

    tasks = task_list(parse_spec(SMALL))
    first = run_task(tasks[0])
    run_task(tasks[3])  # the worker's law has learned on another model meanwhile
    assert same_row(run_task(tasks[0]), first)
    t = tasks[1]  # gradient on model 0: the same numbers through ./ilc experiment's code path
    exp = run_experiment("cart-pendulum", t.law, t.trials, seed=t.truth_seed, model_error=t.model_error,
                         options=t.options)
    want = task_statistics([r["nrmse"] for r in exp["trials"]], t.tolerance, t.trials)
    row = run_task(t)
    assert row["final_nrmse"] == pytest.approx(want.final_nrmse, rel=1e-12)
    assert row["converged"] == want.converged and row["first_converged_trial"] == want.first_converged_trial
    assert row["rate"] == pytest.approx(want.rate, rel=1e-12, nan_ok=True)


# --- the command ------------------------------------------------------------------------------------------------

def ilc_study(*args, timeout=300):
    return subprocess.run([ILC, "study", *map(str, args)], capture_output=True, text=True, timeout=timeout)


def test_cli_local_cluster_of_two_workers_is_deterministic_and_resumes(tmp_path):
    from sim_plants.study.run import run_task

    spec, out = write_spec(tmp_path, SMALL), tmp_path / "r.csv"
    first = ilc_study(spec, "-o", out, "--workers", 2, "--json")
    assert first.returncode == 0, first.stderr
    result = json.loads(first.stdout)
    rows = read_rows(out)
    tasks = task_list(parse_spec(SMALL))
    assert sorted(r["task_id"] for r in rows) == sorted(t.task_id for t in tasks)
    assert (result["tasks"], result["ran"], result["workers"]) == (12, 12, 2)
    local = {t.task_id: run_task(t) for t in tasks}  # the same tasks in this process
    assert all(same_row(r, local[r["task_id"]]) for r in rows)
    again = summarise(list(local.values()), ["ililc", "gradient"])
    for law in ("ililc", "gradient"):
        assert result["laws"][law]["converged"] == again["laws"][law]["converged"]
        assert result["laws"][law]["rate_mean"] == pytest.approx(again["laws"][law]["rate_mean"], rel=1e-12,
                                                                 nan_ok=True)
    resumed = ilc_study(spec, "-o", out, "--workers", 1, "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert (json.loads(resumed.stdout)["ran"], len(read_rows(out))) == (0, 12)
    other = write_spec(tmp_path, {**SMALL, "tolerance": 1e-3}, "other.yaml")
    clash = ilc_study(other, "-o", out, "--workers", 1)
    assert clash.returncode == 2 and "another study definition" in clash.stderr and "Traceback" not in clash.stderr


def test_cli_refuses_unknown_keys_plants_and_options(tmp_path):
    cases = [({**SMALL, "model_errors": 1}, "model_errors: unknown key"),
             ({**SMALL, "plant": "nope"}, "unknown plant 'nope'"),
             ({**SMALL, "laws": {"ililc": {"gama": 1}}}, "unknown option(s) gama")]
    for data, text in cases:
        done = ilc_study(write_spec(tmp_path, data), "-o", tmp_path / "r.csv", timeout=60)
        assert done.returncode == 2 and text in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "r.csv").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_engine_that_does_not_answer_fails_within_seconds(tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.monotonic()
    done = ilc_study(write_spec(tmp_path, SMALL), "-o", tmp_path / "r.csv", "--scheduler", address, timeout=60)
    took = time.monotonic() - start
    assert done.returncode == 2 and f"no Dask scheduler answers at {address}" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and took < 30   # 5 s connect timeout plus start-up


def _scheduler(procs, tmp_path) -> tuple[str, str]:
    """A `dask scheduler` on a free local port: (its address, its scheduler file)."""
    info = tmp_path / "scheduler.json"
    procs.start(["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                 "--scheduler-file", str(info)], stdout=subprocess.DEVNULL)
    wait_for(lambda: info.exists() and info.stat().st_size > 0, 60, what="the scheduler file")
    return json.loads(info.read_text())["address"], str(info)


def test_cli_scheduler_without_workers_says_so(tmp_path, procs):
    address, _ = _scheduler(procs, tmp_path)
    done = ilc_study(write_spec(tmp_path, SMALL), "-o", tmp_path / "r.csv", "--scheduler", address, timeout=60)
    assert done.returncode == 2 and f"the Dask scheduler at {address} has no workers" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_worker_killed_mid_study_its_tasks_rerun_elsewhere_nothing_counted_twice(tmp_path, procs):
    from sim_plants.study.run import run_task

    data = {**SMALL, "trials": 30, "model_error": {"range": [0.0, 0.05], "bins": 3, "models_per_bin": 4}}
    spec, out = write_spec(tmp_path, data), tmp_path / "r.csv"
    address, info = _scheduler(procs, tmp_path)
    workers = [procs.start(["dask", "worker", "--scheduler-file", info, "--nthreads", "1", "--no-nanny",
                            "--no-dashboard"], stdout=subprocess.DEVNULL) for _ in range(2)]
    study = procs.start([ILC, "study", str(spec), "-o", str(out), "--scheduler", address, "--json"],
                        stderr=subprocess.PIPE)
    wait_for(lambda: out.exists() and len(read_rows(out)) >= 1, 240, what="the first finished task")
    os.kill(workers[0].pid, signal.SIGKILL)
    killed_at = len(read_rows(out))
    stdout, stderr = study.communicate(timeout=300)
    assert study.returncode == 0, stderr
    tasks = task_list(parse_spec(data))
    assert killed_at < len(tasks)  # the worker died mid-study
    rows = read_rows(out)
    assert sorted(r["task_id"] for r in rows) == sorted(t.task_id for t in tasks)   # all, each once
    assert json.loads(stdout)["ran"] == len(tasks)
    by_id = {r["task_id"]: r for r in rows}
    for t in tasks[::5]:  # rerun tasks are the same rows as in this process
        assert same_row(by_id[t.task_id], run_task(t))


def test_a_description_file_study_runs_its_truth_with_model_error(tmp_path):
    from sim_plants.study.run import run_task

    data = {"model_file": os.path.join(ROOT, "examples/axis3/axis.yaml"), "laws": ["norm-optimal", "none"],
            "trials": 6, "tolerance": 1e-3, "model_error": {"range": [0.0, 0.1], "bins": 1, "models_per_bin": 2}}
    spec = parse_spec(data, "s.yaml", folder=tmp_path)
    tasks = task_list(spec)
    rows = [run_task(t) for t in tasks]
    assert [r["plant"] for r in rows] == ["axis3"] * 4 and all(r["error"] == "" for r in rows)
    from sim_plants.study.run import build_setup

    r = build_setup(None, spec.model_file).default_reference()
    for learn, none in (rows[0:2], rows[2:4]):  # per truth model: norm-optimal ILC, then no learning
        assert learn["converged"] and learn["first_converged_trial"] >= 1 and learn["final_nrmse"] < 1e-3
        assert not none["converged"]  # u = 0: the error is the reference itself, RMS(r) / max|r| (eq. 4.59)
        assert none["final_nrmse"] == pytest.approx(np.sqrt(np.mean(r**2)) / np.max(np.abs(r)), rel=1e-2)
    assert rows[0]["model_error"] != rows[2]["model_error"] and rows[0]["final_nrmse"] != rows[2]["final_nrmse"]
