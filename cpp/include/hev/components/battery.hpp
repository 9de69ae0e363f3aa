#pragma once
// Li-ion battery pack [2.2.3, 3.1.3], SPEC §2.3: n_s cells in series, n_p strings in parallel.
//
// Equivalent circuit (Fig. 3.3), v_ct the voltage over the R_ct ∥ C_dl pair:
//   V = V_oc − R_ohm·i − v_ct,   C_dl·dv_ct/dt = i − v_ct/R_ct,   P = V·i
//   i = (V_oc − v_ct − sqrt((V_oc − v_ct)² − 4·R_ohm·P)) / (2·R_ohm)   (negative discriminant: infeasible)
//   SOC(t) = (Q_0 − ∫i dt)/Q                                            Eq. 3.4
//   c_p·M·dθ/dt = R_ohm·i² + R_ct·i_ct² − fan·H·(θ − θ_air)              Eq. 3.5/3.6
// Over a step the current is held constant; v_ct and θ use exact exponential updates.
// Power limits derate linearly in a band near the SOC bounds and below θ_max (Fig. 3.5). The
// kernel's limits (PackKernel) also cap the power at what brings the SOC exactly onto a bound
// in one step, so the SOC never leaves [soc_min, soc_max] whatever the step length.
#include <filesystem>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "hev/components/thermal.hpp"
#include "hev/table.hpp"

namespace hev {

struct Cell {
    /// Reads an `hevcpp-cell` file (docs/file-formats.md); throws InputError.
    static Cell load(const std::filesystem::path& path);

    std::string name;
    double capacity_c = 0;          ///< [C]
    double nominal_voltage = 0;     ///< [V]
    double mass_kg = 0;
    double specific_heat = 0;       ///< [J/(kg·K)]
    double max_discharge_power = 0; ///< [W] per cell
    double max_charge_power = 0;    ///< [W] per cell
    Table2D ocv, r_ohm, r_ct, c_dl; ///< over temperature [K] × SOC [-]
};

struct PackLayout {
    int series = 1, parallel = 1;
    double soc_min = 0.2, soc_max = 0.8;
    double soc_derating_band = 0.05;        ///< power falls linearly to 0 over this SOC band at each bound
    double temperature_max_k = 328.0;       ///< θ_max: no power above it
    double temperature_derating_k = 10.0;   ///< power falls linearly to 0 over this band below θ_max
    double fan_on_temperature_k = 308.15;
    double fan_conductance_w_per_k = 0;     ///< H_batt with the fan on
    double passive_conductance_w_per_k = 0; ///< natural convection with the fan off
};

class Battery {
public:
    struct State {
        double soc = 0.6;
        double v_ct = 0.0;        ///< voltage over the RC pair [V]
        double temperature = 298.15;
    };
    struct Step {
        double current = 0;       ///< [A], positive discharging
        double voltage = 0;       ///< terminal [V]
        double ocv = 0;           ///< [V]
        double chemical_power = 0;///< V_oc·i [W]
        double heat = 0;          ///< R_ohm·i² + R_ct·i_ct² [W]
        bool feasible = true;     ///< false: power beyond the circuit's limit, clipped to it
    };

    Battery(Cell cell, PackLayout layout);

    const Cell& cell() const { return cell_; }
    const PackLayout& layout() const { return layout_; }
    double capacity_c() const { return cell_.capacity_c * layout_.parallel; }
    double nominal_energy_j() const { return capacity_c() * cell_.nominal_voltage * layout_.series; }
    double mass_kg() const { return cell_.mass_kg * layout_.series * layout_.parallel; }
    int cells() const { return layout_.series * layout_.parallel; }

    double ocv(double soc, double theta) const { return cell_.ocv(theta, soc) * layout_.series; }
    double r_ohm(double soc, double theta) const { return cell_.r_ohm(theta, soc) * series_over_parallel_; }
    double r_ct(double soc, double theta) const { return cell_.r_ct(theta, soc) * series_over_parallel_; }
    double c_dl(double soc, double theta) const { return cell_.c_dl(theta, soc) / series_over_parallel_; }

    /// Derating multiplier in [0, 1] for discharge (`discharge` true) or charge.
    double derating(const State& s, bool discharge) const;
    /// Largest discharge power [W] now: rating, derating and the circuit's own limit.
    double max_discharge_power(const State& s) const;
    /// Largest charge power magnitude [W] now.
    double max_charge_power(const State& s) const;
    /// Current for terminal power P at the state (quadratic solve); `feasible` false if beyond the limit.
    Step solve(const State& s, double power) const;
    /// Advances the state by dt at constant terminal power P (clipped to the circuit limit).
    Step advance(State& s, double power, double dt, double ambient_k) const;

private:
    Cell cell_;
    PackLayout layout_;
    double series_over_parallel_ = 1;
};

/// The pack prepared for a fixed step dt: pack-level tables on the cell's grid (the RC decay
/// exp(−dt/(R_ct·C_dl)) tabulated too), so that a kernel step costs two axis locations, four
/// bilinear lookups and one square root. Same equations as Battery::advance.
class PackKernel {
public:
    PackKernel(const Battery& battery, double dt, double ambient_k);

    /// The pack's circuit at a state: looked up once per step, used for the limits and the step.
    struct Point {
        AxisPos temperature, soc;
        double ocv = 0, r_ohm = 0, r_ct = 0, decay = 0;
        double discharge = 0;  ///< largest terminal power now [W]: ratings × derating, and e²/(4R)
        double charge = 0;     ///< largest charging power magnitude now [W]
    };
    Point at(const Battery::State& s) const noexcept { return at(s, Point{}); }
    /// The same, faster when the state still lies in the grid cells of `previous` (a step ago).
    Point at(const Battery::State& s, const Point& previous) const noexcept;
    /// Advances `s` by one step at terminal power P (clipped to the circuit's limit, flagged in
    /// `out.feasible`); fills current, OCV, chemical power and heat.
    void advance(Battery::State& s, const Point& p, double power, Battery::Step& out) const noexcept;
    void advance(Battery::State& s, double power, Battery::Step& out) const noexcept { advance(s, at(s), power, out); }
    /// Current [A] for terminal power P at the circuit `p` with RC voltage `v_ct`. Beyond the
    /// circuit's limit `power` is clipped to it and `feasible` set false.
    static double current(const Point& p, double v_ct, double& power, bool& feasible) noexcept;

private:
    double dt_;
    Table2DSet<4> circuit_;                // V_oc, R_ohm, R_ct, exp(−dt/τ) over temperature × SOC, pack level
    double inv_capacity_ = 0;              // 1/Q [1/C]
    double rated_discharge_ = 0, rated_charge_ = 0;
    double fan_on_k_ = 0;
    ThermalStep fan_, passive_;            // Eq. 3.5/3.6 with the fan on and off
    double soc_min_ = 0, soc_max_ = 1, band_soc_ = 0, inv_soc_band_ = 0, temp_max_ = 0, band_temp_ = 0, inv_temp_band_ = 0;
    // Below low_check_ (above high_check_) the SOC derating band or the one-step limit may bind:
    // the band, or the most SOC one step can move (|i| ≤ √(P_rated/R_min), see at()).
    double low_check_ = 0, high_check_ = 1;
    // At or above these e = V_oc − v_ct the linear derating band alone keeps a step inside the
    // window (see the constructor): the one-step caps are then skipped by a predicted branch
    // and stay off the SOC's step-to-step dependency chain.
    double e_uncapped_discharge_ = std::numeric_limits<double>::infinity();
    double e_uncapped_charge_ = std::numeric_limits<double>::infinity();
    double capacity_per_dt_ = 0;           // Q/dt [A per unit SOC]
};

// The kernels' per-step calls: defined here so that they inline.
[[gnu::always_inline]] inline PackKernel::Point PackKernel::at(const Battery::State& s, const Point& previous) const noexcept {
    Point p;
    p.temperature = circuit_.x().locate_near(s.temperature, OutOfRange::clamp, previous.temperature.i);
    p.soc = circuit_.y().locate_near(s.soc, OutOfRange::clamp, previous.soc.i);
    const auto c = circuit_.at(p.temperature, p.soc);
    p.ocv = c[0];
    p.r_ohm = c[1];
    p.r_ct = c[2];
    p.decay = c[3];
    const double e = p.ocv - s.v_ct;
    // Derating (Fig. 3.5): full power away from the SOC bounds and below the temperature band.
    double discharge = rated_discharge_, charge = rated_charge_;
    // Near a bound the power that would carry the SOC exactly onto it in one step caps the
    // rating too, so that no step length leaves the window: the current i_b = ΔSOC·Q/dt
    // delivers P = i_b·(e − R·i_b) discharging (at most the circuit's e²/(4R), reached at
    // i = e/(2R)) and takes P = i_b·(e + R·i_b) charging.
    if (s.soc < low_check_) [[unlikely]] {
        discharge *= std::clamp((s.soc - soc_min_) * inv_soc_band_, 0.0, 1.0);
        // Beyond i = e/(2R) the circuit's own limit (below) rules; tested without a division.
        if (e < e_uncapped_discharge_) [[unlikely]] {
            const double i_b = std::max(s.soc - soc_min_, 0.0) * capacity_per_dt_;
            const double r_i = p.r_ohm * i_b;
            if (r_i + r_i < e) discharge = std::min(discharge, i_b * (e - r_i));
        }
    }
    if (s.soc > high_check_) [[unlikely]] {
        charge *= std::clamp((soc_max_ - s.soc) * inv_soc_band_, 0.0, 1.0);
        if (e < e_uncapped_charge_) [[unlikely]] {
            const double i_b = std::max(soc_max_ - s.soc, 0.0) * capacity_per_dt_;
            charge = std::min(charge, i_b * (e + p.r_ohm * i_b));
        }
    }
    if (s.temperature > temp_max_ - band_temp_) [[unlikely]] {
        const double t = std::clamp((temp_max_ - s.temperature) * inv_temp_band_, 0.0, 1.0);
        discharge *= t;
        charge *= t;
    }
    p.discharge = std::min(e * e / (4.0 * p.r_ohm), discharge);
    p.charge = charge;
    return p;
}

inline double PackKernel::current(const Point& p, double v_ct, double& power, bool& feasible) noexcept {
    const double e = p.ocv - v_ct;
    double disc = e * e - 4.0 * p.r_ohm * power;
    feasible = disc >= 0;
    if (!feasible) {
        power = e * e / (4.0 * p.r_ohm);
        disc = 0;
    }
    // The small root of R·i² − e·i + P = 0. The form (e − √disc)/(2R) lets 1/(2R) be ready before
    // the square root, keeping a division off the SOC's step-to-step chain; its cancellation at
    // small discharge costs at most a few ulp(e)/(2R), about 1e-13 A on the shipped packs.
    return (e - std::sqrt(disc)) * (0.5 / p.r_ohm);
}

// A state's step-to-step chain (θ → circuit → current → heat → θ, and SOC, v_ct alike) sets the
// kernels' speed, not their instruction count: the updates below are arranged so that the
// current and the heat enter last, and no division waits on them.
inline void PackKernel::advance(Battery::State& s, const Point& p, double power, Battery::Step& out) const noexcept {
    const double e = p.ocv - s.v_ct;
    const double g_ct = 1.0 / p.r_ct;
    // v_ct relaxes exactly towards R_ct·i: v_end = d·v_ct + (1 − d)·R_ct·i, with its mean over the step
    const double v_gain = (1.0 - p.decay) * p.r_ct;
    const double v_rest = s.v_ct * p.decay, v_mean_rest = 0.5 * (s.v_ct + v_rest);
    const double i = current(p, s.v_ct, power, out.feasible);
    const double v_mean = v_mean_rest + 0.5 * v_gain * i;
    out.current = i;
    out.ocv = p.ocv;
    out.voltage = e - p.r_ohm * i;
    out.chemical_power = p.ocv * i;
    out.heat = p.r_ohm * i * i + v_mean * v_mean * g_ct;  // R_ct·i_ct² with i_ct = v_ct/R_ct
    s.v_ct = v_rest + v_gain * i;
    s.soc -= i * (dt_ * inv_capacity_);
    // at() limits the power so that the SOC lands on a bound at most; this only absorbs the
    // rounding of the current's square root there.
    if (s.soc < soc_min_ || s.soc > soc_max_) [[unlikely]]
        s.soc = std::clamp(s.soc, soc_min_, soc_max_);
    s.temperature = (s.temperature > fan_on_k_ ? fan_ : passive_).next(s.temperature, out.heat);
}

}  // namespace hev
