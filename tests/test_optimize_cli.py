"""hevsim optimize bo: Ctrl-C in any phase leaves a checkpoint, and --resume ends where the
uninterrupted run ends, controls bit for bit."""
import json
import shutil
import signal
import subprocess
import time

import pytest

HEVSIM = shutil.which("hevsim")
pytestmark = pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")

BO = ["optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--hot-start", "--hold", "4",
      "--population", "10", "--generations", "3", "--seed", "2", "--json"]


def test_ctrl_c_then_resume_gives_the_uninterrupted_controls(tmp_path):
    full = subprocess.run([HEVSIM, *BO, "--controls", str(tmp_path / "full.csv")], capture_output=True, text=True,
                          check=True)
    ckpt = tmp_path / "bo.ckpt"
    run = [HEVSIM, *BO, "--checkpoint", str(ckpt), "--controls", str(tmp_path / "resumed.csv")]
    proc = subprocess.Popen(run, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # The first checkpoint is written once the DP seeds are solved: signal in their refinement.
    deadline = time.monotonic() + 120
    while not ckpt.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    stopped = json.loads(out)
    assert stopped["status"] == "interrupted" and stopped["stopped_in"] in ("seeding", "ga", "final refinement")
    assert f"interrupted in the {stopped['stopped_in']}; {ckpt} written, continue with --resume" in err
    resumed = subprocess.run([*run, "--resume"], capture_output=True, text=True, check=True)
    assert (tmp_path / "resumed.csv").read_bytes() == (tmp_path / "full.csv").read_bytes()
    a, b = json.loads(resumed.stdout), json.loads(full.stdout)
    assert "stopped_in" not in a and a["objective"] == b["objective"] and a["evaluations"] == b["evaluations"]
