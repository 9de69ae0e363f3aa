"""Thesis Tab. 4.2 (oop_variant_study): every OOP-cube variant is optimized to a charge-balanced
end, compared with the conventional baseline, and a car without an OOP cube is refused."""
import csv

import pytest

import hevcpp
from hevcpp import _core
from hevcpp.studies import CHARGE_BALANCE_TOLERANCE, THESIS_TAB42_PCT, VARIANT_LABELS


def _ece():
    """The first ECE of NEDC (195 s): short enough for a whole-table run in seconds."""
    nedc = hevcpp.load_cycle("nedc")
    return _core.Cycle.from_speeds("ece", nedc.dt, list(nedc.speed_m_s)[:196])


def test_every_variant_ends_charge_balanced_beside_the_thesis_value(tmp_path):
    rows = hevcpp.oop_variant_study("series-ci", _ece(), seconds=0.5, population=20, max_evaluations=200,
                                    out=tmp_path / "tab42")
    assert [r["variant"] for r in rows] == list(VARIANT_LABELS.values())
    target = hevcpp.series_problem("series-ci", _ece()).soc_target
    for r, thesis in zip(rows, THESIS_TAB42_PCT.values()):
        assert abs(r["final_soc"] - target) <= CHARGE_BALANCE_TOLERANCE, r
        assert r["charge_balanced"] == "yes"
        assert r["note"] == ""  # the ECE is driven in full: no energy left unsupplied
        assert r["thesis_pct"] == thesis
        assert r["diff_pts"] == pytest.approx(r["reduction_pct"] - thesis)
        # a series hybrid on the ECE burns less than the conventional car without Stop&Start
        assert r["reduction_pct"] < 0.0
    with (tmp_path / "tab42.csv").open() as f:
        assert len(list(csv.DictReader(f))) == 5
    md = (tmp_path / "tab42.md").read_text()
    assert "| OOP cube | CO2 [g/km] |" in md and "hevsim table oop" in md and "spread" in md


def test_a_car_without_an_oop_cube_is_refused_naming_the_field():
    with pytest.raises(hevcpp.InputError, match=r"^parallel-ci: architecture: the OOP-cube study needs a series"):
        hevcpp.oop_variant_study("parallel-ci", _ece(), seconds=0.1)


def test_the_launcher_runs_table_oop_in_python(monkeypatch, capsys):
    from hevcpp._cli import main

    monkeypatch.setattr("sys.argv", ["hevsim", "table", "oop", "--help"])
    with pytest.raises(SystemExit) as end:
        main()
    assert end.value.code == 0
    assert "Tab. 4.2" in capsys.readouterr().out
