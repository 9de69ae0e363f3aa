#include "hev/components/battery.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "../json_reader.hpp"
#include "hev/errors.hpp"
#include "hev/units.hpp"

namespace hev {

Cell Cell::load(const std::filesystem::path& path) {
    // Physical ranges per cell: docs/file-formats.md lists the same numbers.
    using io::Range;
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-cell", 1);
    Cell c;
    c.name = r.has("name") ? r.text("name") : path.stem().string();
    c.capacity_c = units::ah_to_coulomb(r.in_range("capacity_ah", Range::closed(0.001, 1000)));
    c.nominal_voltage = r.in_range("nominal_voltage_v", Range::closed(0.5, 60));
    c.mass_kg = r.in_range("mass_kg", Range::closed(0.001, 100));
    c.specific_heat = r.in_range("specific_heat_j_per_kg_k", Range::closed(100, 5000));
    c.max_discharge_power = r.in_range("max_discharge_power_w", Range::left_open(0, 100000));
    c.max_charge_power = r.in_range("max_charge_power_w", Range::left_open(0, 100000));
    const Axis soc = r.axis_in("soc", Range::closed(0, 1));
    const Axis temp = r.axis_in("temperature_k", Range::kelvin_closed(200, 400));
    const auto nt = static_cast<std::size_t>(temp.size()), ns = static_cast<std::size_t>(soc.size());
    auto table = [&](const std::string& key, const Range& range) {
        return Table2D(temp, soc, r.matrix_in(key, nt, ns, range), r.file() + ": " + key);
    };
    c.ocv = table("ocv_v", Range::closed(0.5, 60));
    c.r_ohm = table("r_ohm_ohm", Range::closed(1e-6, 10));
    c.r_ct = table("r_ct_ohm", Range::closed(1e-6, 10));
    c.c_dl = table("c_dl_f", Range::closed(0.001, 1e7));
    r.finish();
    return c;
}

Battery::Battery(Cell cell, PackLayout layout) : cell_(std::move(cell)), layout_(layout) {
    const auto& l = layout_;
    if (l.series < 1 || l.parallel < 1) throw InputError("battery", "series/parallel", "must be >= 1");
    if (!(l.soc_min >= 0 && l.soc_min < l.soc_max && l.soc_max <= 1))
        throw InputError("battery", "soc_min/soc_max", "need 0 <= soc_min < soc_max <= 1");
    if (!(l.soc_derating_band >= 0 && 2 * l.soc_derating_band < l.soc_max - l.soc_min))
        throw InputError("battery", "soc_derating_band", "must be >= 0 and fit twice inside the SOC window");
    if (!(l.temperature_derating_k >= 0)) throw InputError("battery", "temperature_derating_k", "must be >= 0");
    series_over_parallel_ = static_cast<double>(l.series) / l.parallel;
}

double Battery::derating(const State& s, bool discharge) const {
    const auto& l = layout_;
    auto ramp = [](double distance, double band) {
        if (distance <= 0) return 0.0;
        return band > 0 ? std::min(1.0, distance / band) : 1.0;
    };
    const double soc_factor = discharge ? ramp(s.soc - l.soc_min, l.soc_derating_band)
                                        : ramp(l.soc_max - s.soc, l.soc_derating_band);
    const double temp_factor = ramp(l.temperature_max_k - s.temperature, l.temperature_derating_k);
    return soc_factor * temp_factor;
}

double Battery::max_discharge_power(const State& s) const {
    const double e = ocv(s.soc, s.temperature) - s.v_ct;
    const double circuit = e * e / (4.0 * r_ohm(s.soc, s.temperature));
    return std::min(circuit, cell_.max_discharge_power * cells() * derating(s, true));
}

double Battery::max_charge_power(const State& s) const {
    return cell_.max_charge_power * cells() * derating(s, false);
}

Battery::Step Battery::solve(const State& s, double power) const {
    Step out;
    out.ocv = ocv(s.soc, s.temperature);
    const double r = r_ohm(s.soc, s.temperature);
    const double e = out.ocv - s.v_ct;
    double disc = e * e - 4.0 * r * power;
    if (disc < 0) {  // beyond the pack's power limit: deliver the limit e²/(4R)
        out.feasible = false;
        disc = 0;
    }
    // Numerically stable root of R·i² − e·i + P = 0 (the small one).
    out.current = 2.0 * (out.feasible ? power : e * e / (4.0 * r)) / (e + std::sqrt(disc));
    out.voltage = e - r * out.current;
    out.chemical_power = out.ocv * out.current;
    return out;
}

Battery::Step Battery::advance(State& s, double power, double dt, double ambient_k) const {
    Step out = solve(s, power);
    const double rct = r_ct(s.soc, s.temperature);
    const double tau = rct * c_dl(s.soc, s.temperature);
    const double r = r_ohm(s.soc, s.temperature);
    // Exact RC response to a constant current over the step.
    const double v_inf = out.current * rct;
    const double v_end = v_inf + (s.v_ct - v_inf) * std::exp(-dt / tau);
    const double i_ct = 0.5 * (s.v_ct + v_end) / rct;
    out.heat = r * out.current * out.current + rct * i_ct * i_ct;
    s.v_ct = v_end;
    s.soc -= out.current * dt / capacity_c();
    const auto& l = layout_;
    const double h = s.temperature > l.fan_on_temperature_k ? l.fan_conductance_w_per_k : l.passive_conductance_w_per_k;
    const double heat_capacity = mass_kg() * cell_.specific_heat;
    if (h > 0) {
        const double eq = ambient_k + out.heat / h;
        s.temperature = eq + (s.temperature - eq) * std::exp(-h * dt / heat_capacity);
    } else {
        s.temperature += out.heat * dt / heat_capacity;
    }
    return out;
}

PackKernel::PackKernel(const Battery& b, double dt, double ambient_k) : dt_(dt) {
    const Cell& c = b.cell();
    const double sp = static_cast<double>(b.layout().series) / b.layout().parallel;
    auto scaled = [&](const Table2D& t, double k) {
        std::vector<double> v = t.values();
        for (double& x : v) x *= k;
        return Table2D(t.x(), t.y(), std::move(v));
    };
    const Table2D ocv = scaled(c.ocv, b.layout().series), r_ohm = scaled(c.r_ohm, sp), r_ct = scaled(c.r_ct, sp);
    std::vector<double> decay(c.r_ct.values().size());
    for (std::size_t i = 0; i < decay.size(); ++i) decay[i] = std::exp(-dt / (c.r_ct.values()[i] * c.c_dl.values()[i]));
    const Table2D decay_table(c.r_ct.x(), c.r_ct.y(), std::move(decay));
    circuit_ = Table2DSet<4>({&ocv, &r_ohm, &r_ct, &decay_table});
    inv_capacity_ = 1.0 / b.capacity_c();
    rated_discharge_ = c.max_discharge_power * b.cells();
    rated_charge_ = c.max_charge_power * b.cells();
    const double heat_capacity = b.mass_kg() * c.specific_heat;
    const auto& l = b.layout();
    fan_on_k_ = l.fan_on_temperature_k;
    fan_ = ThermalStep::exact(l.fan_conductance_w_per_k, heat_capacity, ambient_k, dt);
    passive_ = ThermalStep::exact(l.passive_conductance_w_per_k, heat_capacity, ambient_k, dt);
    soc_min_ = l.soc_min;
    soc_max_ = l.soc_max;
    band_soc_ = l.soc_derating_band;
    inv_soc_band_ = l.soc_derating_band > 0 ? 1.0 / l.soc_derating_band : 1e12;
    temp_max_ = l.temperature_max_k;
    band_temp_ = l.temperature_derating_k;
    inv_temp_band_ = l.temperature_derating_k > 0 ? 1.0 / l.temperature_derating_k : 1e12;
    capacity_per_dt_ = b.capacity_c() / dt;
    // |i| ≤ min(e/(2R), 2P/e) ≤ √(P/R) discharging and |i| ≤ √(P/R) charging (e > 0): the
    // most SOC one step at the rated power can move, with a margin for rounding.
    const auto& rv = r_ohm.values();
    const double r_min = rv.empty() ? 0.0 : *std::min_element(rv.begin(), rv.end());
    auto reach = [&](double rated) {
        const double r = r_min > 0 ? 1.01 * std::sqrt(rated / r_min) * dt * inv_capacity_ : 0.0;
        return std::isfinite(r) && r_min > 0 ? r : std::numeric_limits<double>::infinity();
    };
    low_check_ = soc_min_ + std::max(band_soc_, reach(rated_discharge_));
    high_check_ = soc_max_ - std::max(band_soc_, reach(rated_charge_));
    // Inside the band the power is at most P_r·x/band, x the SOC left to the bound, and a step
    // moves the SOC by P·dt/(V·Q). The terminal voltage is V ≥ e/2 discharging (the smaller root
    // of P = e·i − R·i²) and V ≥ e charging, so the step stays within x whenever e reaches the
    // thresholds below (1 % margin; the clamp in advance() absorbs rounding).
    if (band_soc_ > 0) {
        const double per_band = 1.01 * dt * inv_capacity_ / band_soc_;
        e_uncapped_discharge_ = 2 * rated_discharge_ * per_band;
        e_uncapped_charge_ = rated_charge_ * per_band;
    }
}

}  // namespace hev
