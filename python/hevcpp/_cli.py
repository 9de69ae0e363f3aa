"""Console entry point: runs the compiled `hevsim` shipped inside the package."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def main() -> None:
    here = Path(__file__).resolve().parent
    exe = here / "bin" / "hevsim"
    if not exe.exists():
        sys.exit(f"hevsim: the compiled program is missing from the installation ({exe})")
    env = dict(os.environ)
    env.setdefault("HEVCPP_DATA", str(here / "data"))
    os.execve(str(exe), [str(exe), *sys.argv[1:]], env)
