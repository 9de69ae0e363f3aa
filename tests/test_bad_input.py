"""Bad input files: each is an InputError that names the file, the field and the rule; none
crashes, hangs or is silently ignored. Each case edits one value of a copy of a shipped file."""
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

import hevcpp

MAPS = Path(hevcpp.vehicle_path("conventional-ci")).resolve().parent.parent
HEVSIM = shutil.which("hevsim")


def component(tmp_path, name, edit=None):
    """A copy of the shipped component file `name` (e.g. engine_ci_1p7l) under tmp_path, edited."""
    src = json.loads((MAPS / f"{name}.json").read_text())
    if edit:
        edit(src)
    out = tmp_path / f"{name}.json"
    out.write_text(json.dumps(src))
    return out


def vehicle(tmp_path, preset, edit=None, file_name=None):
    """A copy of a shipped vehicle under tmp_path whose component paths still reach maps/."""
    src = json.loads((MAPS / "vehicles" / f"{preset}.json").read_text())
    for key in ("engine", "gearbox", "wheel", "machine", "traction_machine", "generator"):
        if key in src:
            src[key] = str((MAPS / "vehicles" / src[key]).resolve())
    if "battery" in src:
        src["battery"]["cell"] = str((MAPS / "vehicles" / src["battery"]["cell"]).resolve())
    if edit:
        edit(src)
    out = tmp_path / (file_name or f"{preset}.json")
    out.write_text(json.dumps(src))
    return out


def message(excinfo):
    return str(excinfo.value)


def assert_names(msg, *parts):
    for part in parts:
        assert part in msg, f"{part!r} not in {msg!r}"


# --- 1. physical ranges: the values that crashed a run now stop at load --------------------------

HUGE = [
    ("mass_kg", 1e308, "must be <= 100000 (range [50, 100000]; got 1e+308)"),
    ("cw_a_m2", 1e308, "must be <= 20 (range (0, 20]"),
    ("rolling_resistance", 1e308, "must be <= 0.1 (range [0, 0.1]"),
    ("air_density_kg_per_m3", 1e308, "must be <= 2 (range [0.5, 2]"),
    ("final_drive_ratio", 1e308, "must be <= 30 (range [0.2, 30]"),
    ("auxiliary_power_w", 1e308, "must be <= 50000 (range [0, 50000]"),
    ("final_drive_efficiency", 1e-308, "must be >= 0.5 (range [0.5, 1]; got 1e-308)"),
]


@pytest.mark.parametrize("key,value,rule", HUGE, ids=[h[0] for h in HUGE])
def test_vehicle_value_out_of_range(tmp_path, key, value, rule):
    car = vehicle(tmp_path, "conventional-ci", lambda j: j.__setitem__(key, value))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert_names(message(e), f"{car}: {key}: {rule}")


def test_clutch_engage_speed_out_of_range(tmp_path):
    car = vehicle(tmp_path, "conventional-ci", lambda j: j["launch"].__setitem__("clutch_engage_speed_rpm", 1e308))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert_names(message(e), f"{car}: launch.clutch_engage_speed_rpm: must be <= 30000 (range [0, 30000]")


def test_wheel_inertia_out_of_range(tmp_path):
    wheel = component(tmp_path, "wheel_205_55r16", lambda j: j.__setitem__("inertia_kg_m2", 1e308))
    car = vehicle(tmp_path, "conventional-ci", lambda j: j.__setitem__("wheel", str(wheel)))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert_names(message(e), f"{wheel}: inertia_kg_m2: must be <= 50 (range [0, 50]")


def test_hybrid_vehicle_values_out_of_range(tmp_path):
    car = vehicle(tmp_path, "series-ci", lambda j: j.__setitem__("mass_kg", 1e308))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.load_vehicle(car)
    assert_names(message(e), f"{car}: mass_kg: must be <= 100000")
    car = vehicle(tmp_path, "parallel-ci", lambda j: j["battery"].__setitem__("cells_in_series", 1e9))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.load_vehicle(car)
    assert_names(message(e), f"{car}: battery.cells_in_series: must be <= 10000")


def test_temperature_in_celsius_gets_a_hint(tmp_path):
    engine = component(tmp_path, "engine_ci_1p7l", lambda j: j["warmup"].__setitem__("cold_temperature_k", 25))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.Engine.load(str(engine))
    assert_names(message(e), f"{engine}: warmup.cold_temperature_k: must be >= 200", "looks like degrees Celsius")


@pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")
def test_cli_reports_a_huge_mass_and_exits_1(tmp_path):
    car = vehicle(tmp_path, "conventional-ci", lambda j: j.__setitem__("mass_kg", 1e308))
    out = subprocess.run([HEVSIM, "run", "--vehicle", str(car), "--cycle", "nedc"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 1
    assert f"{car}: mass_kg: must be <= 100000" in out.stderr


# --- 2. table errors name the real index ---------------------------------------------------------

def test_engine_table_error_names_row_and_column(tmp_path):
    engine = component(tmp_path, "engine_ci_1p7l", lambda j: j["fuel_g_per_s"][3].__setitem__(7, 1e308))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.Engine.load(str(engine))
    assert_names(message(e), f"{engine}: fuel_g_per_s[3][7]: must be <= 100 (range [0, 100]")


def test_gearbox_efficiency_error_names_gear_temperature_speed_torque(tmp_path):
    gearbox = component(tmp_path, "gearbox_6mt", lambda j: j["efficiency"][2][1][4].__setitem__(5, 2.0))
    car = vehicle(tmp_path, "conventional-ci", lambda j: j.__setitem__("gearbox", str(gearbox)))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert_names(message(e), f"{gearbox}: efficiency[2][1][4][5]: must be <= 1 (range [0.01, 1]; got 2)")


# --- 3. directories and encodings ----------------------------------------------------------------

def test_directory_given_as_vehicle_or_cycle(tmp_path):
    folder = tmp_path / "car.json"
    folder.mkdir()
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(folder, "nedc")
    assert_names(message(e), f"{folder}: (file): is a directory, not a file")
    cycle = tmp_path / "trip.csv"
    cycle.mkdir()
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate("conventional-ci", cycle)
    assert_names(message(e), f"{cycle}: (file): is a directory, not a file")


def test_component_path_too_long_to_look_up(tmp_path):
    car = vehicle(tmp_path, "series-si", lambda j: j.__setitem__("wheel", "x" * 300))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert_names(message(e), f"{car}: wheel: refers to a file that does not exist")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate("/" + "y" * 300 + ".json", "nedc")
    assert_names(message(e), "does not exist")


def test_ff_byte_in_a_string_value(tmp_path):
    car = vehicle(tmp_path, "conventional-ci")
    car.write_bytes(car.read_bytes().replace(b'"name": "conventional-ci"', b'"name": "conventional\xffci"'))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert_names(message(e), f"{car}: line 1, byte ", "is not valid UTF-8 (byte \\xFF)")


def test_deeply_nested_value_is_an_input_error_not_a_stack_overflow(tmp_path):
    engine = component(tmp_path, "engine_ci_1p7l", lambda j: j["speed_rpm"].__setitem__(1, "NESTED"))
    engine.write_text(engine.read_text().replace('"NESTED"', "[" * 100000 + "]" * 100000))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.Engine.load(str(engine))
    assert_names(message(e), f"{engine}: (file): nests arrays and objects deeper than 64 levels")


@pytest.mark.parametrize("kind", ["vehicle", "engine", "cycle"])
def test_byte_flipped_files_are_input_errors(tmp_path, kind):
    if kind == "vehicle":
        target = vehicle(tmp_path, "conventional-ci")
        run = lambda: hevcpp.simulate(target, "nedc")  # noqa: E731
    elif kind == "engine":
        target = component(tmp_path, "engine_ci_1p7l")
        run = lambda: hevcpp.Engine.load(str(target))  # noqa: E731
    else:
        target = tmp_path / "nedc.csv"
        shutil.copy(MAPS.parent / "cycles" / "nedc.csv", target)
        run = lambda: hevcpp.simulate("conventional-ci", target)  # noqa: E731
    original = target.read_bytes()
    for position in range(7, len(original), max(1, len(original) // 15)):
        flipped = bytearray(original)
        flipped[position] ^= 0xFF  # an ASCII byte becomes one that is not UTF-8
        target.write_bytes(bytes(flipped))
        with pytest.raises(hevcpp.InputError) as e:
            run()
        assert_names(message(e), str(target), "is not valid UTF-8")
        message(e).encode("utf-8")


# --- 4. cycle CSVs from spreadsheets ---------------------------------------------------------------

def test_a_key_set_twice_is_an_input_error(tmp_path):
    car = vehicle(tmp_path, "conventional-ci")
    text = car.read_text()
    car.write_text(text.replace('"launch": {', '"launch": {"clutch_engage_speed_rpm": 1100, ', 1))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert_names(message(e), f"{car}: launch.clutch_engage_speed_rpm: appears twice")


def test_derating_bands_that_overlap_name_the_key_once(tmp_path):
    car = vehicle(tmp_path, "parallel-ci", lambda j: j["battery"].__setitem__("soc_derating_band", 0.4))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate(car, "nedc")
    assert message(e).startswith(f"{car}: battery.soc_derating_band: must fit twice inside the SOC window")


def nedc_lines():
    return (MAPS.parent / "cycles" / "nedc.csv").read_text().splitlines()


def test_cycle_with_bom_and_semicolons_runs_like_the_original(tmp_path):
    reference = hevcpp.simulate("conventional-ci", "nedc", history=False).totals.fuel_g
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + "\n".join(nedc_lines()).encode() + b"\n")
    assert hevcpp.simulate("conventional-ci", bom, history=False).totals.fuel_g == reference
    semi = tmp_path / "semi.csv"
    semi.write_text("\r\n".join(line.replace(",", ";").replace(".", ",") for line in nedc_lines()) + "\r\n")
    assert hevcpp.simulate("conventional-ci", semi, history=False).totals.fuel_g == reference


def test_subnormal_speed_is_standstill(tmp_path):
    lines = nedc_lines()
    header, rows = lines[0], lines[1:]
    v = header.split(",").index("speed_kmh")
    assert float(rows[0].split(",")[v]) == 0.0
    cells = rows[0].split(",")
    cells[v] = "1e-320"
    noisy = tmp_path / "noisy.csv"
    noisy.write_text("\n".join([header, ",".join(cells), *rows[1:]]) + "\n")
    run = hevcpp.simulate("conventional-ci", noisy, history=False)
    reference = hevcpp.simulate("conventional-ci", "nedc", history=False)
    assert run.audit.not_supplied == reference.audit.not_supplied  # finite: 1e-320 km/h is read as 0
    assert run.totals.fuel_g == reference.totals.fuel_g


def test_ambiguous_decimal_comma(tmp_path):
    cycle = tmp_path / "amb.csv"
    cycle.write_text("time_s;speed_kmh\n0;0\n1;1.234,5\n")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.load_cycle(cycle)
    assert_names(message(e), f"{cycle}: line 3, speed_kmh: is ambiguous")


def test_cycle_that_never_moves(tmp_path):
    cycle = tmp_path / "still.csv"
    cycle.write_text("time_s,speed_kmh\n0,0\n1,0\n")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate("conventional-ci", cycle)
    assert_names(message(e), f"{cycle}: speed_kmh: is 0 throughout")


def test_cycle_that_only_creeps_below_standstill_never_moves(tmp_path):
    cycle = tmp_path / "creep.csv"
    cycle.write_text("time_s,speed_kmh\n0,0\n1,1e-9\n2,2e-9\n")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate("conventional-ci", cycle)
    assert_names(message(e), f"{cycle}: speed_kmh: is 0 throughout")


def test_huge_time_step(tmp_path):
    cycle = tmp_path / "slow.csv"
    cycle.write_text("time_s,speed_kmh\n0,0\n1000000,0\n2000000,0\n")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate("parallel-ci", cycle)
    assert_names(message(e), f"{cycle}: line 3, time_s: the time step must be in [0.001, 10] s (got 1000000 s)")


# --- 5. accepted-and-ignored inputs are errors -----------------------------------------------------

def test_machine_torque_axis_without_zero(tmp_path):
    def no_zero(j):
        axis = j["torque_nm"]
        middle = axis.index(0)
        axis[middle] = 0.5 * axis[middle + 1]
    machine = component(tmp_path, "machine_pm_30kw", no_zero)
    car = vehicle(tmp_path, "parallel-ci", lambda j: j.__setitem__("machine", str(machine)))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.load_vehicle(car)
    assert_names(message(e), f"{machine}: torque_nm: must contain 0")


@pytest.mark.parametrize("preset", ["parallel-ci", "series-si-plugin"])
def test_stop_start_on_a_hybrid(tmp_path, preset):
    car = vehicle(tmp_path, preset, lambda j: j.__setitem__("stop_start", True))
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.load_vehicle(car)
    assert_names(message(e), f"{car}: stop_start: is for conventional cars only")


def strategy_file(tmp_path, parameters, name="params.json"):
    out = tmp_path / name
    out.write_text(json.dumps({"format": "hevcpp-strategy", "format_version": 1, "strategy": "ecms",
                               "architecture": "parallel", "parameters": parameters}))
    return out


def test_cs_start_soc_on_a_car_that_is_not_a_plug_in(tmp_path):
    params = strategy_file(tmp_path, {"s": 2.5, "cs_start_soc": 0.3})
    problem = hevcpp.parallel_problem("parallel-ci", "nedc")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.run_strategy(problem, params)
    assert_names(message(e), f"{params}: parameters.cs_start_soc: is for plug-in hybrids only",
                 "parallel-ci is not one")
    result, _, _ = hevcpp.run_strategy(hevcpp.parallel_problem("parallel-ci-plugin", "nedc"), params)
    assert result.totals.fuel_g > 0


def test_cycle_gear_the_gearbox_does_not_have(tmp_path):
    lines = nedc_lines()
    rows = [lines[0] + ",gear"] + [line + ",0" for line in lines[1:]]
    rows[40] = rows[40][:-1] + "99"  # line 41 of the file
    cycle = tmp_path / "geared.csv"
    cycle.write_text("\n".join(rows) + "\n")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate("conventional-ci", cycle)
    assert_names(message(e), f"{cycle}: line 41, gear: must be a whole number in [0, 30] (got 99)")
    rows[40] = rows[40][:-2] + "7"
    cycle.write_text("\n".join(rows) + "\n")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.simulate("conventional-ci", cycle)
    assert_names(message(e), f"{cycle}: line 41, gear: names gear 7, the gearbox has 6 gears")


@pytest.mark.parametrize("candidates", [1e9, 1000000000, 1002])
def test_candidates_capped(tmp_path, candidates):
    params = strategy_file(tmp_path, {"s": 2.5, "candidates": candidates})
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.StrategyParams.load(str(params))
    assert_names(message(e), f"{params}: parameters.candidates: must be <= 1001 (range [2, 1001]")


def test_strategy_parameter_out_of_range(tmp_path):
    params = strategy_file(tmp_path, {"s": 1e308})
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.StrategyParams.load(str(params))
    assert_names(message(e), f"{params}: parameters.s: must be <= 1000 (range [0, 1000]")


# --- documented ranges are the code's ranges ------------------------------------------------------

DOCS = Path(__file__).resolve().parent.parent / "docs" / "file-formats.md"
RANGE = re.compile(r"^([\[(])\s*([-+0-9.e]+),\s*([-+0-9.e]+)\s*([\])])$")
# section of docs/file-formats.md → (vehicle preset, the vehicle key naming the component file or None)
SECTIONS = {
    "Engine": ("conventional-ci", "engine"), "Electric machine": ("parallel-ci", "machine"),
    "Battery cell": ("parallel-ci", "battery.cell"), "Gearbox": ("conventional-ci", "gearbox"),
    "Wheel": ("conventional-ci", "wheel"), "Vehicle": ("conventional-ci", None),
    "Parallel hybrids": ("parallel-ci", None), "Series hybrids": ("series-ci", None),
}


def documented_ranges():
    """(section, object or None, key, range) of every table row whose range is one interval."""
    rows, section, obj = [], None, None
    for line in DOCS.read_text().splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip()
            section = next((s for s in SECTIONS if title.startswith(s)), None)
            obj = None
        elif re.match(r"^`(\w+)`( \(.*\))?:$", line):  # "`warmup` (SPEC §2.1):" opens an object's table
            obj = re.match(r"^`(\w+)`", line).group(1)
        elif section and line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if len(cells) < 4 or "*or*" in cells[0] or not RANGE.match(cells[2]):
                continue
            for key in re.findall(r"`(\w+)`", cells[0]):
                rows.append((section, obj, key, cells[2]))
    return rows


def parse_range(text):
    m = RANGE.match(text)
    return m.group(1), float(m.group(2)), float(m.group(3)), m.group(4)


def first_number_path(value):
    """Index path to the first number inside nested lists (empty for a number)."""
    path = []
    while isinstance(value, list):
        path.append(0)
        value = value[0]
    return path


ROWS = documented_ranges()


def test_the_documentation_lists_ranges():
    assert len(ROWS) > 60


@pytest.mark.parametrize("section,obj,key,documented", ROWS, ids=[f"{r[0]}:{r[1] or ''}.{r[2]}" for r in ROWS])
def test_documented_range_is_the_checked_range(tmp_path, section, obj, key, documented):
    preset, component_key = SECTIONS[section]
    src = MAPS / "vehicles" / f"{preset}.json"
    target = json.loads(src.read_text())
    if component_key:
        holder, _, leaf = component_key.rpartition(".")
        parent = target[holder] if holder else target
        target = json.loads((src.parent / parent[leaf]).read_text())
    node = target[obj] if obj else target
    if key not in node or isinstance(node[key], (str, bool)):
        pytest.skip(f"{key} is not a number in {preset}")
    _, lo, hi, _ = parse_range(documented)
    outside = hi + max(1.0, abs(hi))
    path = first_number_path(node[key])
    if path:
        leaf_list = node[key]
        for i in path[:-1]:
            leaf_list = leaf_list[i]
        leaf_list[path[-1]] = outside
    else:
        node[key] = outside

    def edit(j):
        if not component_key:
            j.clear()
            j.update(target)
            for k in ("engine", "gearbox", "wheel", "machine", "traction_machine", "generator"):
                if k in j:
                    j[k] = str((MAPS / "vehicles" / j[k]).resolve())
            if "battery" in j:
                j["battery"]["cell"] = str((MAPS / "vehicles" / j["battery"]["cell"]).resolve())
            return
        name = tmp_path / "component.json"
        name.write_text(json.dumps(target))
        holder, _, leaf = component_key.rpartition(".")
        (j[holder] if holder else j)[leaf] = str(name)

    car = vehicle(tmp_path, preset, edit, file_name="car.json")
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.load_vehicle(car)
    m = re.search(r"\(range ([\[(])([^,]+), ([^\])]+)([\])]);", message(e))
    assert m, message(e)
    assert (m.group(1), float(m.group(2)), float(m.group(3)), m.group(4)) == parse_range(documented), message(e)
    assert f"{'.'.join(filter(None, [obj, key]))}" in message(e)
