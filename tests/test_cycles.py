"""The shipped driving cycles (cycles/*.csv) and the NEDC build; pure Python, no compiled package."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CYCLES = REPO / "cycles"
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "cycles"

# Load the script as a module by path: cycles/ is not a package.
_spec = importlib.util.spec_from_file_location("generate_cycles", CYCLES / "generate_cycles.py")
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)

# file -> (samples, distance km) from the table in shared PROVENANCE.md
PROVENANCE = {
    "nedc.csv": (1181, 11.013),
    "artemis-urban.csv": (994, 4.870),
    "artemis-road.csv": (1083, 17.272),
    "artemis-motorway-150.csv": (1069, 29.545),
    "artemis-motorway-130.csv": (1069, 28.736),
    "wltc-3b.csv": (1801, 23.266),
    "udds.csv": (1370, 11.990),
    "hwfet.csv": (766, 16.507),
    "us06.csv": (601, 12.888),
}
ECE_S, EUDC_START = 195, 780


def read(path):
    """(t, v) of a cycle file; asserts the exact plain header the C++ loader expects."""
    lines = Path(path).read_text().splitlines()
    assert lines[0] == "time_s,speed_kmh", f"{path}: line 1"
    a = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    return a[:, 0], a[:, 1]


def distance_km(t, v):
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t))) / 3600.0  # trapezoid, km/h * s


def need_shared(name):
    if not (SHARED / name).is_file():
        pytest.skip(f"{SHARED / name} not available")
    return SHARED / name


def test_nedc_build_matches_shared_trace():
    t_ref, v_ref = read(need_shared("nedc.csv"))
    t, v = gen.build_nedc()
    np.testing.assert_array_equal(t, t_ref)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-6)


def test_shipped_nedc_is_current_build():
    # Catches a hand edit of cycles/nedc.csv or a table change without rerunning the script.
    assert (CYCLES / "nedc.csv").read_text() == gen.nedc_csv_text()


def test_nedc_hand_checkable_facts():
    t, v = gen.build_nedc()
    assert len(t) == 1181 and t[0] == 0 and t[-1] == 1180
    ece = v[: ECE_S + 1]
    for k in range(1, 4):  # four identical ECE-15 repetitions
        np.testing.assert_array_equal(v[k * ECE_S: (k + 1) * ECE_S + 1], ece)
    assert distance_km(t[: ECE_S + 1], ece) == pytest.approx(1.0146, abs=1e-3)
    assert distance_km(t[EUDC_START:], v[EUDC_START:]) == pytest.approx(6.955, abs=2e-3)
    assert distance_km(t, v) == pytest.approx(11.013, abs=2e-3)
    # Chosen gear-change variant: 35 -> 33.5 -> 32 km/h at t = 176..178 s of each ECE.
    assert list(ece[176:179]) == [35, 33.5, 32]
    # EUDC top speed 120 km/h held from 336 s to 346 s after its start, and nowhere else.
    top = np.flatnonzero(v == 120)
    assert v.max() == 120 and list(top) == list(range(EUDC_START + 336, EUDC_START + 347))
    # Idle: 60 s per ECE and 2 x 20 s in the EUDC = 280 s, counted as steps standing still.
    standing = (v[1:] == 0) & (v[:-1] == 0)
    assert standing[:ECE_S].sum() == 60
    assert standing.sum() == 280


@pytest.mark.parametrize("src,dst", sorted(gen.COPIES.items()))
def test_shipped_copy_identical_to_shared(src, dst):
    assert (CYCLES / dst).read_bytes() == need_shared(src).read_bytes()


@pytest.mark.parametrize("name", sorted(PROVENANCE))
def test_shipped_file_valid_and_matches_provenance(name):
    t, v = read(CYCLES / name)
    np.testing.assert_array_equal(t, np.arange(len(t)))  # starts at 0, uniform 1 s
    assert np.all(np.isfinite(v)) and np.all(v >= 0)
    samples, dist = PROVENANCE[name]
    assert len(t) == samples
    assert distance_km(t, v) == pytest.approx(dist, abs=2e-3)


def test_exactly_nine_shipped_cycles():
    assert sorted(p.name for p in CYCLES.glob("*.csv")) == sorted(PROVENANCE)


def test_every_third_party_trace_ships_with_its_licence_text():
    """Each shipped trace but the NEDC (built here) is named in the README's licence table beside
    a licence text in cycles/LICENSES/ that names its copyright holder."""
    readme = (CYCLES / "README.md").read_text()
    rows = [line for line in readme.splitlines() if line.startswith("| `") and "LICENSES/" in line]
    covered = {}
    for row in rows:
        files, _, texts = (cell.strip() for cell in row.strip("|").split("|"))
        for text in [t.strip("`") for t in texts.split() if t.startswith("`LICENSES/")]:
            assert (CYCLES / text).read_text().strip(), text
        for pattern in [f.strip("`,") for f in files.split() if f.startswith("`")]:
            for path in CYCLES.glob(pattern):
                covered[path.name] = texts
    shipped = {p.name for p in CYCLES.glob("*.csv")}
    assert shipped - set(covered) == {"nedc.csv"}
    assert "Paul Scherrer Institut" in (CYCLES / "LICENSES/carculator_utils-BSD-3-Clause.txt").read_text()
    assert "Alliance for Sustainable Energy" in (CYCLES / "LICENSES/fastsim-NOTICE.txt").read_text()
