"""File fuzzer: mutated input files and options must give an InputError or a sound result.

    python benchmarks/fuzz.py --cases N [--seed S] [--workers W] [--out DIR] [--timeout S] [--progress N]
    python benchmarks/fuzz.py --replay SEED INDEX [--keep K ...] [--out DIR]

Every case takes one shipped vehicle (maps/vehicles/*.json) with its component files, one
shipped cycle (cycles/*.csv), for hybrids sometimes a strategy parameter file (the defaults of
one strategy, written at run time) and a set of simulation options, and mutates ONE of them
(one to three mutations): key deletion, type swaps, NaN/±Inf as JSON tokens and as strings,
huge/tiny/negative/scaled values, ragged or reordered tables, duplicated and unknown keys, wrong
component paths, whole-file truncation, byte flips and non-UTF-8 bytes; for cycles row
deletion, swapped columns, non-monotonic or scaled time, BOM, `;` and more; for options bad
temperatures, SOCs, weights, thread counts, control vectors and population layouts. The set is
written to a temporary folder (the vehicle's component paths point into it) and run:
`hevcpp.simulate` (conventional cars sometimes also `simulate_forward`), for hybrids the problem
construction, `evaluate`, `evaluate_rule`, `evaluate_batch` of a few random genomes and
sometimes `Problem.simulate` and a strategy run, and sometimes `hevsim run` on the same files.
A case is reproducible from (seed, index) alone.

Outcomes: `input_error` (hevcpp.InputError, or exit code 1 of hevsim: fine), `ok` (fine only
when every output is finite, the SOC stays within the car's [soc_min, soc_max], energy not
supplied is within [0, 100] %, fuel and NOx are >= 0 and the energy audit closes; otherwise
`bad_success`), `other_exception` (any other exception, or another exit code of hevsim),
`crash` (a signal, or a worker that exits under a case) and `hang` (one call of a case ran past
--timeout). Cases run in worker processes that execute many cases each; a crash or a hang kills
only that worker, which is restarted. A file that is not strict JSON (duplicate keys, say) but
loads is counted apart as `lax_accepts`, not as a failure. The JSON printed at the end gives
counts per outcome, cases/s, wall time, and per failure signature its count and one reproducer:
the case with the fewest mutations, shrunk to its single guilty mutation where one alone fails
the same way; with --out DIR its files and case.json are written to DIR/seedS-caseI/.

Long runs: `python benchmarks/fuzz.py --cases 100000 --workers 2 --seed 7 --progress 5000
--out build/fuzz-findings` (about 15 cases/s per worker on a loaded machine, 25-30 on an idle one,
so about an hour on two cores); a new --seed explores new cases, --start continues a seed.
`--replay SEED INDEX` reruns one case in this process and writes its files to --out. Run with
the package importable (installed, or PYTHONPATH=build/NAME/stage).
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import os
import random
import resource
import selectors
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAPS = ROOT / "maps"
CYCLES = ROOT / "cycles"
STRATEGIES = ("tlm-tot", "tlm-rec", "tlst", "ecms", "aecms")
COMPONENT_KEYS = ("engine", "gearbox", "wheel", "machine", "traction_machine", "generator")
OUTCOMES = ("ok", "input_error", "bad_success", "other_exception", "crash", "hang")
FAILURES = ("bad_success", "other_exception", "crash", "hang")
TOL = 1e-9                       # slack on the SOC window and on [0, 100] %
AUDIT_TOL = 1e-6                 # largest accepted energy-audit residual (share of the sources)
# Address-space cap of a worker: a runaway allocation fails there instead of exhausting the
# machine. Roomy enough for a thousand OpenMP threads with 8 MiB stacks each.
WORKER_MEMORY = 12 << 30

# ------------------------------------------------------------------------------------------
# Seeds: the shipped files, parsed once per process


class DupKey(str):
    """A key that compares unequal to every other, so that one dict serializes a key twice."""

    __hash__ = object.__hash__

    def __eq__(self, other):
        return self is other

    def __ne__(self, other):
        return self is not other


class Raw:
    """A token written verbatim into the JSON text (1e999, +1, 01, ...)."""

    def __init__(self, text: str):
        self.text = text

    def __repr__(self):
        text = self.text if len(self.text) <= 60 else f"{self.text[:24]}...{self.text[-24:]} ({len(self.text)} chars)"
        return f"Raw({text})"

    def __deepcopy__(self, memo):
        return self


_cache: dict = {}


def _json_file(path: Path):
    key = ("json", path)
    if key not in _cache:
        _cache[key] = json.loads(path.read_text(encoding="utf-8"))
    return _cache[key]


def vehicles() -> dict[str, dict]:
    """Per vehicle preset: its parsed file (component paths renamed to the staged names) and
    the role -> shipped file of each component."""
    if "vehicles" not in _cache:
        out = {}
        for path in sorted((MAPS / "vehicles").glob("*.json")):
            tree = copy.deepcopy(_json_file(path))
            roles = {}
            for key in COMPONENT_KEYS:
                if key in tree:
                    roles[key] = (path.parent / tree[key]).resolve()
                    tree[key] = f"{key}.json"
            roles["cell"] = (path.parent / tree["battery"]["cell"]).resolve() if "battery" in tree else None
            if roles["cell"] is None:
                del roles["cell"]
            else:
                tree["battery"]["cell"] = "cell.json"
            out[path.stem] = {"tree": tree, "roles": roles}
        _cache["vehicles"] = out
    return _cache["vehicles"]


def cycles() -> dict[str, list[list[str]]]:
    if "cycles" not in _cache:
        _cache["cycles"] = {p.stem: [line.split(",") for line in p.read_text().splitlines()]
                            for p in sorted(CYCLES.glob("*.csv"))}
    return _cache["cycles"]


def strategy_seed(vehicle: str, strategy: str) -> dict:
    """The default parameter file of `strategy` on the shipped `vehicle` (written by hevcpp)."""
    key = ("strategy", vehicle, strategy)
    if key not in _cache:
        import hevcpp

        problem = _build_problem(hevcpp, hevcpp.load_vehicle(str(MAPS / "vehicles" / f"{vehicle}.json")),
                                 hevcpp.load_cycle(str(CYCLES / "us06.csv")), default_options())
        with tempfile.TemporaryDirectory() as tmp:
            hevcpp.strategy_params(problem, strategy).save(f"{tmp}/s.json")
            _cache[key] = json.loads(Path(f"{tmp}/s.json").read_text())
    return _cache[key]


# ------------------------------------------------------------------------------------------
# Mutations. Each is drawn as data (op, where, value) and then applied, so that a case can be
# described and replayed.

FLOAT_POOL = (1e308, -1e308, 1e-308, 5e-324, 0.0, -0.0, -1.0, 1e9, -1e9, 1e15, 2.0 ** 63, 0.5, 1.5, 3)
NONFINITE = (math.nan, math.inf, -math.inf)
NONFINITE_TEXT = ("NaN", "nan", "Infinity", "-Infinity", "inf", "-inf", "1e999")
RAW_TOKENS = ("1e999", "-1e999", "1e-999", "-0", "+1", "01", ".5", "1.", "0x10", "18446744073709551616",
              "-9223372036854775809", "1E400")
STRING_POOL = ("", " ", "x", "parallel", "series", "conventional", "diesel", "gasoline", "Parallel", "tlm-tot",
               "ecms", "tlst", "hevcpp-engine", "hevcpp-vehicle", "hevcpp-strategy", "\u00fc\u00df", "\u0000",
               "1.5", "NaN", "x" * 5000)
SCALES = (-1.0, 10.0, 0.1, 1e3, 1e-3, 1e6, 1e-6, 2.0, 0.5)


def _other_type(rng: random.Random, value):
    pool = [0, 2.5, -7, "x", "", None, True, False, [], [1.0, 2.0], {}, {"a": 1}, [[1.0], [2.0]]]
    same = {bool: bool, int: int, float: float, str: str, list: list, dict: dict, type(None): type(None)}
    kind = same.get(type(value), type(value))
    return rng.choice([v for v in pool if type(v) is not kind])


def _pick_path(rng: random.Random, tree, stop: float = 0.25) -> list:
    """A random walk from the root: the path to the node a mutation acts on."""
    path, node = [], tree
    while isinstance(node, (dict, list)) and node:
        if path and rng.random() < stop:
            break
        key = rng.choice(list(node.keys())) if isinstance(node, dict) else rng.randrange(len(node))
        path.append(key)
        node = node[key]
    return path


def _get(tree, path):
    for k in path:
        tree = tree[k]
    return tree


def _replace(node, path, fn):
    """A copy of `node` with fn applied at `path`; only the containers along the path are copied."""
    if not path:
        return fn(node)
    if isinstance(node, dict):
        key = next((k for k in node if k == path[0]), None)
        if key is None:
            return node
        out = dict(node)
    elif isinstance(node, list) and isinstance(path[0], int) and path[0] < len(node):
        key, out = path[0], list(node)
    else:
        return node  # the path vanished under an earlier mutation: nothing to do
    out[key] = _replace(node[key], path[1:], fn)
    return out


def _draw_value_op(rng: random.Random, value):
    """(op, new value) for a leaf or a subtree."""
    r = rng.random()
    if isinstance(value, list) and value and r < 0.45:
        return _draw_array_op(rng, value)
    if isinstance(value, dict) and r < 0.3:
        return _draw_object_op(rng, value)
    if isinstance(value, str) and r < 0.5:
        return "string", rng.choice(STRING_POOL)
    if isinstance(value, bool) and r < 0.5:
        return "bool_flip", (not value)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and r < 0.7:
        k = rng.random()
        if k < 0.3:
            return "huge_tiny", rng.choice(FLOAT_POOL)
        if k < 0.65:  # often still valid: the kernels must stay sound for any value that passes
            return "scale", value * rng.choice(SCALES)
        if k < 0.75:
            return "int_edge", rng.choice((0, -1, 2 ** 31, 2 ** 63 - 1, 10 ** 6, 2.5, 1.0000001))
        return "raw_number", Raw(rng.choice(RAW_TOKENS))
    k = rng.random()
    if k < 0.05:  # a parser that recurses per level must stop before the stack does
        depth = rng.choice((65, 1000, 100000))
        return "deep_nesting", Raw("[" * depth + "1" + "]" * depth if rng.random() < 0.5
                                   else '{"a":' * depth + "1" + "}" * depth)
    if k < 0.35:
        return "type_swap", _other_type(rng, value)
    if k < 0.7:
        return "nonfinite_token", rng.choice(NONFINITE)
    return "nonfinite_string", rng.choice(NONFINITE_TEXT)


def _draw_array_op(rng: random.Random, arr: list):
    k = rng.randrange(9)
    n = len(arr)
    if k == 0:
        return "array_truncate", arr[: rng.randrange(n)]
    if k == 1:
        return "array_extend", arr + [copy.deepcopy(arr[-1])] * rng.choice((1, 2, 50))
    if k == 2:
        return "array_reverse", arr[::-1]
    if k == 3 and n >= 2:
        i, j = rng.sample(range(n), 2)
        out = list(arr)
        out[i], out[j] = out[j], out[i]
        return "array_swap", out
    if k == 4:
        i = rng.randrange(n)
        return "array_duplicate", arr[: i + 1] + [copy.deepcopy(arr[i])] + arr[i + 1:]
    if k == 5 and isinstance(arr[0], list):
        i = rng.randrange(n)
        row = arr[i]
        out = list(arr)
        out[i] = row[:-1] if row and rng.random() < 0.5 else row + row[-1:] if row else [1.0]
        return "ragged_row", out
    if k == 6:
        return "array_wrap", [arr]
    if k == 7:
        return "array_empty", []
    return "array_element_nonfinite", [math.nan if i == rng.randrange(n) else v for i, v in enumerate(arr)]


def _draw_object_op(rng: random.Random, obj: dict):
    k = rng.randrange(4)
    if k == 0:
        out = dict(obj)
        out[rng.choice(("bogus_key", "mass", "speed_rpms", "Soc_min", ""))] = rng.choice((1.0, "x", None, []))
        return "unknown_key", out
    if k == 1 and obj:
        name = rng.choice(list(obj.keys()))
        out = dict(obj)
        out[DupKey(name)] = rng.choice((obj[name], -1.0, math.nan, "x", 1e308))
        return "duplicate_key", out
    if k == 2:
        return "object_empty", {}
    return "object_to_array", list(obj.values())


def _draw_path_op(rng: random.Random, tree: dict):
    """A component path pointing at nothing, a folder, a device, or the wrong kind of file."""
    keys = [k for k in COMPONENT_KEYS if k in tree] + (["battery.cell"] if "battery" in tree else [])
    if not keys:  # an earlier mutation took them away
        return {"op": "delete", "path": _pick_path(rng, tree)}
    key = rng.choice(keys)
    target = rng.choice(("missing.json", ".", "..", "", "/dev/null", "/dev/zero", "cycle.csv", "vehicle.json",
                         "engine.json", "gearbox.json", "wheel.json", "cell.json", "/", "x" * 300))
    return {"op": "component_path", "path": key.split("."), "value": target}


def draw_tree_mutation(rng: random.Random, tree, role: str) -> dict:
    if role == "vehicle" and isinstance(tree, dict) and rng.random() < 0.1:
        return _draw_path_op(rng, tree)
    if rng.random() < 0.15:
        return {"op": "delete", "path": _pick_path(rng, tree, stop=0.4)}
    params = tree.get("parameters") if isinstance(tree, dict) else None
    if role == "strategy" and isinstance(params, dict) and params and rng.random() < 0.7:
        path = ["parameters", rng.choice(list(params))]   # the values the strategy runs on
    else:
        path = _pick_path(rng, tree)
    op, value = _draw_value_op(rng, _get(tree, path))
    return {"op": op, "path": path, "value": value}


def apply_tree_mutation(tree, m: dict):
    if m["op"] == "delete":
        *parent, last = m["path"] or [None]
        if last is None:
            return {}

        def drop(node):
            if isinstance(node, dict):
                return {k: v for k, v in node.items() if k != last}
            return [v for i, v in enumerate(node) if i != last] if isinstance(node, list) else node
        return _replace(tree, parent, drop)
    return _replace(tree, m["path"], lambda _old: m["value"])


def draw_byte_mutation(rng: random.Random, size: int) -> dict:
    k = rng.randrange(8)
    pos = rng.randrange(max(size, 1))
    if k == 0:
        return {"op": "truncate", "at": pos}
    if k in (1, 2):
        return {"op": "byte_flip", "at": [rng.randrange(max(size, 1)) for _ in range(rng.randint(1, 4))],
                "bytes": [rng.randrange(256) for _ in range(4)]}
    if k == 3:
        return {"op": "non_utf8", "at": pos, "bytes": rng.choice((b"\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\x80",
                                                                  b"\xf8\x88\x80\x80\x80", b"\xc0\xaf")).hex()}
    if k == 4:
        return {"op": "bom"}
    if k == 5:
        return {"op": "nul_byte", "at": pos}
    if k == 6:
        return {"op": "trailing_garbage", "bytes": rng.choice(("}", "x", "\n\n", "{}", "\u00e9")).encode().hex()}
    return {"op": "empty_file"}


def apply_byte_mutation(data: bytes, m: dict) -> bytes:
    op = m["op"]
    if op == "truncate":
        return data[: m["at"]]
    if op == "byte_flip":
        b = bytearray(data)
        for i, at in enumerate(m["at"]):
            if at < len(b):
                b[at] = m["bytes"][i]
        return bytes(b)
    if op == "non_utf8":
        return data[: m["at"]] + bytes.fromhex(m["bytes"]) + data[m["at"]:]
    if op == "bom":
        return b"\xef\xbb\xbf" + data
    if op == "nul_byte":
        return data[: m["at"]] + b"\x00" + data[m["at"]:]
    if op == "trailing_garbage":
        return data + bytes.fromhex(m["bytes"])
    return b""


def dump_json(tree, raw: bool = False) -> bytes:
    """Compact JSON (NaN and Infinity as tokens); with `raw`, Raw values are written verbatim."""
    raws: list[str] = []

    def mark(node):
        if isinstance(node, Raw):
            raws.append(node.text)
            return f"@@RAW{len(raws) - 1}@@"
        if isinstance(node, dict):
            return {k: mark(v) for k, v in node.items()}
        if isinstance(node, list):
            return [mark(v) for v in node]
        return node

    text = json.dumps(mark(tree) if raw else tree, ensure_ascii=False)
    for i, token in enumerate(raws):
        text = text.replace(f'"@@RAW{i}@@"', token)
    return text.encode("utf-8", errors="surrogatepass")


# ---- cycles (rows of text cells, the header first)

def _num(x: float) -> str:
    return repr(float(x)) if not float(x).is_integer() or abs(x) >= 1e15 else str(int(x))


def draw_csv_mutation(rng: random.Random, rows: list[list[str]]) -> dict:
    n = max(len(rows), 2)  # row indices are folded into the rows there are when applied
    k = rng.randrange(17)
    if k == 0:
        start = rng.randrange(1, n)
        return {"op": "delete_rows", "start": start, "count": rng.choice((1, 1, 5, n))}
    if k == 1:
        return {"op": "delete_header"}
    if k == 2:
        return {"op": "swap_columns"}
    if k == 3:
        return {"op": "non_monotonic_time", "row": rng.randrange(1, n), "other": rng.randrange(1, n)}
    if k == 4:
        return {"op": "time_scale", "factor": rng.choice((1e6, 1e3, 10.0, 0.1, 1e-3, 1e-9, 1e-300, 1e300))}
    if k == 5:
        return {"op": "time_offset", "offset": rng.choice((1e308, -100.0, 1e15, 1e17, -1e308))}
    if k == 6:
        return {"op": "cell_value", "row": rng.randrange(1, n), "col": rng.randrange(2),
                "value": rng.choice(("NaN", "nan", "inf", "-inf", "1e999", "", "abc", "1e308", "-1e308", "-5",
                                     "0x10", " 5", "5 ", "1e-320", "-0", "+3", "1,5"))}
    if k == 7:
        return {"op": "speed_scale", "factor": rng.choice((10.0, 100.0, 1e3, -1.0, 1e6, 1e300, 0.0))}
    if k == 8:
        return {"op": "delimiter", "value": rng.choice((";", "\t", " ", ", "))}
    if k == 9:
        return {"op": "line_endings", "value": rng.choice(("\r\n", "\r", "\n\n"))}
    if k == 10:
        return {"op": "grade_column", "value": rng.choice(("0", "5", "30", "-30", "30.0001", "1e308", "nan", "-inf",
                                                           "ramp"))}
    if k == 11:
        return {"op": "gear_column", "value": rng.choice(("0", "1", "6", "7", "99", "-1", "2.5", "1e10", "nan",
                                                          "cycle"))}
    if k == 12:
        return {"op": "unknown_column", "name": rng.choice(("foo", "time_s", "speed_kmh", "", "Speed_kmh"))}
    if k == 13:
        return {"op": "ragged_row", "row": rng.randrange(1, n), "extra": rng.random() < 0.5}
    if k == 14:
        return {"op": "header_in_middle", "row": rng.randrange(1, n)}
    if k == 15:
        return {"op": "keep_rows", "count": rng.choice((0, 1, 2, 3))}
    return {"op": "repeat_cycle", "times": rng.choice((2, 3))}


def apply_csv_mutation(rows: list[list[str]], m: dict) -> list[list[str]]:
    op = m["op"]
    rows = [list(r) for r in rows]
    if len(rows) < 2:  # nothing left to act on but the header
        return rows
    header, body = rows[0], rows[1:]
    if op == "delete_rows":
        s = m["start"]
        return rows[:s] + rows[s + m["count"]:]
    if op == "delete_header":
        return body
    if op == "swap_columns":
        return [[r[1], r[0], *r[2:]] if len(r) >= 2 else r for r in rows]
    if op == "non_monotonic_time":
        i, j = min(m["row"], len(rows) - 1), min(m["other"], len(rows) - 1)
        if i != j and len(rows[i]) and len(rows[j]):
            rows[i][0], rows[j][0] = rows[j][0], rows[i][0]
        elif len(rows[i]):
            rows[i][0] = "-1"
        return rows
    if op in ("time_scale", "time_offset", "speed_scale"):
        col = 1 if op == "speed_scale" else 0
        for r in body:
            try:
                x = float(r[col])
            except (ValueError, IndexError):
                continue
            r[col] = _num(x + m["offset"] if op == "time_offset" else x * m["factor"])
        return [header, *body]
    if op == "cell_value":
        r = rows[min(m["row"], len(rows) - 1)]
        if m["col"] < len(r):
            r[m["col"]] = m["value"]
        return rows
    if op in ("grade_column", "gear_column"):
        name = "grade_pct" if op == "grade_column" else "gear"
        vals = [m["value"] if m["value"] not in ("ramp", "cycle") else None]
        out = [[*header, name]]
        for i, r in enumerate(body):
            v = vals[0] if vals[0] is not None else (str(i % 61 - 30) if op == "grade_column" else str(i % 8))
            out.append([*r, v])
        return out
    if op == "unknown_column":
        return [[*header, m["name"]], *[[*r, "1"] for r in body]]
    if op == "ragged_row":
        r = rows[min(m["row"], len(rows) - 1)]
        if m["extra"]:
            r.append("1")
        elif r:
            r.pop()
        return rows
    if op == "header_in_middle":
        return rows[: m["row"]] + [list(header)] + rows[m["row"]:]
    if op == "keep_rows":
        return rows[: 1 + m["count"]]
    if op == "repeat_cycle":
        try:
            dt = float(body[1][0]) - float(body[0][0])
            t_end = float(body[-1][0]) + dt
        except (ValueError, IndexError):
            return rows
        out = [header, *body]
        for k in range(1, m["times"]):
            for r in body:
                try:
                    out.append([_num(float(r[0]) + k * t_end), *r[1:]])
                except (ValueError, IndexError):
                    out.append(list(r))
        return out
    return rows  # delimiter, line endings: applied when written


def dump_csv(rows: list[list[str]], mutations: list[dict]) -> bytes:
    sep = next((m["value"] for m in mutations if m["op"] == "delimiter"), ",")
    eol = next((m["value"] for m in mutations if m["op"] == "line_endings"), "\n")
    return (eol.join(sep.join(r) for r in rows) + eol).encode()


# ---- simulation options

OPTION_FIELDS = ("ambient_k", "soc_start", "hold_steps", "threads", "soc_target", "soc_tolerance", "fuel_weight",
                 "nox_weight", "soc_weight", "not_supplied_weight", "population", "controls", "vehicle_arg",
                 "cycle_arg")
FLOAT_OPTION_VALUES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-308, 0.0, -0.0, -20.0, -273.15, 5000.0,
                       1e6, 233.15, 373.15, 0.5, 1.5, -0.5, 1e-6, 1.0, 0.2, 0.8, 0.19, 0.81)
INT_OPTION_VALUES = (0, -1, -100, 1, 2, 3, 64, 1000, 100000, 2 ** 31 - 1)
POPULATION_LAYOUTS = ("float32", "fortran", "strided", "int64", "one_dim", "three_dim", "wrong_columns", "empty")
CONTROLS = ("nan", "inf", "huge", "below", "above", "short", "long", "two_dim")
# the vehicle or cycle argument itself: a folder, nothing, a device, the other kind of file
ARGUMENT_PATHS = (".", "missing.json", "missing.csv", "/dev/null", "vehicle.json", "cycle.csv", "engine.json", "")


def default_options() -> dict:
    return {"ambient_k": 298.15, "hot_start": False, "soc_start": math.nan, "hold_steps": 1, "threads": 1,
            "quasi_static": False}


def draw_option_mutation(rng: random.Random) -> dict:
    field = rng.choice(OPTION_FIELDS)
    if field in ("hold_steps", "threads"):
        value = rng.choice(INT_OPTION_VALUES)
    elif field == "population":
        value = rng.choice(POPULATION_LAYOUTS)
    elif field == "controls":
        value = rng.choice(CONTROLS)
    elif field in ("vehicle_arg", "cycle_arg"):
        value = rng.choice(ARGUMENT_PATHS)
    else:
        value = rng.choice(FLOAT_OPTION_VALUES)
    return {"op": "option", "field": field, "value": value}


# ------------------------------------------------------------------------------------------
# Cases

def make_case(seed: int, index: int, keep: list[int] | None = None) -> dict:
    """The case (seed, index): vehicle, cycle, plan, target file, mutations and the mutated bytes.
    `keep`: replay only these mutations (by position)."""
    rng = random.Random(f"hevcpp-fuzz:{seed}:{index}")
    cars = vehicles()
    name = rng.choice(sorted(cars))
    car = cars[name]
    arch = car["tree"]["architecture"]
    hybrid = arch != "conventional"
    options = default_options()
    options["hot_start"] = rng.random() < 0.5
    options["hold_steps"] = rng.choice((1, 1, 5, 20))
    plan = {"history": rng.random() < 0.3, "genomes": rng.randint(1, 3), "genome_seed": rng.randrange(2 ** 31),
            "strategy": rng.choice(STRATEGIES) if hybrid and rng.random() < 0.3 else None,
            "cli": rng.random() < 0.05, "forward": not hybrid and rng.random() < 0.1}
    roles = ["vehicle", *car["roles"], "cycle", "options"] + (["strategy"] if plan["strategy"] else [])
    weights = {"vehicle": 4, "cycle": 3, "options": 2, "strategy": 3}
    target = rng.choices(roles, [weights.get(r, 1.5) for r in roles])[0]
    count = rng.choices((1, 2, 3), (0.7, 0.2, 0.1))[0]
    case = {"seed": seed, "index": index, "vehicle": name, "architecture": arch,
            "cycle": rng.choice(sorted(cycles())), "plan": plan, "target": target, "options": options,
            "mutations": [], "files": {}}
    _mutate(rng, case, count, keep)
    return case


def _mutate(rng: random.Random, case: dict, count: int, keep):
    target = case["target"]
    kept = (lambda i: True) if keep is None else (lambda i: i in keep)
    if target == "options":
        for i in range(count):
            m = draw_option_mutation(rng)
            if kept(i):
                case["mutations"].append(m)
                case["options"][m["field"]] = m["value"]
        return
    if target == "cycle":
        rows = cycles()[case["cycle"]]
        drawn = rows
        applied = []
        for i in range(count):
            m = draw_csv_mutation(rng, drawn) if rng.random() < 0.8 else draw_byte_mutation(rng, 10 ** 9)
            if m["op"] not in BYTE_OPS:
                drawn = apply_csv_mutation(drawn, m)
            if kept(i):
                applied.append(m)
        csv_ms = [m for m in applied if m["op"] not in BYTE_OPS]
        for m in csv_ms:
            rows = apply_csv_mutation(rows, m)
        case["files"]["cycle"] = _apply_bytes(dump_csv(rows, csv_ms), applied)
        case["mutations"] = applied
        return
    base = _base_tree(case)
    drawn, applied = base, []
    for i in range(count):
        m = draw_tree_mutation(rng, drawn, target) if rng.random() < 0.75 else draw_byte_mutation(rng, 10 ** 9)
        if m["op"] not in BYTE_OPS:
            drawn = apply_tree_mutation(drawn, m)
        if kept(i):
            applied.append(m)
    tree = base
    for m in applied:
        if m["op"] not in BYTE_OPS:
            tree = apply_tree_mutation(tree, m)
    case["tree"] = tree
    data = dump_json(tree, raw=any(isinstance(m.get("value"), Raw) for m in applied))
    case["files"][target] = _apply_bytes(data, applied)
    case["mutations"] = applied


def _apply_bytes(data: bytes, applied: list[dict]) -> bytes:
    """The byte-level mutations, their positions folded into the file's size (and so recorded)."""
    for m in applied:
        if m["op"] in BYTE_OPS:
            m.update(_fit(m, len(data)))
            data = apply_byte_mutation(data, m)
    return data


BYTE_OPS = ("truncate", "byte_flip", "non_utf8", "bom", "nul_byte", "trailing_garbage", "empty_file")


def _fit(m: dict, size: int) -> dict:
    """Byte positions are drawn before the file's size is known: fold them into it."""
    m = dict(m)
    if isinstance(m.get("at"), int):
        m["at"] = m["at"] % max(size, 1)
    elif isinstance(m.get("at"), list):
        m["at"] = [a % max(size, 1) for a in m["at"]]
    return m


def _base_tree(case: dict):
    target = case["target"]
    if target == "vehicle":
        return vehicles()[case["vehicle"]]["tree"]
    if target == "strategy":
        return strategy_seed(case["vehicle"], case["plan"]["strategy"])
    return _json_file(vehicles()[case["vehicle"]]["roles"][target])


def stage(case: dict, folder: Path) -> dict[str, Path]:
    """Writes the case's files into `folder`; returns role -> path."""
    car = vehicles()[case["vehicle"]]
    paths = {"vehicle": folder / "vehicle.json", "cycle": folder / "cycle.csv"}
    for role, src in car["roles"].items():
        paths[role] = folder / f"{role}.json"
    if case["plan"]["strategy"]:
        paths["strategy"] = folder / "strategy.json"
    for role, path in paths.items():
        if role in case["files"]:
            path.write_bytes(case["files"][role])
        elif role == "vehicle":
            path.write_bytes(dump_json(car["tree"]))
        elif role == "cycle":
            shutil.copyfile(CYCLES / f"{case['cycle']}.csv", path)
        elif role == "strategy":
            path.write_bytes(dump_json(strategy_seed(case["vehicle"], case["plan"]["strategy"])))
        else:
            shutil.copyfile(car["roles"][role], path)
    return paths


def soc_window(case: dict) -> tuple[float, float]:
    """The car's SOC window as the (possibly mutated) vehicle file states it."""
    tree = case.get("tree") if case["target"] == "vehicle" else None
    base = vehicles()[case["vehicle"]]["tree"]["battery"]
    try:
        b = tree["battery"] if tree is not None else base
        lo, hi = float(b["soc_min"]), float(b["soc_max"])
        if math.isfinite(lo) and math.isfinite(hi):
            return lo, hi
    except (KeyError, TypeError, ValueError):
        pass
    return float(base["soc_min"]), float(base["soc_max"])


# ------------------------------------------------------------------------------------------
# Running a case and judging its outputs

class Bad(Exception):
    """A successful call whose outputs are unsound."""


TOTALS = ("fuel_kg", "nox_kg", "distance_m", "duration_s", "required_energy_j", "not_supplied_j", "final_soc",
          "final_engine_temperature_k", "final_gearbox_temperature_k", "fuel_g", "fuel_l", "fuel_l_per_100km",
          "nox_mg", "nox_mg_per_km", "co2_wtw_g_per_km", "distance_km", "energy_not_supplied_pct")
NONNEGATIVE = ("fuel_kg", "nox_kg", "fuel_g", "fuel_l", "nox_mg", "distance_m", "required_energy_j",
               "not_supplied_j", "duration_s")
AUDIT = ("fuel_chemical", "battery_chemical", "not_supplied", "engine_losses", "auxiliaries", "speed_changes",
         "clutch_slip", "gearbox_losses", "final_drive_losses", "machine_losses", "battery_losses", "friction_brakes",
         "rolling", "aero", "potential", "kinetic", "rotational", "sources", "sinks", "residual", "closure_rel")
HISTORY = ("time_s", "speed_m_s", "wheel_power_w", "brake_power_w", "engine_speed_rad_s", "engine_torque_nm",
           "fuel_rate_kg_s", "nox_rate_kg_s", "engine_temperature_k", "gearbox_temperature_k", "gearbox_efficiency",
           "gear", "engine_mode", "machine_power_w", "machine_electric_power_w", "battery_power_w", "soc",
           "battery_temperature_k")


def _not_applicable(arch: str) -> set[str]:
    """Outputs that are NaN by design: no battery in a conventional car, no gearbox in a series hybrid."""
    if arch == "conventional":
        return {"final_soc"}
    if arch == "series":
        return {"final_gearbox_temperature_k", "gearbox_temperature_k", "gearbox_efficiency"}
    return set()


def _in(x: float, lo: float, hi: float) -> bool:
    return lo - TOL <= x <= hi + TOL


def check_totals(get, arch: str, window, where: str, fields=TOTALS):
    skip = _not_applicable(arch)
    for f in fields:
        if f in skip:
            continue
        v = get(f)
        if v is None or not math.isfinite(v):
            raise Bad(f"{where}.{f} is not finite ({v})")
        if f in NONNEGATIVE and v < 0:
            raise Bad(f"{where}.{f} is negative ({v})")
    if not _in(get("energy_not_supplied_pct"), 0.0, 100.0):
        raise Bad(f"{where}.energy_not_supplied_pct outside [0, 100] ({get('energy_not_supplied_pct')})")
    if arch != "conventional" and not _in(get("final_soc"), *window):
        raise Bad(f"{where}.final_soc outside the SOC window {list(window)} ({get('final_soc')})")


def check_audit(get, where: str):
    for f in AUDIT:
        v = get(f)
        if v is None or not math.isfinite(v):
            raise Bad(f"{where}.{f} is not finite ({v})")
    if abs(get("closure_rel")) > AUDIT_TOL:
        raise Bad(f"{where}: the energy audit does not close (closure_rel {get('closure_rel')})")


def check_run(totals, audit, arch, window, where):
    check_totals(lambda f: getattr(totals, f), arch, window, where + ".totals")
    check_audit(lambda f: getattr(audit, f), where + ".audit")


def check_history(np, history, arch, window, where):
    skip = _not_applicable(arch)
    for f in HISTORY:
        if f in skip:
            continue
        a = np.asarray(getattr(history, f), dtype=float)
        if not np.all(np.isfinite(a)):
            raise Bad(f"{where}.{f} is not finite at step {int(np.argmin(np.isfinite(a)))}")
    if arch != "conventional":
        soc = np.asarray(history.soc)
        if soc.size and (soc.min() < window[0] - TOL or soc.max() > window[1] + TOL):
            raise Bad(f"{where}.soc leaves the SOC window {list(window)} ([{soc.min()}, {soc.max()}])")


def check_evaluation(e, window, where):
    get = (lambda f: float(e[f])) if not hasattr(e, "objective") else (lambda f: getattr(e, f))
    for f in ("objective", "fuel_kg", "nox_kg", "final_soc", "not_supplied_share", "saturated_j"):
        v = get(f)
        if not math.isfinite(v):
            raise Bad(f"{where}.{f} is not finite ({v})")
    for f in ("fuel_kg", "nox_kg", "saturated_j"):
        if get(f) < 0:
            raise Bad(f"{where}.{f} is negative ({get(f)})")
    if not _in(get("not_supplied_share"), 0.0, 1.0):
        raise Bad(f"{where}.not_supplied_share outside [0, 1] ({get('not_supplied_share')})")
    if not _in(get("final_soc"), *window):
        raise Bad(f"{where}.final_soc outside the SOC window {list(window)} ({get('final_soc')})")


def _build_problem(hevcpp, car, cycle, options: dict):
    o = hevcpp.HybridOptions()
    o.sim = hevcpp.SimOptions(hot_start=options["hot_start"], ambient_k=options["ambient_k"])
    o.hold_steps = options["hold_steps"]
    o.soc_start = options["soc_start"]
    o.quasi_static = options["quasi_static"]
    objective = hevcpp.Objective()
    for f in ("soc_target", "soc_tolerance", "fuel_weight", "nox_weight", "soc_weight", "not_supplied_weight"):
        if f in options:
            setattr(objective, f, options[f])
    o.objective = objective
    kinds = {hevcpp.ParallelCar: hevcpp.ParallelProblem, hevcpp.SeriesCar: hevcpp.SeriesProblem,
             hevcpp.BasCar: hevcpp.BasProblem}
    return kinds[type(car)](car, cycle, o)


def _genomes(np, problem, plan):
    lo, hi = (np.asarray(b, dtype=float) for b in problem.bounds())
    if lo.shape != (problem.dimension,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
                                                  and np.all(lo <= hi)):
        raise Bad(f"problem.bounds are not finite and ordered (dimension {problem.dimension})")
    rng = np.random.default_rng(plan["genome_seed"])
    return rng.uniform(lo, hi, size=(plan["genomes"], problem.dimension)), lo, hi


def _controls(np, x, lo, hi, how):
    return {"nan": np.where(np.arange(x.size) == 0, np.nan, x), "inf": np.full_like(x, np.inf),
            "huge": np.full_like(x, 1e308), "below": lo - 1e6, "above": hi + 1e6, "short": x[:-1],
            "long": np.append(x, x), "two_dim": x[None, :]}.get(how, x)


def _population(np, pop, how):
    return {"float32": pop.astype(np.float32), "fortran": np.asfortranarray(np.vstack([pop, pop])),
            "strided": np.repeat(pop, 2, axis=1)[:, ::2], "int64": pop.astype(np.int64), "one_dim": pop[0],
            "three_dim": pop[None], "wrong_columns": pop[:, :-1], "empty": pop[:0]}.get(how, pop)


class Stage:
    """Reports which call of a case is running (the harness times each one)."""

    def __init__(self, report):
        self.report, self.name = report, "start"

    def __call__(self, name):
        self.name = name
        self.report(name)


def run_python(case: dict, paths: dict, stage_: Stage):
    import numpy as np

    import hevcpp

    arch, plan, options = case["architecture"], case["plan"], case["options"]
    window = soc_window(case) if arch != "conventional" else (0.0, 1.0)
    stage_("simulate")
    run = hevcpp.simulate(str(paths["vehicle"]), str(paths["cycle"]), hot_start=options["hot_start"],
                          ambient_k=options["ambient_k"], history=plan["history"])
    check_run(run.totals, run.audit, arch, window, "simulate")
    if plan["history"]:
        check_history(np, run.history, arch, window, "simulate.history")
    if arch == "conventional":
        if plan["forward"]:
            stage_("simulate_forward")
            fwd = hevcpp.simulate_forward(str(paths["vehicle"]), str(paths["cycle"]), hot_start=options["hot_start"],
                                          ambient_k=options["ambient_k"])
            check_totals(lambda f: getattr(fwd.totals, f), arch, window, "simulate_forward.totals")
            for f in ("fuel_chemical_j", "engine_work_j", "brake_energy_j", "max_speed_error_m_s"):
                if not math.isfinite(getattr(fwd, f)):
                    raise Bad(f"simulate_forward.{f} is not finite ({getattr(fwd, f)})")
        return
    stage_("problem")
    problem = _build_problem(hevcpp, hevcpp.load_vehicle(str(paths["vehicle"])),
                             hevcpp.load_cycle(str(paths["cycle"])), options)
    pop, lo, hi = _genomes(np, problem, plan)
    stage_("evaluate")
    check_evaluation(problem.evaluate(_controls(np, pop[0], lo, hi, options.get("controls"))), window, "evaluate")
    stage_("evaluate_rule")
    check_evaluation(problem.evaluate_rule(), window, "evaluate_rule")
    if plan["history"]:
        stage_("problem.simulate")
        result, history, evaluation = problem.simulate(pop[0])
        check_run(result.totals, result.audit, arch, window, "problem.simulate")
        check_history(np, history, arch, window, "problem.simulate.history")
        check_evaluation(evaluation, window, "problem.simulate.evaluation")
    stage_("evaluate_batch")
    batch = problem.evaluate_batch(_population(np, pop, options.get("population")), threads=options["threads"])
    for i, e in enumerate(batch):
        check_evaluation(e, window, f"evaluate_batch[{i}]")
    if plan["strategy"]:
        stage_("strategy")
        result, history, evaluation = hevcpp.run_strategy(problem, str(paths["strategy"]))
        check_run(result.totals, result.audit, arch, window, "run_strategy")
        check_history(np, history, arch, window, "run_strategy.history")
        check_evaluation(evaluation, window, "run_strategy.evaluation")


def hevsim_path() -> str | None:
    try:
        import hevcpp
        exe = Path(hevcpp.__file__).resolve().parent / "bin" / "hevsim"
        if exe.exists():
            return str(exe)
    except ImportError:
        pass
    return shutil.which("hevsim")


def run_cli(case: dict, paths: dict, timeout: float) -> dict:
    exe = hevsim_path()
    if exe is None:
        return {"outcome": "ok", "stage": "cli", "detail": "hevsim not found: skipped"}
    cmd = [exe, "run", "--vehicle", str(paths["vehicle"]), "--cycle", str(paths["cycle"]), "--json"]
    if case["options"]["hot_start"]:
        cmd.append("--hot-start")
    if case["plan"]["strategy"]:
        cmd += ["--params", str(paths["strategy"])]
    try:
        p = subprocess.run(cmd, capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"outcome": "hang", "stage": "cli", "detail": f"hevsim run ran past {timeout} s"}
    err = p.stderr.decode(errors="replace").strip()
    if p.returncode < 0:
        return {"outcome": "crash", "stage": "cli", "detail": f"hevsim killed by {signal.Signals(-p.returncode).name}",
                "stderr": err[-2000:]}
    if p.returncode == 1 and err.startswith("hevsim: error:"):
        return {"outcome": "input_error", "stage": "cli", "detail": err[:2000]}
    if p.returncode != 0:
        return {"outcome": "other_exception", "stage": "cli", "detail": f"exit code {p.returncode}: {err[:2000]}"}
    try:
        out = json.loads(p.stdout)
        arch = out["architecture"]
        window = soc_window(case) if arch != "conventional" else (0.0, 1.0)
        check_totals(lambda f: out.get(f), arch, window, "hevsim", [f for f in TOTALS if f in out])
        audit = {**out["energy_audit"]["sources"], **out["energy_audit"]["sinks"], **out["energy_audit"]["stored"]}
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in audit.values()):
            raise Bad("hevsim.energy_audit has a value that is not finite")
    except Bad as e:
        return {"outcome": "bad_success", "stage": "cli", "detail": str(e)}
    except (ValueError, KeyError, TypeError) as e:
        return {"outcome": "other_exception", "stage": "cli", "detail": f"unreadable --json output: {e!r}"}
    return {"outcome": "ok", "stage": "cli", "detail": ""}


def strict_json_fault(data: bytes) -> str | None:
    """Why `data` is not one strict JSON document (UTF-8, no NaN tokens, no duplicate keys), or None.
    A leading byte-order mark is allowed: the loaders skip it on purpose."""
    def no_constant(token):
        raise ValueError(f"{token} is not a JSON token")

    def no_duplicates(pairs):
        seen = set()
        for k, _ in pairs:
            if k in seen:
                raise ValueError(f"duplicate key {k!r}")
            seen.add(k)
        return dict(pairs)

    try:
        text = data.removeprefix(b"\xef\xbb\xbf").decode("utf-8")
        json.loads(text, parse_constant=no_constant, object_pairs_hook=no_duplicates)
    except UnicodeDecodeError:
        return "not valid UTF-8"
    except ValueError as e:
        return f"not strict JSON: {str(e).split(':')[0]}"
    return None


def run_case(case: dict, folder: Path, report=lambda stage: None, cli_timeout: float = 8.0) -> dict:
    """Runs one case in this process (a crash takes the process with it)."""
    import hevcpp

    paths = stage(case, folder)
    for role in ("vehicle", "cycle"):
        if f"{role}_arg" in case["options"]:
            paths[role] = folder / case["options"][f"{role}_arg"]
    stage_ = Stage(report)
    try:
        run_python(case, paths, stage_)
        result = {"outcome": "ok", "stage": stage_.name, "detail": ""}
    except Bad as e:
        result = {"outcome": "bad_success", "stage": stage_.name, "detail": str(e)}
    except hevcpp.InputError as e:
        result = {"outcome": "input_error", "stage": stage_.name, "detail": str(e)}
    except Exception as e:  # noqa: BLE001 - every other exception is a finding
        result = {"outcome": "other_exception", "stage": stage_.name, "detail": f"{type(e).__name__}: {e}"}
    if result["outcome"] == "ok" and case["target"] not in ("cycle", "options"):
        fault = strict_json_fault(case["files"][case["target"]])
        if fault:
            result["lax"] = f"{case['target']} file accepted although {fault}"
    if case["plan"]["cli"]:
        report("cli")
        cli = run_cli(case, paths, cli_timeout)
        if OUTCOMES.index(cli["outcome"]) > OUTCOMES.index(result["outcome"]):
            result = cli
    return result


# ------------------------------------------------------------------------------------------
# Worker processes

def worker_main() -> None:
    """Reads jobs (`seed index [keep]` lines) on stdin and answers JSON lines on the original
    stdout; the C++ side's own prints go to /dev/null instead."""
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    resource.setrlimit(resource.RLIMIT_AS, (WORKER_MEMORY, WORKER_MEMORY))
    import faulthandler

    faulthandler.enable()
    # the harness names the folder, so that it can remove what a killed worker leaves behind
    root = Path(os.environ.get("HEVFUZZ_ROOT") or tempfile.mkdtemp(prefix="hevfuzz-"))
    cli_timeout = 0.8 * float(os.environ.get("HEVFUZZ_TIMEOUT", "10"))  # below the harness's limit
    try:
        for line in sys.stdin:
            job = json.loads(line)
            folder = root / str(job["id"])
            folder.mkdir()

            def report(name, job_id=job["id"]):
                proto.write(json.dumps({"id": job_id, "stage": name}) + "\n")

            try:
                result = run_case(make_case(job["seed"], job["index"], job.get("keep")), folder, report, cli_timeout)
            except Exception as e:  # noqa: BLE001 - a fault of the fuzzer itself, reported as such
                result = {"outcome": "other_exception", "stage": "fuzzer", "detail": f"fuzzer: {e!r}"}
            shutil.rmtree(folder, ignore_errors=True)
            proto.write(json.dumps({"id": job["id"], "result": result}) + "\n")
    finally:
        shutil.rmtree(root, ignore_errors=True)


class Worker:
    """One worker process (in its own process group, so that a kill takes its hevsim runs too)."""

    def __init__(self, slot: int, log: Path, timeout: float):
        self.slot, self.log = slot, log
        root = tempfile.mkdtemp(prefix="hevfuzz-", dir=log.parent)
        with open(log, "ab") as err:
            self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err,
                                         start_new_session=True,
                                         env={**os.environ, "HEVFUZZ_TIMEOUT": str(timeout), "HEVFUZZ_ROOT": root})
        self.buffer = b""
        self.job = None
        self.stage = None
        self.since = 0.0

    def send(self, job: dict):
        self.job, self.stage, self.since = job, "start", time.monotonic()
        self.proc.stdin.write((json.dumps(job) + "\n").encode())
        self.proc.stdin.flush()

    def lines(self):
        chunk = os.read(self.proc.stdout.fileno(), 65536)
        if not chunk:
            return None
        self.buffer += chunk
        *done, self.buffer = self.buffer.split(b"\n")
        return [json.loads(x) for x in done if x]

    def stop(self):
        """Ends an idle worker: end of input, then a kill if it does not leave in time."""
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            pass
        self.kill()

    def kill(self):
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self.proc.wait()
        for pipe in (self.proc.stdin, self.proc.stdout):
            try:
                pipe.close()
            except OSError:  # a pipe to a dead worker may fail its last flush
                pass

    def stderr_tail(self) -> str:
        try:
            return self.log.read_bytes()[-3000:].decode(errors="replace")
        except OSError:
            return ""


def run_jobs(jobs, workers: int, timeout: float, on_result) -> None:
    """Runs every job ({"seed", "index", "keep"?}) in `workers` processes and calls
    on_result(job, result) for each; a crash or a stage past `timeout` s costs only the worker."""
    pending = iter(jobs)
    sel = selectors.DefaultSelector()
    logdir = Path(tempfile.mkdtemp(prefix="hevfuzz-log-"))
    pool: list[Worker] = []
    next_id = [0]

    def launch(slot: int) -> Worker:
        w = Worker(slot, logdir / f"worker{slot}.log", timeout)
        sel.register(w.proc.stdout, selectors.EVENT_READ, w)
        return w

    def feed(w: Worker):
        job = next(pending, None)
        w.job = None
        if job is not None:
            next_id[0] += 1
            w.send({**job, "id": next_id[0]})

    def replace(w: Worker, result):
        sel.unregister(w.proc.stdout)
        w.kill()
        on_result(w.job, result)
        pool[w.slot] = launch(w.slot)
        feed(pool[w.slot])

    for slot in range(workers):
        pool.append(launch(slot))
        feed(pool[-1])
    try:
        while any(w.job is not None for w in pool):
            for key, _ in sel.select(timeout=0.2):
                w = key.data
                msgs = w.lines()
                if msgs is None:  # the worker died under a case
                    code = w.proc.wait()
                    how = signal.Signals(-code).name if code < 0 else f"exit code {code}"
                    replace(w, {"outcome": "crash", "stage": w.stage, "detail": f"worker killed by {how}",
                                "stderr": w.stderr_tail()})
                    continue
                for msg in msgs:
                    if "stage" in msg:
                        w.stage, w.since = msg["stage"], time.monotonic()
                    else:
                        on_result(w.job, msg["result"])
                        feed(w)
            now = time.monotonic()
            for w in list(pool):
                if w.job is not None and now - w.since > timeout:
                    replace(w, {"outcome": "hang", "stage": w.stage, "detail": f"{w.stage} ran past {timeout} s"})
    finally:
        for w in pool:
            w.stop()
        shutil.rmtree(logdir, ignore_errors=True)


def fuzz(cases: int, seed: int = 0, workers: int = 2, timeout: float = 10.0, out: Path | None = None,
         start: int = 0, progress: int = 0, shrink: bool = True) -> dict:
    """Runs cases start..start+cases-1 of `seed` in `workers` processes; the report as a dict."""
    t0 = time.monotonic()
    counts = dict.fromkeys(OUTCOMES, 0)
    failures: list[dict] = []
    lax: list[dict] = []   # invalid files that loaded: reported, not counted as failures

    def record(job, result):
        counts[result["outcome"]] += 1
        done = sum(counts.values())
        if progress and done % progress == 0:
            print(f"{done} cases, {time.monotonic() - t0:.0f} s: {counts}", file=sys.stderr, flush=True)
        if result["outcome"] in FAILURES:
            failures.append({"seed": job["seed"], "index": job["index"], **result})
        if result.get("lax"):
            lax.append({"seed": job["seed"], "index": job["index"], "outcome": "lax_accept", "stage": "load",
                        "detail": result["lax"]})

    run_jobs(({"seed": seed, "index": i} for i in range(start, start + cases)), workers, timeout, record)
    wall = time.monotonic() - t0
    report = {"seed": seed, "cases": cases, "start": start, "workers": workers, "wall_s": round(wall, 2),
              "cases_per_s": round(cases / wall, 2) if wall > 0 else None, "counts": counts,
              "failures": sum(counts[k] for k in FAILURES), "lax_accepts": len(lax)}
    signatures = summarize(failures)
    if shrink:
        shrink_to_one_mutation(signatures, workers, timeout)
    report["signatures"] = finish(signatures, out)
    report["lax_signatures"] = finish(summarize(lax), out)
    return report


def shrink_to_one_mutation(signatures: list[dict], workers: int, timeout: float) -> None:
    """For each signature whose reproducer has several mutations, replays each mutation alone
    and keeps the first that fails the same way (same outcome, stage and message)."""
    jobs = [{"seed": g["failure"]["seed"], "index": g["failure"]["index"], "keep": [k], "sig": i}
            for i, g in enumerate(signatures) if len(g["case"]["mutations"]) > 1
            for k in range(len(g["case"]["mutations"]))]

    def check(job, result):
        g = signatures[job["sig"]]
        if g.get("keep") is None and _core_signature(result) == _core_signature(g["failure"]):
            g["keep"] = job["keep"]

    if jobs:
        run_jobs(jobs, workers, timeout, check)
    merged: dict[str, dict] = {}
    for g in signatures:
        if g.get("keep") is not None:
            g["case"] = make_case(g["failure"]["seed"], g["failure"]["index"], g["keep"])
            g["signature"] = signature(g["failure"], g["case"])
        if g["signature"] in merged:  # shrunk onto a signature already listed
            merged[g["signature"]]["count"] += g["count"]
        else:
            merged[g["signature"]] = g
    signatures[:] = sorted(merged.values(), key=lambda g: -g["count"])


# ------------------------------------------------------------------------------------------
# Failure signatures and reproducers

def _normalize(text: str) -> str:
    import re

    text = text.split("\n\nInvoked with")[0]                       # pybind's echo of the arguments
    text = re.sub(r"/\S*hevfuzz-[^/]+/\d+/", "", text)               # the worker's temp folders
    text = re.sub(r"/[^\s:'\"]*/(\w+\.(json|csv))", r"\1", text)
    text = re.sub(r"\[\d+\]", "[#]", text)
    text = re.sub(r"0x[0-9a-fA-F]+", "#", text)
    text = re.sub(r"-?\d+(\.\d+)?([eE][-+]?\d+)?", "#", text)
    return text[:300]


def _where(m: dict) -> str:
    if m["op"] == "option":
        return f"option {m['field']}"
    if "path" in m:
        return ".".join(str(k) if not isinstance(k, int) else "[#]" for k in m["path"]).replace(".[", "[")
    return "(bytes)" if m["op"] in BYTE_OPS else "(rows)"


def _core_signature(failure: dict) -> str:
    return f"{failure['outcome']} | {failure['stage']} | {_normalize(failure['detail'])}"


def signature(failure: dict, case: dict) -> str:
    """outcome | stage | the message with numbers and folders masked; where the message alone
    does not tell the cause (signals, timeouts, unsound results), also the mutated field."""
    sig = _core_signature(failure)
    if failure["outcome"] in ("crash", "hang", "bad_success", "lax_accept"):
        ms = case["mutations"]
        where = f"{ms[0]['op']} @ {_where(ms[0])}" if len(ms) == 1 else f"{len(ms)} mutations"
        if "fault" in case:
            where = f"case not regenerated: {case['fault']}"
        sig += f" | {case['target']}: {where}"
    return sig


def describe(m: dict) -> dict:
    return {k: (repr(v) if k == "value" else v) for k, v in m.items()}


def summarize(failures: list[dict]) -> list[dict]:
    """One group per distinct signature, most frequent first, with the failure of fewest mutations."""
    groups: dict[str, dict] = {}
    for f in failures:
        try:
            case = make_case(f["seed"], f["index"])
        except Exception as e:  # noqa: BLE001 - a fault of the fuzzer must not lose the run's report
            case = {"vehicle": "?", "cycle": "?", "target": "?", "mutations": [], "seed": f["seed"],
                    "index": f["index"], "fault": repr(e)}
        sig = signature(f, case)
        g = groups.setdefault(sig, {"signature": sig, "count": 0, "failure": None, "case": None})
        g["count"] += 1
        if g["case"] is None or len(case["mutations"]) < len(g["case"]["mutations"]):
            g["failure"], g["case"] = f, case
    return sorted(groups.values(), key=lambda g: -g["count"])


def finish(groups: list[dict], out: Path | None) -> list[dict]:
    """The report's entries; with `out`, each reproducer's files and case.json written there."""
    listed = []
    for g in groups:
        f, case = g["failure"], g["case"]
        keep = f" --keep {' '.join(map(str, g['keep']))}" if g.get("keep") is not None else ""
        entry = {"signature": g["signature"], "count": g["count"], "outcome": f["outcome"], "stage": f["stage"],
                 "seed": f["seed"], "index": f["index"], "vehicle": case["vehicle"], "cycle": case["cycle"],
                 "target": case["target"], "mutations": [describe(m) for m in case["mutations"]],
                 "detail": f["detail"][:3000],
                 "replay": f"python benchmarks/fuzz.py --replay {f['seed']} {f['index']}{keep}"}
        if f.get("stderr"):
            entry["stderr_tail"] = f["stderr"][-1500:]
        if out is not None and "fault" not in case:
            entry["files"] = str(write_reproducer(case, entry, Path(out)))
        listed.append(entry)
    return listed


def write_reproducer(case: dict, entry: dict, out: Path) -> Path:
    folder = out / f"seed{case['seed']}-case{case['index']}"
    folder.mkdir(parents=True, exist_ok=True)
    stage(case, folder)
    info = {k: v for k, v in entry.items() if k != "files"}
    info["plan"], info["options"] = case["plan"], {k: repr(v) for k, v in case["options"].items()}
    (folder / "case.json").write_text(json.dumps(info, indent=2) + "\n")
    return folder


def replay(seed: int, index: int, keep: list[int] | None, out: Path | None) -> dict:
    """Runs one case in this process (a crash ends it: the shell then shows the signal)."""
    case = make_case(seed, index, keep)
    result = {"vehicle": case["vehicle"], "cycle": case["cycle"], "target": case["target"],
              "mutations": [describe(m) for m in case["mutations"]]}
    if out is not None:
        result["files"] = str(write_reproducer(case, {"seed": seed, "index": index, **result}, out))
    with tempfile.TemporaryDirectory() as tmp:
        result.update(run_case(case, Path(tmp), report=lambda s: print(f"stage: {s}", file=sys.stderr, flush=True)))
    return result


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start", type=int, default=0, help="first case index")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds one stage of a case may take")
    ap.add_argument("--out", type=Path, default=None, help="folder for the reproducers")
    ap.add_argument("--replay", type=int, nargs=2, metavar=("SEED", "INDEX"), help="run one case here")
    ap.add_argument("--keep", type=int, nargs="+", default=None, help="with --replay: only these mutations")
    ap.add_argument("--no-shrink", action="store_true", help="keep multi-mutation reproducers as they are")
    ap.add_argument("--progress", type=int, default=0, metavar="N", help="a line on stderr every N cases")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        worker_main()
        return
    if a.replay:
        print(json.dumps(replay(*a.replay, a.keep, a.out), indent=2))
        return
    report = json.dumps(fuzz(a.cases, a.seed, a.workers, a.timeout, a.out, a.start, a.progress, not a.no_shrink),
                        indent=2)
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / f"report-seed{a.seed}-start{a.start}.json").write_text(report + "\n")
    print(report)


if __name__ == "__main__":
    main()
