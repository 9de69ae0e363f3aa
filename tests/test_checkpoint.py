"""Checkpoints remember the problem they were written for and refuse to resume another one,
naming the first field that differs; Ctrl-C saves one and exits 130 (CLI and Python)."""
import json
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import hevcpp

HEVSIM = shutil.which("hevsim")
needs_cli = pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")
REFUSAL = "resume the same problem or start afresh"


def hevsim(*args, timeout=300):
    return subprocess.run([HEVSIM, *args], capture_output=True, text=True, timeout=timeout)


def bo_args(ckpt, *extra, vehicle="parallel-ci", cycle="nedc", generations=4):
    return ["optimize", "bo", "--vehicle", str(vehicle), "--cycle", cycle, "--population", "10", "--generations",
            str(generations), "--hold", "8", "--checkpoint", str(ckpt), "--json", *extra]


def edited_vehicle(tmp_path, edit_engine):
    """A copy of parallel-ci (and its component files) whose engine file `edit_engine` changes."""
    maps = Path(hevcpp.vehicle_path("parallel-ci")).parent.parent
    shutil.copytree(maps, tmp_path / "maps", ignore=shutil.ignore_patterns("*.py", "*.md"))
    engine = tmp_path / "maps" / "engine_ci_1p7l.json"
    data = json.loads(engine.read_text())
    edit_engine(data)
    engine.write_text(json.dumps(data))
    return tmp_path / "maps" / "vehicles" / "parallel-ci.json"


# ---------------------------------------------------------------- hevsim optimize bo

@pytest.fixture(scope="module")
def hot_checkpoint(tmp_path_factory):
    """A checkpoint of parallel-ci on nedc, hot start, fuel target."""
    if HEVSIM is None:
        pytest.skip("hevsim is not on PATH")
    ckpt = tmp_path_factory.mktemp("ckpt") / "bo.ckpt"
    out = hevsim(*bo_args(ckpt, "--hot-start"))
    assert out.returncode == 0, out.stderr
    return ckpt, json.loads(out.stdout)


@needs_cli
def test_the_same_problem_resumes_to_the_same_result(hot_checkpoint):
    ckpt, first = hot_checkpoint
    out = hevsim(*bo_args(ckpt, "--hot-start", "--resume"))
    assert out.returncode == 0, out.stderr
    again = json.loads(out.stdout)
    assert again["objective"] == first["objective"] and again["fuel_g"] == first["fuel_g"]


@needs_cli
@pytest.mark.parametrize(
    "change, message",
    [
        ({"extra": []}, "fingerprint.hot_start: checkpoint was written for true, this run has false"),
        ({"extra": ["--hot-start", "--target", "nox"]}, "fingerprint.target: checkpoint was written for fuel, this run has nox"),
        ({"extra": ["--hot-start"], "vehicle": "parallel-si"},
         "fingerprint.vehicle: checkpoint was written for parallel-ci, this run has parallel-si"),
        ({"extra": ["--hot-start"], "cycle": "udds"}, "fingerprint.cycle: checkpoint was written for nedc, this run has udds"),
        ({"extra": ["--hot-start", "--quasi-static"]}, "fingerprint.quasi_static: checkpoint was written for false"),
        ({"extra": ["--hot-start", "--seed", "3"]}, "seed: the checkpoint was written with 0, these settings have 3"),
    ],
    ids=["cold-start", "target-nox", "vehicle", "cycle", "quasi-static", "seed"],
)
def test_resume_refuses_another_problem(hot_checkpoint, change, message):
    ckpt, _ = hot_checkpoint
    before = ckpt.read_bytes()
    args = bo_args(ckpt, *change["extra"], "--resume", vehicle=change.get("vehicle", "parallel-ci"),
                   cycle=change.get("cycle", "nedc"))
    out = hevsim(*args)
    assert out.returncode == 1
    assert f"{ckpt}: {message}" in out.stderr
    if message.startswith("fingerprint."):
        assert REFUSAL in out.stderr
    assert out.stdout == ""
    assert ckpt.read_bytes() == before  # a refused resume leaves the checkpoint alone


@needs_cli
def test_resume_refuses_a_changed_component_file(tmp_path):
    vehicle = edited_vehicle(tmp_path, lambda e: None)
    ckpt = tmp_path / "bo.ckpt"
    assert hevsim(*bo_args(ckpt, "--hot-start", vehicle=vehicle)).returncode == 0
    engine = tmp_path / "maps" / "engine_ci_1p7l.json"
    data = json.loads(engine.read_text())
    data["fuel_g_per_s"][-1][-1] *= 1.01  # one map value (not zero), the vehicle file untouched
    engine.write_text(json.dumps(data))
    out = hevsim(*bo_args(ckpt, "--hot-start", "--resume", vehicle=vehicle))
    assert out.returncode == 1
    assert f"{ckpt}: fingerprint.vehicle.engine: checkpoint was written for " in out.stderr


@needs_cli
def test_ctrl_c_saves_the_checkpoint_reports_and_exits_130(tmp_path):
    ckpt = tmp_path / "bo.ckpt"
    full = json.loads(hevsim(*bo_args(tmp_path / "full.ckpt", "--hot-start", generations=2000)).stdout)
    proc = subprocess.Popen([HEVSIM, *bo_args(ckpt, "--hot-start", generations=2000)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not ckpt.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # the first checkpoint comes once the DP seeds are solved
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the run finished before the interrupt arrived")
    assert proc.returncode == 130, stderr
    report = json.loads(stdout)
    assert report["status"] == "interrupted"
    assert report["stopped_in"] in ("seeding", "ga", "final refinement") and report["generations"] < 2000
    assert not Path(str(ckpt) + ".tmp").exists()
    # The saved state resumes to the uninterrupted run's result, bit for bit.
    out = hevsim(*bo_args(ckpt, "--hot-start", "--resume", generations=2000))
    assert out.returncode == 0, out.stderr
    resumed = json.loads(out.stdout)
    assert resumed["status"] == "generations"
    assert resumed["objective"] == full["objective"] and resumed["fuel_g"] == full["fuel_g"]


def wait_for_exec(proc, timeout=60):
    """Waits until the launcher has exec'd the compiled program (the Python interpreter's own start
    is not hevsim's to make interruptible; tests/test_launcher.py covers the launcher's code)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if Path(f"/proc/{proc.pid}/exe").resolve().name == "hevsim":
                return
        except OSError:
            pass
        time.sleep(0.001)
    pytest.fail("hevsim did not start")


@needs_cli
@pytest.mark.skipif(not Path("/proc/self/exe").exists(), reason="needs /proc")
@pytest.mark.parametrize("delay", [0.0, 0.01, 0.05, 0.2])
def test_ctrl_c_while_starting_is_clean(tmp_path, delay):
    """Whenever it comes, Ctrl-C ends the run with status 130 and no traceback, and leaves either
    no checkpoint or a whole one."""
    ckpt = tmp_path / "bo.ckpt"
    proc = subprocess.Popen([HEVSIM, *bo_args(ckpt, "--hot-start", generations=30)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    wait_for_exec(proc)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode in (130, -signal.SIGINT, 0), stderr
    assert "Traceback" not in stderr and "error" not in stderr
    assert not Path(str(ckpt) + ".tmp").exists()
    if proc.returncode == 130 and stdout:
        assert json.loads(stdout)["status"] == "interrupted"
    elif proc.returncode == 130:
        assert "interrupted before the first generation" in stderr and not ckpt.exists()
    if ckpt.exists():
        out = hevsim(*bo_args(ckpt, "--hot-start", "--resume", generations=30))
        assert out.returncode == 0, out.stderr


def start_and_wait_for(args, marker, timeout=120):
    """Starts hevsim and returns once `marker` appeared on its stderr (the progress line), with
    the process and a function that finishes it: (returncode, stdout, stderr)."""
    proc = subprocess.Popen([HEVSIM, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    err = bytearray()
    seen = threading.Event()

    def pump():
        while chunk := proc.stderr.read1(4096):
            err.extend(chunk)
            if marker in err:
                seen.set()
        seen.set()

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    assert seen.wait(timeout), "no progress from hevsim"

    def finish():
        out = proc.stdout.read()
        proc.wait(timeout=timeout)
        reader.join(timeout)
        proc.stdout.close()
        proc.stderr.close()
        return proc.returncode, out.decode(), err.decode()

    return proc, finish


@needs_cli
def test_ctrl_c_on_calibrate_keeps_the_best_so_far_and_exits_130(tmp_path):
    params = tmp_path / "tlm.json"
    args = ["calibrate", "tlm-tot", "--vehicle", "parallel-ci", "--cycle", "nedc", "--hot-start", "--out", str(params),
            "--population", "10", "--generations", "100000", "--json"]
    proc, finish = start_and_wait_for(args, b"generation 2/")
    proc.send_signal(signal.SIGINT)
    returncode, stdout, stderr = finish()
    assert returncode == 130, stderr
    report = json.loads(stdout)
    assert report["status"] == "interrupted"
    assert params.exists() and json.loads(params.read_text())  # the best so far, SOC-steered


# ---------------------------------------------------------------- Python: benchmark_optimize

@pytest.fixture(scope="module")
def python_checkpoint(tmp_path_factory):
    problem = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=8)
    path = tmp_path_factory.mktemp("py") / "bo.ckpt"
    first = hevcpp.benchmark_optimize(problem, population=10, generations=3, checkpoint=path, progress=False)
    return path, first


def resume(problem, path):
    return hevcpp.benchmark_optimize(problem, population=10, generations=3, checkpoint=path, resume=True,
                                     progress=False)


def test_python_resume_of_the_same_problem(python_checkpoint):
    path, first = python_checkpoint
    again = resume(hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=8), path)
    np.testing.assert_array_equal(again.controls, first.controls)


def nox_objective():
    o = hevcpp.Objective()
    o.fuel_weight, o.nox_weight = 0.0, 1.0
    return o


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: hevcpp.parallel_problem("parallel-ci", "nedc", hold_steps=8),
         "fingerprint.hot_start: checkpoint was written for true, this run has false"),
        (lambda: hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=8, objective=nox_objective()),
         "fingerprint.objective.fuel_weight: checkpoint was written for 1, this run has 0"),
        (lambda: hevcpp.parallel_problem("parallel-si", "nedc", hot_start=True, hold_steps=8),
         "fingerprint.vehicle: checkpoint was written for parallel-ci, this run has parallel-si"),
        (lambda: hevcpp.parallel_problem("parallel-ci", "udds", hot_start=True, hold_steps=8),
         "fingerprint.cycle: checkpoint was written for nedc, this run has udds"),
        (lambda: hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=8, soc_start=0.55),
         "fingerprint.soc_start: checkpoint was written for 0.59999999999999998, this run has 0.55000000000000004"),
    ],
    ids=["cold-start", "target-nox", "vehicle", "cycle", "soc-start"],
)
def test_python_resume_refuses_another_problem(python_checkpoint, make, message):
    path, _ = python_checkpoint
    with pytest.raises(hevcpp.InputError) as e:
        resume(make(), path)
    assert str(e.value) == f"{path}: {message}; {REFUSAL}"


def test_python_resume_refuses_other_vehicle_data(python_checkpoint, tmp_path):
    """A problem built from objects has no file to digest: its response to fixed controls shows
    the changed engine map."""
    path, _ = python_checkpoint

    def richer(engine):
        engine["fuel_g_per_s"] = [[v * 1.01 for v in row] for row in engine["fuel_g_per_s"]]

    vehicle = edited_vehicle(tmp_path, richer)
    problem = hevcpp.parallel_problem(str(vehicle), "nedc", hot_start=True, hold_steps=8)
    with pytest.raises(hevcpp.InputError, match=r"fingerprint\.response: checkpoint was written for [0-9a-f]{16}"):
        resume(problem, path)


def test_python_fingerprint_fields_of_the_caller_come_first(tmp_path):
    problem = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=8)
    s = hevcpp.benchmark_settings(problem.dimension)
    s.population, s.generations = 10, 2
    s.fingerprint = [("study", "a")]
    assert s.fingerprint == [("study", "a")]
    path = tmp_path / "bo.ckpt"
    hevcpp.benchmark_optimize(problem, settings=s, checkpoint=path, progress=False)
    s.fingerprint = [("study", "b")]
    with pytest.raises(hevcpp.InputError, match="fingerprint.study: checkpoint was written for a, this run has b"):
        hevcpp.benchmark_optimize(problem, settings=s, checkpoint=path, resume=True, progress=False)
