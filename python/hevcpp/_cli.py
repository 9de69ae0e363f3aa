"""Console entry point: runs the compiled `hevsim` shipped inside the package.

It imports nothing but os, sys and signal (not numpy, not the compiled core), so that a call
costs the interpreter's start and one exec. The exceptions are `hevsim study ...` (the study
runner is Python, hevcpp.study), `hevsim table noise` (thesis Tab. 4.3 calibrates and plots in
Python, hevcpp.studies), `hevsim table oop` (thesis Tab. 4.2, the benchmark optimizer per OOP
cube, hevcpp.studies) and `hevsim import fastsim ...` (hevcpp.io reads FASTSim's YAML): they run
here instead of the C++ program.
"""
import os
import signal
import sys


def main() -> None:
    if sys.argv[1:2] == ["study"]:
        # Studies run in Python (process pool, Dask, SQLite, pandas): see hevcpp.study. Only this
        # subcommand imports more than the standard library.
        from .study.__main__ import main as study_main

        sys.exit(study_main(sys.argv[2:]))
    if sys.argv[1:3] == ["table", "noise"]:
        # Thesis Tab. 4.3 calibrates strategies and plots in Python: see hevcpp.studies.noise_study.
        from .studies import noise_table_main

        sys.exit(noise_table_main(sys.argv[3:]))
    if sys.argv[1:3] == ["table", "oop"]:
        # Thesis Tab. 4.2 runs the benchmark optimizer per OOP cube: see hevcpp.studies.oop_variant_study.
        from .studies import oop_table_main

        sys.exit(oop_table_main(sys.argv[3:]))
    if sys.argv[1:3] == ["import", "fastsim"]:
        # The FASTSim import reads YAML in Python (PyYAML): see hevcpp.io.
        from .io import main as import_main

        sys.exit(import_main(sys.argv[3:]))
    # A Ctrl-C before the exec ends the launcher quietly with the signal's own status, as it
    # would end the program itself (no KeyboardInterrupt traceback).
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    # abspath, not realpath: a package staged with links to its sources keeps its own bin/
    here = os.path.dirname(os.path.abspath(__file__))
    exe = os.path.join(here, "bin", "hevsim")
    if not os.path.exists(exe):
        sys.exit(f"hevsim: the compiled program is missing from the installation ({exe})")
    env = dict(os.environ)
    env.setdefault("HEVCPP_DATA", os.path.join(here, "data"))
    os.execve(exe, [exe, *sys.argv[1:]], env)
