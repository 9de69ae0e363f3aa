"""The file fuzzer (benchmarks/fuzz.py) over a bounded number of cases: every mutated input file
or option gives an InputError or a sound result; no crash, hang, other exception or unsound
success. On failure the reproducers are printed (replay one with
`python benchmarks/fuzz.py --replay SEED INDEX --out DIR`)."""
import importlib.util
import json
import os
import random
import sys
from pathlib import Path

import pytest

pytest.importorskip("hevcpp")

ROOT = Path(__file__).resolve().parents[1]
CASES = int(os.environ.get("HEVCPP_FUZZ_CASES", "1000"))   # about 40 s on 2 cores
SEED = int(os.environ.get("HEVCPP_FUZZ_SEED", "2026"))


def _load_engine():
    spec = importlib.util.spec_from_file_location("hevcpp_fuzz", ROOT / "benchmarks" / "fuzz.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


fuzz = _load_engine()


def test_cases_are_reproducible_from_seed_and_index():
    a, b = fuzz.make_case(SEED, 17), fuzz.make_case(SEED, 17)
    assert a["files"] == b["files"] and a["mutations"] == b["mutations"] and a["options"] == b["options"]
    assert fuzz.make_case(SEED, 18)["mutations"] != a["mutations"] or fuzz.make_case(SEED, 18)["vehicle"] != a["vehicle"]


def test_case_generation_never_fails():
    for index in range(500):  # a fault here would show up as an "other_exception" of stage "fuzzer"
        case = fuzz.make_case(SEED + 1, index)
        assert case["mutations"] and (case["files"] or case["target"] == "options")


def test_every_shipped_file_kind_is_mutated():
    targets = {fuzz.make_case(SEED, i)["target"] for i in range(400)}
    assert {"vehicle", "engine", "gearbox", "wheel", "machine", "traction_machine", "generator", "cell", "cycle",
            "strategy", "options"} <= targets


def test_strict_json_check_names_the_fault():
    assert fuzz.strict_json_fault(b'{"a": 1}') is None
    assert fuzz.strict_json_fault(b'\xef\xbb\xbf{"a": 1}') is None
    assert "duplicate key" in fuzz.strict_json_fault(b'{"a": 1, "a": 2}')
    assert "NaN" in fuzz.strict_json_fault(b'{"a": NaN}')
    assert fuzz.strict_json_fault(b'{"a": 1} x') is not None
    assert fuzz.strict_json_fault(b'{"a": "\xff"}') == "not valid UTF-8"


def test_unsound_results_are_caught():
    window = (0.2, 0.8)
    good = {"objective": 1.0, "fuel_kg": 0.1, "nox_kg": 0.0, "final_soc": 0.5, "not_supplied_share": 0.0,
            "saturated_j": 0.0}
    fuzz.check_evaluation(type("E", (), good)(), window, "e")
    for field, value in (("final_soc", 0.1919), ("not_supplied_share", 1.28), ("fuel_kg", float("nan")),
                         ("nox_kg", -1e-3)):
        with pytest.raises(fuzz.Bad, match=field):
            fuzz.check_evaluation(type("E", (), {**good, field: value})(), window, "e")


def test_fuzzed_files_give_input_errors_or_sound_results(tmp_path):
    report = fuzz.fuzz(CASES, seed=SEED, workers=2, timeout=10.0, out=tmp_path)
    counts = report["counts"]
    assert sum(counts.values()) == CASES
    # the mutations must reach the kernels, not only the loaders' first checks
    assert counts["ok"] > CASES // 10 and counts["input_error"] > CASES // 4
    failures = {k: counts[k] for k in fuzz.FAILURES if counts[k]}
    assert not failures, f"{failures}; reproducers:\n" + json.dumps(report["signatures"], indent=2)
