"""The `hevsim` console script: it runs the compiled program without importing numpy or the
compiled core, and a Ctrl-C while it starts ends it quietly; `import hevcpp` itself is cheap."""
import importlib.metadata
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import hevcpp

# What pip's console-script wrapper for `hevsim = "hevcpp._cli:main"` does.
LAUNCHER = "import sys; from hevcpp._cli import main; sys.exit(main())"
BINARY = Path(hevcpp.__file__).parent / "bin" / "hevsim"


def python(code, *args, **kw):
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120, **kw)


def loaded_after(code):
    out = python(code + "\nimport sys; print(' '.join(sorted(sys.modules)))")
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


def test_the_launcher_imports_neither_numpy_nor_the_core():
    modules = loaded_after("import hevcpp._cli")
    assert "hevcpp._cli" in modules
    assert not {m for m in modules if m == "numpy" or m.startswith(("numpy.", "hevcpp._core", "hevcpp.simulation"))}


def test_import_hevcpp_is_lazy_and_every_name_resolves():
    assert "numpy" not in loaded_after("import hevcpp")
    modules = loaded_after("import hevcpp; hevcpp.simulate")
    assert {"numpy", "hevcpp._core", "hevcpp.simulation"} <= modules
    for name in hevcpp.__all__:
        assert getattr(hevcpp, name) is not None, name
    assert set(hevcpp.__all__) <= set(dir(hevcpp))
    with pytest.raises(AttributeError, match="no_such_name"):
        hevcpp.no_such_name  # noqa: B018
    star = {}
    exec("from hevcpp import *", star)
    assert "benchmark_optimize" in star and "ParallelProblem" in star


@pytest.mark.parametrize("code", ["from hevcpp import _core", "import hevcpp._core as _core",
                                  "from hevcpp._core import vehicle_presets, data_root; import hevcpp._core as _core"])
def test_the_core_finds_the_packaged_data_through_any_import_path(code):
    out = python(code + "\nprint(len(_core.vehicle_presets()), _core.data_root())")
    assert out.returncode == 0, out.stderr
    count, root = out.stdout.split(maxsplit=1)
    assert int(count) >= 12
    packaged = Path(hevcpp.__file__).parent / "data"
    if (packaged / "maps" / "vehicles").is_dir():
        assert Path(root.strip()) == packaged


@pytest.mark.skipif(not BINARY.exists(), reason="the compiled hevsim is not in the package")
def test_the_launcher_runs_the_compiled_program():
    via_launcher = python(LAUNCHER, "--version")
    direct = subprocess.run([str(BINARY), "--version"], capture_output=True, text=True, timeout=60)
    assert via_launcher.returncode == 0, via_launcher.stderr
    assert via_launcher.stdout == direct.stdout and direct.stdout.startswith("hevsim ")
    listing = python(LAUNCHER, "list")  # the data folder is found through the launcher too
    assert "parallel-ci" in listing.stdout


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_ctrl_c_in_the_launcher_ends_it_quietly():
    """A Ctrl-C that arrives while the launcher's own code runs (here: just before the exec) ends
    it with the signal's status and no KeyboardInterrupt traceback."""
    code = ("import os, signal, time\nimport hevcpp._cli as cli\n"
            "def interrupted_exec(*args):\n    os.kill(os.getpid(), signal.SIGINT)\n    time.sleep(5)\n"
            "cli.os.execve = interrupted_exec\ncli.main()")
    out = python(code, "--version")
    assert out.returncode == -signal.SIGINT
    assert "Traceback" not in out.stderr and "KeyboardInterrupt" not in out.stderr


def test_the_licence_ships_with_the_package():
    root = Path(__file__).resolve().parent.parent
    assert "BSD 3-Clause License" in (root / "LICENSE").read_text()
    assert "Copyright (c) 2026, the hevcpp developers" in (root / "LICENSE").read_text()
    try:
        files = importlib.metadata.files("hevcpp")
    except importlib.metadata.PackageNotFoundError:
        files = None
    if files is not None and os.environ.get("PYTHONPATH") is None:  # an installed wheel
        assert any(f.name == "LICENSE" for f in files), "LICENSE is missing from the wheel's metadata"
