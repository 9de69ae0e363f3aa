#!/usr/bin/env python3
"""Key figures of the default component data, beside those of public measured maps.

    python maps/key_figures.py            # Markdown tables on stdout

Reads the JSON files of this folder and, when the shared data folder exists
(<repo>/../shared/data/maps), the public maps; driving cycles come from <repo>/cycles or
the shared data folder. Every
figure is computed the same way for both sides, from the files alone (bilinear
interpolation, points inside the full-load / torque-limit curves only).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SHARED = HERE.parents[1] / "shared" / "data"
PUBLIC = SHARED / "maps"
CYCLES = SHARED / "cycles"

RPM = math.pi / 30.0
# Driving cycles: the repository's own cycles/ folder, else the shared data folder.
CYCLE_FILES = {"nedc": ("nedc.csv", "nedc.csv"),
               "artemis_urban": ("artemis-urban.csv", "artemis_urban.csv"),
               "artemis_road": ("artemis-road.csv", "artemis_road.csv"),
               "artemis_motorway_150": ("artemis-motorway-150.csv", "artemis_motorway_150.csv"),
               "wltc_class3b": ("wltc-3b.csv", "wltc_class3b.csv")}


def cycle_file(name):
    """Path of a driving cycle CSV (time_s,speed_kmh), or None when neither folder has it."""
    own, shared = CYCLE_FILES[name]
    for path in (HERE.parent / "cycles" / own, CYCLES / shared):
        if path.is_file():
            return path
    return None


def load(path):
    return json.loads(Path(path).read_text(encoding="utf-8"))


def bilinear(xa, ya, table, x, y):
    """Bilinear interpolation on a rectangular grid (clamped at the edges)."""
    xa, ya, table = np.asarray(xa, float), np.asarray(ya, float), np.asarray(table, float)
    i = int(np.clip(np.searchsorted(xa, x) - 1, 0, len(xa) - 2))
    j = int(np.clip(np.searchsorted(ya, y) - 1, 0, len(ya) - 2))
    u = np.clip((x - xa[i]) / (xa[i + 1] - xa[i]), 0.0, 1.0)
    v = np.clip((y - ya[j]) / (ya[j + 1] - ya[j]), 0.0, 1.0)
    return float((1 - u) * (1 - v) * table[i, j] + u * (1 - v) * table[i + 1, j]
                 + (1 - u) * v * table[i, j + 1] + u * v * table[i + 1, j + 1])


# ---------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------

def engine_view(d, public=False):
    """Common view of an engine file: axes, fuel [g/s], NOx [mg/s] or None, full load."""
    if not public:
        return dict(n=np.array(d["speed_rpm"]), t=np.array(d["torque_nm"]),
                    fuel=np.array(d["fuel_g_per_s"]),
                    nox=np.array(d["nox_mg_per_s"]) if "nox_mg_per_s" in d else None,
                    fl=np.array(d["full_load_torque_nm"]), vd=d["displacement_l"],
                    lhv=d["fuel_lhv_mj_per_kg"])
    fl = (d.get("full_load_torque_on_map_grid_nm") or
          (d["full_load_torque"]["torque_nm"] if isinstance(d.get("full_load_torque"), dict)
           else d["full_load_torque_nm"]))
    lhv = d["sanity"].get("lhv_used_for_efficiency_j_per_g", d["fuel"].get("lhv_j_per_g"))
    return dict(n=np.array(d["speed_rpm"]), t=np.array(d["torque_nm"]),
                fuel=np.array(d["fuel_g_per_s"]),
                nox=np.array(d["nox_g_per_s"]) * 1e3 if "nox_g_per_s" in d else None,
                fl=np.array(fl), vd=d["displacement_l"], lhv=lhv / 1e3)


def bmep(t, vd):
    return t * 4 * math.pi / (1e5 * vd * 1e-3)


def torque(b, vd):
    return b * 1e5 * vd * 1e-3 / (4 * math.pi)


def engine_figures(e, idle_rpm=None):
    n, t, fuel, fl, vd, lhv = e["n"], e["t"], e["fuel"], e["fl"], e["vd"], e["lhv"]
    w = n * RPM
    f = {}
    p = fl * w
    f["peak_power_kw"] = (p.max() / 1e3, n[p.argmax()])
    f["max_torque_nm"] = fl.max()
    ok = (t[None, :] > 0) & (t[None, :] <= fl[:, None] + 1e-9)
    if idle_rpm:
        ok &= n[:, None] >= idle_rpm
    power = np.maximum(t[None, :] * w[:, None], 1e-9)
    bsfc = np.where(ok, fuel / power * 3.6e6, np.inf)
    i, j = np.unravel_index(np.argmin(bsfc), bsfc.shape)
    f["min_bsfc"] = (bsfc[i, j], n[i], bmep(t[j], vd))
    f["peak_efficiency"] = 3600.0 / (bsfc[i, j] * lhv)

    def eta(rpm, bar):
        tq = torque(bar, vd)
        if not (n[0] <= rpm <= n[-1] and t[0] <= tq <= t[-1]) or tq > np.interp(rpm, n, fl):
            return None
        return tq * rpm * RPM / (bilinear(n, t, fuel, rpm, tq) * lhv * 1e3)

    f["eta_2000rpm_2bar"] = eta(2000, 2)
    f["eta_1500rpm"] = {b: eta(1500, b) for b in (4, 8, 12, 16)}
    # Best BMEP at 1500 rpm, on a fine BMEP line (0.25 bar) through the map.
    line = [(b, eta(1500, b)) for b in np.arange(1.0, 25.0, 0.25)]
    line = [x for x in line if x[1] is not None]
    f["best_bmep_1500rpm"] = max(line, key=lambda x: x[1])[0] if line else None
    if e["nox"] is not None:
        bsnox = np.where(ok, e["nox"] / power * 3.6e3, np.inf)
        high = ok & (t[None, :] >= 0.25 * fl[:, None])
        f["bsnox_range_above_25pct"] = (bsnox[high].min(), bsnox[high].max())
        k, l = np.unravel_index(np.argmin(bsnox), bsnox.shape)
        f["min_bsnox"] = (bsnox[k, l], n[k], bmep(t[l], vd))
        f["bsnox_at_min_bsfc"] = bsnox[i, j]
        if n[0] <= 1500 <= n[-1]:
            def bsnox_at(bar):
                tq = torque(bar, vd)
                return bilinear(n, t, e["nox"], 1500, tq) / (tq * 1500 * RPM) * 3.6e3
            pts = [(b, bsnox_at(b)) for b in np.arange(1.0, bmep(np.interp(1500, n, fl), vd), 0.25)
                   if torque(b, vd) >= t[0]]
            f["min_bsnox_1500rpm"] = min(pts, key=lambda x: x[1]) if pts else None
    return f


# ---------------------------------------------------------------------------------------
# Electric machines
# ---------------------------------------------------------------------------------------

def machine_view(d, public=False):
    if not public:
        return dict(n=np.array(d["speed_rpm"]), t=np.array(d["torque_nm"]),
                    eff=np.array(d["efficiency"]), mot=np.array(d["max_motoring_torque_nm"]),
                    gen=np.array(d["max_generating_torque_nm"]), gen_sign=-1)
    lim = next(d[k] for k in ("max_torque_motoring_nm", "max_torque_peak_nm",
                              "max_torque_motoring_continuous_nm", "max_torque_nm") if k in d)
    gen = np.abs(d.get("max_torque_generating_nm", lim))
    # The generator file counts mechanical input torque as positive.
    sign = +1 if d.get("torque_sign", "").startswith("positive = mechanical input") else -1
    return dict(n=np.array(d["speed_rpm"]), t=np.array(d["torque_nm"]),
                eff=np.array(d["efficiency_frac"]), mot=np.array(lim) if sign < 0 else 0 * gen,
                gen=gen, gen_sign=sign)


def machine_figures(m, main_from_rpm=1200.0, main_torque_share=0.25):
    n, t, eff = m["n"], m["t"], m["eff"]
    w = n * RPM
    f = {}
    T = t[None, :]
    motoring = (T > 0) if m["gen_sign"] < 0 else np.zeros_like(T, bool)
    generating = (T * m["gen_sign"] > 0)
    in_mot = motoring & (T <= m["mot"][:, None] + 1e-9) & (n[:, None] > 0)
    in_gen = generating & (np.abs(T) <= m["gen"][:, None] + 1e-9) & (n[:, None] > 0)
    f["max_power_kw"] = max((m["mot"] * w).max(), (m["gen"] * w).max()) / 1e3
    f["max_torque_nm"] = max(m["mot"].max(), m["gen"].max())
    f["peak_motoring"] = eff[in_mot].max() if in_mot.any() else None
    f["peak_generating"] = eff[in_gen].max() if in_gen.any() else None
    t_max = max(m["gen"].max(), 1e-9)
    main = in_gen & (n[:, None] >= main_from_rpm) & (np.abs(T) >= main_torque_share * t_max)
    f["generating_main_range"] = (eff[main].min(), eff[main].max()) if main.any() else None
    return f


# ---------------------------------------------------------------------------------------
# Battery cell
# ---------------------------------------------------------------------------------------

def cell_figures(d):
    s, T = np.array(d["soc"]), np.array(d["temperature_k"])
    f = {"capacity_ah": d["capacity_ah"], "mass_kg": d["mass_kg"],
         "wh_per_kg": d["capacity_ah"] * d["nominal_voltage_v"] / d["mass_kg"]}
    at = lambda key, temp, soc: bilinear(T, s, d[key], temp, soc)
    f["ocv_50"] = at("ocv_v", 298.15, 0.5)
    f["ocv_20_80"] = (at("ocv_v", 298.15, 0.2), at("ocv_v", 298.15, 0.8))
    f["r_ohm_mohm"] = at("r_ohm_ohm", 298.15, 0.5) * 1e3
    f["r_total_mohm"] = f["r_ohm_mohm"] + at("r_ct_ohm", 298.15, 0.5) * 1e3
    f["r_ratio_0c_25c"] = ((at("r_ohm_ohm", 273.15, 0.5) + at("r_ct_ohm", 273.15, 0.5))
                           / (f["r_total_mohm"] * 1e-3))
    f["r_ratio_soc20_soc50"] = ((at("r_ohm_ohm", 298.15, 0.2) + at("r_ct_ohm", 298.15, 0.2))
                                / (f["r_total_mohm"] * 1e-3))
    f["round_trip_10kw"] = round_trip(f["ocv_50"], f["r_total_mohm"] * 1e-3, 10e3)
    f["pack_kw"] = 110 * d["max_discharge_power_w"] / 1e3
    f["pack_kwh"] = 110 * d["capacity_ah"] * d["nominal_voltage_v"] / 1e3
    return f


def round_trip(v, r, pack_w, cells=110):
    """Steady-state round trip (discharge x charge) of a 110s1p pack at +-pack_w."""
    p = pack_w / cells
    i_d = (v - math.sqrt(v * v - 4 * r * p)) / (2 * r)
    i_c = (v - math.sqrt(v * v + 4 * r * p)) / (2 * r)
    return (p / (v * i_d)) * (v * i_c / -p)


def saft_figures(rint, rc, capacity_ah=4.5):
    s, tc = np.array(rint["soc_frac"]), np.array(rint["temperature_c"])
    at = lambda key, temp, soc: bilinear(tc, s, rint[key], temp, soc)
    cap = rint["sanity"]["capacity_ah_25c"]
    r = at("r_discharge_ohm_per_cell", 25, 0.5)
    f = {"capacity_ah": cap, "mass_kg": rint["cell_mass_kg"]}
    f["wh_per_kg"] = rint["sanity"]["ocv_energy_wh_per_cell_25c_0_to_100pct"] / rint["cell_mass_kg"]
    f["ocv_50"] = at("voc_v_per_cell", 25, 0.5)
    f["ocv_20_80"] = (at("voc_v_per_cell", 25, 0.2), at("voc_v_per_cell", 25, 0.8))
    f["r_ohm_mohm"] = rc["sanity"]["instantaneous_resistance_mohm_25c_50pct"]
    f["r_total_mohm"] = r * 1e3
    f["r_scaled_mohm"] = r * 1e3 * cap / capacity_ah   # same C-rate loss on a 4.5 Ah cell
    f["r_ratio_0c_25c"] = at("r_discharge_ohm_per_cell", 0, 0.5) / r
    f["r_ratio_soc20_soc50"] = at("r_discharge_ohm_per_cell", 25, 0.2) / r
    f["round_trip_10kw"] = round_trip(f["ocv_50"], f["r_scaled_mohm"] * 1e-3, 10e3)
    return f


# ---------------------------------------------------------------------------------------
# Gearbox along driving cycles
# ---------------------------------------------------------------------------------------

# Car used to load the gearbox along the cycles: SPEC §2.5 (SI conventional, Tab. 3.1).
DUTY = dict(mass_kg=1600.0, rotating_mass_factor=1.04, cw_a_m2=0.65, k_r=0.009, rho=1.2,
            final_drive=4.10, final_drive_efficiency=0.97, shift_rpm=1600.0)


def gearbox_duty(cycle_csv, radius_m, ratios, duty=DUTY):
    """Gearbox output speed [rpm], output torque [N*m] and gear per traction step."""
    data = np.loadtxt(cycle_csv, delimiter=",", skiprows=1)
    v = data[:, 1] / 3.6
    vm = 0.5 * (v[1:] + v[:-1])                 # step mean speed, mean acceleration
    a = np.diff(v)
    force = (duty["k_r"] * duty["mass_kg"] * 9.81 + 0.5 * duty["rho"] * duty["cw_a_m2"] * vm ** 2
             + duty["rotating_mass_factor"] * duty["mass_kg"] * a)
    keep = (force > 0) & (vm > 0.5)
    w_wheel = vm[keep] / radius_m
    t_out = force[keep] * radius_m / (duty["final_drive"] * duty["final_drive_efficiency"])
    n_out = w_wheel * duty["final_drive"] / RPM
    ratios = np.asarray(ratios)
    # Highest gear that keeps the engine above the shift speed; first gear otherwise.
    fits = n_out[:, None] * ratios[None, :] >= duty["shift_rpm"]
    gear = np.where(fits.any(axis=1), np.where(fits, np.arange(len(ratios)), -1).max(axis=1), 0)
    return n_out, t_out, gear


def cycle_efficiency(gb, cycle_csv, radius_m, temperature_k, time_mean=False):
    """Gearbox efficiency along a cycle's traction steps: energy-weighted
    sum(P_out)/sum(P_in), or the plain time mean of the efficiency."""
    n_out, t_out, gear = gearbox_duty(cycle_csv, radius_m, gb["ratios"])
    ratios = np.array(gb["ratios"])
    n_in = n_out * ratios[gear]            # gearbox input shaft, behind the clutch
    th1, th2 = gb["efficiency_temperatures_k"]
    eff = np.array(gb["efficiency"])
    lam = math.log(temperature_k / th1) / math.log(th2 / th1)      # Eq. 3.9
    p_in = p_out = 0.0
    effs = []
    for k in range(len(n_out)):
        table = eff[gear[k], 0] + (eff[gear[k], 1] - eff[gear[k], 0]) * lam
        t_in = t_out[k] / ratios[gear[k]]
        for _ in range(4):    # T_in * ratio * eff(T_in) = T_out
            e = bilinear(gb["input_speed_rpm"], gb["input_torque_nm"], table, n_in[k], t_in)
            t_in = t_out[k] / (ratios[gear[k]] * e)
        effs.append(e)
        p_out += t_out[k] * n_out[k]
        p_in += t_in * n_in[k]
    return float(np.mean(effs)) if time_mean else p_out / p_in


def vw_cycle_efficiency(vw, cycle_csv, radius_m, ratios, duty=DUTY):
    """Same duty through the public VW transaxle regression (includes the final drive)."""
    c = vw["loss_model_van_dongen"]
    n_out, t_out, gear = gearbox_duty(cycle_csv, radius_m, ratios)
    g = np.asarray(ratios)[gear] * duty["final_drive"]
    w_out = n_out * RPM / duty["final_drive"]
    t_w = t_out * duty["final_drive"] * duty["final_drive_efficiency"]
    loss = ((c["a_in_spd"] * g + c["a_out_spd"]) * w_out + (c["a_in_trq"] / g + c["a_out_trq"]) * t_w
            + c["a_out_pwr"] * w_out * t_w + c["a_const"])
    p = t_w * w_out
    return p.sum() / (p + np.maximum(loss, 0.0)).sum()


# ---------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------

def fmt(x, nd=1, pct=False):
    if x is None:
        return "—"
    if isinstance(x, tuple):
        return "–".join(fmt(v, nd, pct) for v in x)
    return f"{x * 100:.{nd}f} %" if pct else f"{x:.{nd}f}"


def table(title, header, rows):
    out = [f"### {title}", "", "| " + " | ".join(header) + " |",
           "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def engine_rows(ours, others):
    cols = [ours] + others
    r = [
        ["peak power [kW] @ rpm"] + [f"{fmt(c['peak_power_kw'][0])} @ {c['peak_power_kw'][1]:.0f}" for c in cols],
        ["max torque [N·m]"] + [fmt(c["max_torque_nm"], 0) for c in cols],
        ["min BSFC [g/kWh] @ rpm / bar"] + [f"{c['min_bsfc'][0]:.1f} @ {c['min_bsfc'][1]:.0f} / {c['min_bsfc'][2]:.1f}" for c in cols],
        ["peak brake efficiency"] + [fmt(c["peak_efficiency"], 1, True) for c in cols],
        ["efficiency 2000 rpm, 2 bar"] + [fmt(c["eta_2000rpm_2bar"], 1, True) for c in cols],
    ]
    for b in (4, 8, 12, 16):
        r.append([f"efficiency 1500 rpm, {b} bar"] + [fmt(c["eta_1500rpm"][b], 1, True) for c in cols])
    r.append(["best BMEP at 1500 rpm [bar]"] + [fmt(c["best_bmep_1500rpm"], 2) for c in cols])
    if "min_bsnox" in ours:
        r += [
            ["BSNOx above 25 % load [g/kWh]"] + [fmt(c.get("bsnox_range_above_25pct"), 1) for c in cols],
            ["min BSNOx [g/kWh] @ rpm / bar"] + [f"{c['min_bsnox'][0]:.2f} @ {c['min_bsnox'][1]:.0f} / {c['min_bsnox'][2]:.1f}" if c.get("min_bsnox") else "—" for c in cols],
            ["min BSNOx at 1500 rpm [g/kWh] @ bar"] + [f"{c['min_bsnox_1500rpm'][1]:.2f} @ {c['min_bsnox_1500rpm'][0]:.2f}" if c.get("min_bsnox_1500rpm") else "—" for c in cols],
            ["BSNOx at min-BSFC point [g/kWh]"] + [fmt(c.get("bsnox_at_min_bsfc"), 2) for c in cols],
        ]
    return r


def report():
    ours = {p.name: load(p) for p in sorted(HERE.glob("*.json"))}
    have_public = PUBLIC.is_dir()
    pub = {p.name: load(p) for p in sorted(PUBLIC.glob("*.json"))} if have_public else {}
    out = []

    def eng(name, idle):
        return engine_figures(engine_view(ours[name]), idle)

    si = eng("engine_si_1p8l.json", ours["engine_si_1p8l.json"]["idle_speed_rpm"])
    ci = eng("engine_ci_1p7l.json", ours["engine_ci_1p7l.json"]["idle_speed_rpm"])
    si_pub = [("Saturn 1.9 l SI", "engine_si_saturn_1p9l_95kw.json", 800)]
    ci_pub = [("VW 1.9 l TDI", "engine_ci_vw_1p9l_tdi_ornl_emis.json", 900),
              ("Mercedes OM611 2.2 l", "engine_ci_mercedes_om611_2p2l_swri_emis.json", None),
              ("Mercedes 1.7 l", "engine_ci_mercedes_1p7l_ornl_emis.json", None)]
    for title, mine, label, lst in (("SI engine", si, "ours: SI 1.8 l", si_pub),
                                    ("CI engine", ci, "ours: CI 1.7 l", ci_pub)):
        others = [(lab, engine_figures(engine_view(pub[f], True), idle))
                  for lab, f, idle in lst if f in pub]
        out.append(table(title, ["figure", label] + [o[0] for o in others],
                         engine_rows(mine, [o[1] for o in others])))
    out.append(f"CI minimum BSFC is {100 * (1 - ci['min_bsfc'][0] / si['min_bsfc'][0]):.1f} % "
               "below the SI engine's.\n")

    m_pairs = [("machine_pm_30kw.json", [("UQM 32 kW (cont.)", "motor_pm_uqm_32kw.json"),
                                          ("Honda 49 kW", "motor_pm_honda_49kw.json")]),
               ("machine_pm_90kw.json", [("UQM 100 kW", "motor_pm_uqm_powerphase_100kw.json")]),
               ("machine_pm_100kw.json", [("Mannesmann Sachs 63 kW gen.",
                                           "generator_pm_mannesmann_sachs_63kw.json")])]
    for mine, lst in m_pairs:
        cols = [machine_figures(machine_view(ours[mine]))]
        labels = ["ours: " + ours[mine]["name"].split(" (")[0]]
        for lab, f in lst:
            if f in pub:
                cols.append(machine_figures(machine_view(pub[f], True)))
                labels.append(lab)
        rows = [["max power [kW]"] + [fmt(c["max_power_kw"]) for c in cols],
                ["max torque [N·m]"] + [fmt(c["max_torque_nm"]) for c in cols],
                ["peak motoring efficiency"] + [fmt(c["peak_motoring"], 1, True) for c in cols],
                ["peak generating efficiency"] + [fmt(c["peak_generating"], 1, True) for c in cols],
                ["generating, ≥ 1200 rpm, ≥ 25 % T_max"] + [fmt(c["generating_main_range"], 1, True) for c in cols]]
        out.append(table(ours[mine]["name"], ["figure"] + labels, rows))

    c = cell_figures(ours["cell_liion_4p5ah.json"])
    cols, labels = [c], ["ours: 4.5 Ah"]
    if "battery_liion_saft_6ah_rint.json" in pub:
        cols.append(saft_figures(pub["battery_liion_saft_6ah_rint.json"],
                                 pub["battery_liion_saft_rc_model.json"]))
        labels.append("Saft 6 Ah (7.0 Ah measured)")
    rows = [["capacity [Ah] / mass [kg]"] + [f"{x['capacity_ah']:.2f} / {x['mass_kg']:.3f}" for x in cols],
            ["specific energy [Wh/kg]"] + [fmt(x["wh_per_kg"], 0) for x in cols],
            ["OCV at 50 % SOC, 25 °C [V]"] + [fmt(x["ocv_50"], 3) for x in cols],
            ["OCV at 20 / 80 % SOC [V]"] + [f"{x['ocv_20_80'][0]:.3f} / {x['ocv_20_80'][1]:.3f}" for x in cols],
            ["R_ohm (instantaneous) 25 °C, 50 % [mΩ]"] + [fmt(x["r_ohm_mohm"], 2) for x in cols],
            ["R_ohm + R_ct (DC) 25 °C, 50 % [mΩ]"] + [fmt(x["r_total_mohm"], 2) for x in cols],
            ["DC resistance scaled to 4.5 Ah [mΩ]"] + [fmt(x.get("r_scaled_mohm", x["r_total_mohm"]), 2) for x in cols],
            ["R(0 °C) / R(25 °C)"] + [fmt(x["r_ratio_0c_25c"], 2) for x in cols],
            ["R(20 % SOC) / R(50 % SOC)"] + [fmt(x["r_ratio_soc20_soc50"], 2) for x in cols],
            ["110s1p round trip at ±10 kW (4.5 Ah cells)"] + [fmt(x["round_trip_10kw"], 1, True) for x in cols]]
    out.append(table("Li-ion cell", ["figure"] + labels, rows))
    out.append(f"110s1p pack: {c['pack_kwh']:.3f} kWh, {c['pack_kw']:.1f} kW.\n")

    gb = ours["gearbox_6mt.json"]
    radius = ours["wheel_205_55r16.json"]["dynamic_radius_m"]
    eff = np.array(gb["efficiency"])
    at = lambda g, k, rpm, tq: bilinear(gb["input_speed_rpm"], gb["input_torque_nm"], eff[g, k], rpm, tq)
    rows = [[f"gear {g + 1} ({gb['ratios'][g]})",
             f"{at(g, 0, 2000, 100):.3f} / {at(g, 1, 2000, 100):.3f}",
             f"{at(g, 0, 2000, 20):.3f} / {at(g, 1, 2000, 20):.3f}"] for g in range(len(gb["ratios"]))]
    out.append(table("6-speed gearbox, efficiency at 2000 rpm input (313 K / 353 K)",
                     ["gear", "100 N·m", "20 N·m"], rows))
    vw = pub.get("gearbox_manual_5spd_vw_loss_model.json")
    if vw:
        out.append("VW transaxle regression (public, gearbox + final drive) at 2000 rpm / 100 N·m "
                   "input: " + ", ".join(f"{x:.3f}" for x in vw["sanity"]["eta_jetta_at_100nm_2000rpm_input_by_gear"])
                   + " (gears 1–5).\n")
    rows = []
    for cyc in CYCLE_FILES:
        f = cycle_file(cyc)
        if f:
            row = [cyc] + [fmt(cycle_efficiency(gb, f, radius, th, tm), 1, True)
                           for tm in (False, True) for th in (313.15, 353.15)]
            if vw:
                row.append(fmt(vw_cycle_efficiency(vw, f, radius, gb["ratios"]), 1, True))
            rows.append(row)
    hdr = (["cycle", "energy-weighted 313 K", "energy-weighted 353 K", "time mean 313 K",
            "time mean 353 K"] + (["VW regression, energy-weighted (incl. final drive)"] if vw else []))
    if rows:
        out.append(table("Gearbox efficiency along cycles' traction steps (1600 kg car, final "
                         f"drive {DUTY['final_drive']}, upshift above {DUTY['shift_rpm']:.0f} rpm)",
                         hdr, rows))

    wh = ours["wheel_205_55r16.json"]
    pw = pub.get("wheel_tyre_205_55r16.json")
    rows = [["dynamic radius [m]", f"{wh['dynamic_radius_m']:.4f}",
             f"{pw['dynamic_rolling_radius_m_estimate']:.4f}" if pw else "—"],
            ["inertia (wheel + tyre + disc) [kg·m²]", f"{wh['inertia_kg_m2']:.3f}", "—"]]
    out.append(table("Wheel 205/55 R16", ["figure", "ours", "public (co2mpas rule)"], rows))
    if not have_public:
        out.append("(public maps not found: only our figures are shown)\n")
    return "\n".join(out)


if __name__ == "__main__":
    print(report())
