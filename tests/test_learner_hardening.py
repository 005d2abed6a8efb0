"""Learner hardening (issue 13 items 2-5 and 14, issue 16's one line per trial).

The trial index rule, the state-file checks and the message checks on the ROS-free core
(ilc_nodes.learning), then the same failures reproduced with real learner processes.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import zipfile

import numpy as np
import pytest
from conftest import wait_for
from ilc_topics.validation import to_array

from ilc_core.persist import StateFileError, load_state, save_state
from ilc_nodes.graph import node_command, ros_args
from ilc_nodes.learning import LearnerCore, load_problem

TS = 1e-3  # the lag plant's sample time [s]
N = 200    # the lag plant's trial length


def lag_core(state_file="", **kw) -> LearnerCore:
    return LearnerCore(load_problem("lag"), "ptype", state_file=str(state_file) if state_file else "", **kw)


def feed(core, k, u=None, y=None, stamp_ns=0, sample_time=TS):
    u = np.zeros(N) if u is None else u
    y = np.zeros(N) if y is None else y
    return core.process(k, "lag", sample_time, core.reference, u, y, stamp_ns=stamp_ns)


# --- trial index rule (pure) ------------------------------------------------------------------
def test_forged_far_index_is_refused_and_real_trials_go_on(tmp_path):
    state = tmp_path / "s.npz"
    core = lag_core(state)
    assert feed(core, 0).accepted
    for forged in (1000, 2**31 - 2):
        out = feed(core, forged, stamp_ns=5)
        assert not out.accepted and "ahead of the expected trial 1 (max_trial_jump 10)" in out.reason
        assert load_state(state)["next_trial"] == 1  # never written to the state file
    out = feed(core, 1, stamp_ns=7)
    assert out.accepted and out.feedforward_trial == 2 and load_state(state)["next_trial"] == 2


@pytest.mark.parametrize("k", [-1, 2**31 - 1, 2**32 - 1, 2**40])
def test_out_of_range_indices_are_refused(k):
    core = lag_core()
    out = feed(core, k)
    assert not out.accepted and f"trial index {k} is outside 0 .. 2147483646" in out.reason
    assert core.next_trial == 0 and feed(core, 0).accepted


def test_small_skip_is_learnt_and_named():
    core = lag_core(max_trial_jump=3)
    out = feed(core, 3)
    assert out.accepted and out.feedforward_trial == 4 and "trials 0..2 not received" in out.message
    assert not feed(core, 8).accepted  # 4 ahead of 4: more than 3


def test_two_consecutive_far_trials_are_followed():
    core = lag_core()
    assert not feed(core, 500).accepted
    out = feed(core, 501)
    assert out.accepted and out.renumbered and "following the plant's numbering" in out.message
    assert core.next_trial == 502


def test_restarted_plant_is_followed_and_copies_are_ignored(tmp_path):
    state = tmp_path / "s.npz"
    core = lag_core(state)
    y = 0.01 * np.arange(N)
    for k in range(4):
        assert feed(core, k, y=y, stamp_ns=100 + k).accepted
    copy = feed(core, 2, y=y, stamp_ns=102)  # transient-local history redelivered
    assert not copy.accepted and copy.duplicate and "trial 2 already processed (next expected 4)" in copy.reason
    again = lag_core(state)  # the fingerprints survive a learner restart
    assert feed(again, 3, y=y, stamp_ns=103).duplicate
    restarted = feed(again, 0, y=y, stamp_ns=900)  # same samples, later stamp: a new trial 0
    assert restarted.accepted and restarted.renumbered and restarted.feedforward_trial == 1
    assert "behind the expected 4" in restarted.message


# --- state files (pure) -----------------------------------------------------------------------
@pytest.fixture
def good_state(tmp_path):
    """A lag/ptype state file after two trials, and its fields."""
    path = tmp_path / "state.npz"
    core = lag_core(path)
    feed(core, 0, y=np.full(N, 0.1))
    feed(core, 1, y=np.full(N, 0.2))
    return path, load_state(path)


def mutated(fields, **changes):
    out = dict(fields)
    for k, v in changes.items():
        if v is None:
            out.pop(k)
        else:
            out[k] = v
    return out


@pytest.mark.parametrize("changes, reason", [
    ({"feedforward": np.full(N, math.nan)}, "feedforward has 200 non-finite sample(s)"),
    ({"feedforward": np.full(N, 1e300)}, "outside the input bounds [-5, 5]"),
    ({"feedforward": np.zeros(3)}, "feedforward must be 200 float samples"),
    ({"next_trial": 2**40}, "next_trial must be an integer in [0, 2147483648), got 1099511627776"),
    ({"next_trial": -3}, "next_trial must be an integer"),
    ({"next_trial": 1.5}, "next_trial must be an integer"),
    ({"supervisor_best_input": np.zeros(3)}, "best_input must be 200 numbers"),
    ({"supervisor_best_error": math.nan}, "best_error must be finite and >= 0, got nan"),
    ({"supervisor_best_error": -1.0}, "best_error must be finite and >= 0"),
    ({"supervisor_growth_streak": -1}, "growth_streak must be an integer"),
    ({"supervisor_held": 3}, "held must be a bool"),
    ({"recent_fingerprints": np.zeros(3)}, "recent_fingerprints must be at most 16 int64 values"),
    ({"law_trial": 2**40}, "law_trial must be an integer"),
    ({"feedforward": None}, "lacks feedforward"),
    ({"model": "printhead"}, "is for printhead/ptype, not lag/ptype"),
])
def test_bad_fields_are_refused_naming_the_file(good_state, changes, reason):
    path, fields = good_state
    save_state(path, mutated(fields, **changes))
    with pytest.raises(StateFileError) as info:
        lag_core(path)
    text = str(info.value)
    assert str(path) in text and reason in text and "\n" not in text


def test_good_state_resumes_exactly(good_state):
    path, fields = good_state
    core = lag_core(path)
    assert core.resumed and core.next_trial == 2
    np.testing.assert_array_equal(core.feedforward, fields["feedforward"])
    r = core.reference
    best = np.sqrt(np.mean((r - 0.2) ** 2)) / np.max(np.abs(r))  # trial 1 (y = 0.2) tracks better than trial 0
    assert core.supervisor.best_trial == 1 and core.supervisor.best_error == pytest.approx(best, rel=1e-12)


def bad_file(tmp_path, kind, good: bytes):
    path = tmp_path / f"{kind}.npz"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif kind == "random":
        path.write_bytes(np.random.default_rng(0).bytes(4096))
    elif kind == "zip-like":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("notes.txt", "not a state")
    elif kind == "npy-garbage":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("feedforward.npy", b"\x93NUMPY garbage")
    elif kind == "dev-zero":
        path.symlink_to("/dev/zero")
    elif kind == "directory":
        path.mkdir()
    elif kind == "dangling":
        path.symlink_to(tmp_path / "nowhere")
    return path


BAD_FILES = {"empty": "empty file", "truncated": "cannot be read", "random": "not an .npz archive",
             "zip-like": "member 'notes.txt' is not an .npy array", "npy-garbage": "not a readable state archive",
             "dev-zero": "not a regular file (a character device)", "directory": "not a regular file (a directory)",
             "dangling": "cannot be read"}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_unreadable_state_files_are_refused_in_one_line(good_state, tmp_path, kind):
    path = bad_file(tmp_path, kind, good_state[0].read_bytes())
    with pytest.raises(StateFileError) as info:
        lag_core(path)
    text = str(info.value)
    assert text.startswith(f"state file {path}: ") and BAD_FILES[kind] in text and "\n" not in text


# --- message checks, bounds (pure) -------------------------------------------------------------
@pytest.mark.parametrize("sample_time, reason", [
    (0.5, "sample time 0.5 s differs from the learner's 0.001 s"),
    (-1.0, "sample time -1.0 s is not a finite positive number"),
    (math.nan, "sample time nan s is not a finite positive number"),
    (0.0, "sample time 0.0 s is not a finite positive number"),
])
def test_sample_time_is_checked(sample_time, reason):
    core = lag_core()
    out = feed(core, 0, sample_time=sample_time)
    assert not out.accepted and reason in out.reason
    assert feed(core, 0, sample_time=TS * (1 + 1e-12)).accepted  # equal to rtol 1e-9


def test_sizes_and_names_refused_from_lengths_alone():
    core = lag_core()
    out = core.screen(0, "lag", TS, {"reference": N, "input": N, "output": 30_000_000})
    assert not out.accepted and "output has 30000000 samples, expected 200" in out.reason
    out = core.screen(0, "x" * 1_000_000, TS, {"reference": N, "input": N, "output": N})
    assert "plant name has 1000000 characters (at most 256)" in out.reason and len(out.reason) < 200
    assert core.screen(0, "lag", TS, {"reference": N, "input": N, "output": N}) is None


def test_default_input_bound_is_the_plants_saturation():
    from sim_plants.registry import get_setup

    for plant in ("lag", "printhead", "ejet", "inkjet"):
        setup = get_setup(plant)
        core = LearnerCore(setup, setup.default_law)
        assert core.input_bounds == setup.truth(setup.reference()).input_limits, plant
    assert lag_core(max_input=2.0).input_bounds == (-2.0, 2.0)
    core = LearnerCore(load_problem("lag"), "ptype", options={"gain": 1e6})
    out = feed(core, 0)
    assert out.accepted and np.max(np.abs(out.feedforward)) == 5.0  # gain 1e6 x error ~0.5: clipped to 5


def test_implausible_output_is_refused_before_the_law():
    core = lag_core()
    before = core.feedforward.copy()
    out = feed(core, 0, y=np.full(N, 1e150))
    assert not out.accepted and "not a plausible measurement" in out.reason
    np.testing.assert_array_equal(core.feedforward, before)
    assert core.next_trial == 0
    assert feed(core, 0, y=np.full(N, 0.9e6)).accepted  # just below 1e6 x max|r| (max|r| = 1)


# --- real processes ---------------------------------------------------------------------------
def start(procs, tmp_path, label, params, ns="/lag"):
    log = open(tmp_path / f"{label}.log", "w")
    p = procs.start([*node_command("learner"), *ros_args(ns, params)], stdout=log)
    log.close()
    return p


def lag_trial(k, output=None, sample_time=TS, plant="lag", stamp=(0, 0), n=N):
    from ilc_msgs.msg import Trial
    from sim_plants.registry import get_setup

    m = Trial()
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.plant, m.trial, m.sample_time, m.feedforward_trial = plant, k, sample_time, k
    m.reference = to_array(np.resize(get_setup("lag").reference(), n))
    m.input = to_array(np.zeros(n))
    m.output = to_array(np.zeros(n) if output is None else output)
    return m


@pytest.fixture
def graph(procs, monitor, tmp_path):
    """A lag learner with a state file, a trial publisher and the feedforward history."""
    from ilc_topics.qos import FEEDFORWARD_SUB_QOS, STATUS_QOS, TRIAL_QOS

    from ilc_msgs.msg import Feedforward, LearningStatus, Trial

    state = tmp_path / "state" / "learner.npz"
    learner = start(procs, tmp_path, "learner", {"model": "lag", "state_file": str(state)})
    monitor.subscribe("/lag/feedforward", Feedforward, FEEDFORWARD_SUB_QOS)
    monitor.subscribe("/lag/learning_status", LearningStatus, STATUS_QOS)
    pub = monitor.publisher("/lag/trial", Trial, TRIAL_QOS)
    monitor.wait_for(lambda: len(monitor.messages("/lag/feedforward")) == 1, 30, "initial feedforward")
    monitor.wait_for(lambda: pub.get_subscription_count() > 0, 30, "learner subscribed")
    return learner, pub, state, tmp_path / "learner.log"


def feedforwards(monitor):
    return monitor.messages("/lag/feedforward")


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_real_learner_index_rule_messages_and_one_line_per_trial(graph, monitor):
    learner, pub, state, log = graph
    huge = np.zeros(N)
    huge[5] = 1e150
    sent = [lag_trial(0, stamp=(1, 0)),                    # learnt
            lag_trial(1000, stamp=(2, 0)),                 # forged far index: refused
            lag_trial(2**31 - 1, stamp=(3, 0)),            # out of range: refused
            lag_trial(-1, stamp=(3, 1)),                   # negative: refused
            lag_trial(1, sample_time=0.5, stamp=(4, 0)),   # other sample time
            lag_trial(1, sample_time=math.nan, stamp=(4, 1)),
            lag_trial(1, n=2_000_000, stamp=(4, 2)),       # 48 MB: refused by its serialised size, unread
            lag_trial(1, plant="p" * 1_000_000, stamp=(4, 3)),
            lag_trial(1, plant="p" * 300, stamp=(4, 3)),   # small enough to be read, too long a name
            lag_trial(1, output=huge, stamp=(4, 4)),       # 1e150: implausible
            lag_trial(1, stamp=(5, 0)),                    # learnt
            lag_trial(0, stamp=(1, 0)),                    # an exact copy of trial 0: already processed
            lag_trial(0, stamp=(9, 0))]                    # a restarted plant's trial 0: followed
    for m in sent:
        pub.publish(m)
    monitor.wait_for(lambda: len(feedforwards(monitor)) == 4, 30, "three feedforwards after the initial one")
    monitor.wait_for(lambda: "following the plant's numbering" in log.read_text(), 10, "restart warning")
    monitor.wait_for(lambda: len(monitor.messages("/lag/learning_status")) == 3, 10, "three statuses")
    assert [f.trial for f in feedforwards(monitor)] == [0, 1, 2, 1]
    for f in feedforwards(monitor):
        u = np.frombuffer(f.input)
        assert np.all(np.isfinite(u)) and np.max(np.abs(u)) <= 5.0
    assert learner.poll() is None
    text = log.read_text()
    for reason in ("trial 1000 rejected: 999 ahead of the expected trial 1 (max_trial_jump 10)",
                   "trial 2147483647 rejected: trial index 2147483647 is outside 0 .. 2147483646",
                   "trial -1 rejected: trial index -1 is outside",
                   "sample time 0.5 s differs from the learner's 0.001 s",
                   "sample time nan s is not a finite positive number",
                   "trial message rejected unread: 48000",
                   "bytes, a Trial of N=200 takes at most 6376",
                   "plant name has 300 characters (at most 256)",
                   "not a plausible measurement",
                   "trial 0 already processed (next expected 2)",
                   "trial 0 is behind the expected 2"):
        assert reason in text, reason
    assert max(len(line) for line in text.splitlines()) < 400  # the 1 MB name is not logged whole
    per_trial = re.findall(r"\[INFO\] .*: trial (\d+): NRMSE \d\.\d\de[-+]\d\d, update \d+\.\d ms, (\w+)", text)
    assert per_trial == [("0", "learning"), ("1", "learning"), ("0", "learning")]
    assert [s.trial for s in monitor.messages("/lag/learning_status")] == [0, 1, 0]
    assert load_state(state)["next_trial"] == 1  # follows the restarted plant; 1000 / 2^31-1 never saved


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_real_learner_save_failure_is_logged_and_learning_goes_on(graph, monitor):
    learner, pub, state, log = graph
    pub.publish(lag_trial(0, stamp=(1, 0)))
    monitor.wait_for(lambda: len(feedforwards(monitor)) == 2, 30, "feedforward for trial 1")
    folder = state.parent
    shutil.rmtree(folder)
    folder.write_text("a file where the state folder was")  # the next save cannot create its temporary file
    pub.publish(lag_trial(1, stamp=(2, 0)))
    monitor.wait_for(lambda: len(feedforwards(monitor)) == 3, 30, "feedforward for trial 2 despite the failure")
    monitor.wait_for(lambda: "cannot be written" in log.read_text(), 10, "save error logged")
    line = next(x for x in log.read_text().splitlines() if "cannot be written" in x)
    assert line.startswith("[ERROR]") and str(state) in line and "learning goes on" in line
    folder.unlink()
    pub.publish(lag_trial(2, stamp=(3, 0)))
    monitor.wait_for(lambda: len(feedforwards(monitor)) == 4, 30, "feedforward for trial 3")
    monitor.wait_for(lambda: state.exists(), 10, "state saved again")
    assert load_state(state)["next_trial"] == 3 and learner.poll() is None


def run_learner(ros_env, params, timeout=60):
    """A learner process expected to stop at start-up: (exit status, stderr)."""
    cmd = [*node_command("learner"), *ros_args("/lag", params)]
    p = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stderr


def assert_one_line(code, stderr, *parts):
    lines = [x for x in stderr.splitlines() if x.strip()]
    assert code == 1 and len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith("learner: "), lines
    for part in parts:
        assert part in lines[0], (part, lines[0])


@pytest.mark.ros
@pytest.mark.timeout(180)
@pytest.mark.parametrize("kind", ["random", "dev-zero", "directory", "nan-feedforward"])
def test_real_learner_refuses_bad_state_files_at_start_up(ros_env, good_state, tmp_path, kind):
    if kind == "nan-feedforward":
        path, fields = good_state
        save_state(path, mutated(fields, feedforward=np.full(N, math.nan)))
        reason = "feedforward has 200 non-finite sample(s)"
    else:
        path = bad_file(tmp_path, kind, good_state[0].read_bytes())
        reason = BAD_FILES[kind]
    code, err = run_learner(ros_env, {"model": "lag", "law": "ptype", "state_file": str(path)})
    assert_one_line(code, err, f"state file {path}", reason)


def unshare_available() -> bool:
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    return subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0


@pytest.mark.ros
@pytest.mark.timeout(180)
@pytest.mark.skipif(not unshare_available(), reason="needs root and unshare -m for a private tmpfs")
@pytest.mark.parametrize("disk, reason", [("ro", "Read-only file system"), ("full", "No space left on device")])
def test_real_learner_state_folder_read_only_or_full_at_start_up(ros_env, tmp_path, disk, reason):
    folder = tmp_path / "disk"
    folder.mkdir()
    path = folder / "learner.npz"
    mount = {"ro": f"mount -t tmpfs -o ro,size=64k tmpfs {folder}",
             "full": f"mount -t tmpfs -o size=64k tmpfs {folder} && "
                     f"(dd if=/dev/zero of={folder}/fill bs=4k count=64 2>/dev/null || true)"}[disk]
    learner = " ".join(f"'{a}'" for a in [*node_command("learner"), *ros_args("/lag", {"state_file": str(path)})])
    p = subprocess.run(["unshare", "-m", "sh", "-c", f"{mount} && exec {learner}"], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert_one_line(p.returncode, p.stderr, f"state file {path} cannot be written: {reason}",
                    "(checked at start-up)")


@pytest.mark.ros
@pytest.mark.timeout(180)
@pytest.mark.parametrize("params, message", [
    ({"max_input": "abc"}, "learner: parameter max_input: expected a double, got str 'abc'"),
    ({"max_input": -1.0}, "learner: parameter max_input: -1.0 is out of range (> 0)"),
    ({"guard_patience": 0}, "learner: parameter guard_patience: 0 is out of range"),
    ({"max_trial_jump": -2}, "learner: parameter max_trial_jump: -2 is out of range"),
    ({"modle": "printhead"}, "learner: unknown parameter modle for node learner"),
    ({"law_options": "[1, 2]"}, "learner: parameter law_options: expected a JSON object"),
    ({"law_options": "{gain: 1"}, "learner: parameter law_options: not JSON"),
    ({"law_options": '{"gian": 1}'}, "learner: unknown option(s) gian for law 'ptype' on plant 'lag'"),
])
def test_real_learner_parameter_errors_are_one_line(ros_env, params, message):
    code, err = run_learner(ros_env, params)
    assert_one_line(code, err, message)


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_real_learner_stops_cleanly_on_sigint(procs, tmp_path):
    p = start(procs, tmp_path, "quiet", {"model": "lag"})
    wait_for(lambda: "fresh start" in (tmp_path / "quiet.log").read_text(), 30, what="learner up")
    assert procs.stop(p, signal.SIGINT) == 0, (tmp_path / "quiet.log").read_text()
