#include "hev/powertrains/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <mutex>

#include "driveline.hpp"
#include "gearbox_side.hpp"
#include "hev/errors.hpp"
#include "hybrid_problem.ipp"

namespace hev {

struct P2Topology::RuleControl {
    ParallelRule rule;
    double sustain;      ///< SOC to sustain at standstill
    double kinetic_soc;  ///< SOC that braking from 1 m/s of speed (per v²) brings back (Eq. 3.28)
    bool plug_in;
    double p_aux;        ///< the accessories on the battery [W]
    double inv_dt;       ///< 1/dt [1/s]
    double operator()(const ParallelNow& now, const Step& s) const {
        const double soc = now.soc, p_need = now.p_need;
        // What the machine can give now: its torque limit and the battery's discharge limit
        // (with a margin for the machine's losses). Beyond it the engine must run, else the
        // trace is left short.
        const double machine = std::min(s.t_motor * s.w_m, 0.85 * (now.battery.discharge - p_aux));
        // Aim below the SOC to sustain by the SOC that braking from the present speed brings back.
        const double aim = sustain - kinetic_soc * s.v * s.v;
        if (soc > aim && (plug_in || p_need < rule.electric_below_w) && p_need <= machine)
            return p_need;  // electric (depleting)
        // negative: the engine charges; positive: the machine assists, within what it can give
        // and never so far that the engine stops while the machine cannot carry the demand
        const double shift = std::min(std::clamp(rule.soc_gain_w * (soc - aim), -rule.max_shift_w, rule.max_shift_w),
                                      std::max(machine, 0.0));
        // Never more than the engine can give at this speed (a charging shift at a high demand
        // would otherwise leave the trace short): the machine takes what lies beyond 95 % of it.
        const double spin_up = now.engine_was_on ? 0.0 : s.e_start * inv_dt;  // a start spins the engine up
        const double engine_power = (s.t_max * s.w_e - s.p_engine_inertia - spin_up) / s.slip_ratio;
        return std::max(shift, p_need - 0.95 * engine_power);
    }
};

struct P2Topology::BestTable : detail::BestPointsTable {};

P2Topology::P2Topology(ParallelCar car, Cycle cycle, HybridOptions options, Extra)
    : GearboxSideCore(std::move(car), std::move(cycle), options), best_(std::make_shared<BestTable>()) {
    build();
}

const P2Topology::BestPoints& P2Topology::best_points(int k) const {
    return best_->at(car_.drivetrain.engine, steps_, k, [](const Step& s) { return s.kind != Kind::standstill; });
}

void P2Topology::build() {
    const auto& d = car_.drivetrain;
    const auto& e = d.engine;
    const auto& gb = d.gearbox;
    const auto& m = car_.machine;
    const double dt = cycle_.dt;
    const double eps_fd = d.final_drive_efficiency;
    const int n = cycle_.steps();
    // Each step is copied from a blank one where it is filled (as ConventionalProblem::build).
    const Step blank{};
    steps_.clear();
    steps_.reserve(static_cast<std::size_t>(n));
    gearbox_weight_ = detail::gearbox_weight_table(gb);
    const auto road = road_demand();
    const detail::EngineCurves curves(e);
    detail::GearboxThermalSteps gearbox_thermal(gb, options_.sim.ambient_k, dt);
    detail::GearEfficiencies gear_efficiencies;  // solved side by side once every step is queued

    const double shaft_inertia = gb.input_inertia + m.inertia;
    double rot_prev_end = 0, rot_start = 0;
    for (int k = 0; k < n; ++k) {
        Step& s = steps_.emplace_back(blank);
        const double v0 = cycle_.speed[static_cast<std::size_t>(k)];
        const double v1 = cycle_.speed[static_cast<std::size_t>(k) + 1];
        s.v = road[static_cast<std::size_t>(k)].v;
        s.p_wheel = road[static_cast<std::size_t>(k)].p_wheel;
        s.gearbox_thermal = gearbox_thermal.at(s.v);

        double wi0 = 0, wi1 = 0;
        if (!road[static_cast<std::size_t>(k)].standstill) {
            s.kind = s.p_wheel >= 0 ? Kind::traction : Kind::braking;
            const int g = detail::schedule_gear(d, s.v, s.p_wheel, std::max(v0, v1));
            s.gear = g + 1;
            wi0 = detail::input_speed(d, g, v0);
            wi1 = detail::input_speed(d, g, v1);
        }
        // Input shaft and machine: ½·I·ω² at the step's ends; a rise at a gear change is drawn
        // from the shaft in this step, a drop is dissipated.
        const double rot0 = 0.5 * shaft_inertia * wi0 * wi0, rot1 = 0.5 * shaft_inertia * wi1 * wi1;
        s.p_in_inertia = (rot1 - rot0) / dt;
        if (k == 0) {
            rot_start = rot0;
        } else {
            const double jump = rot0 - rot_prev_end;
            if (jump > 0) s.p_in_inertia += jump / dt;
            else fixed_audit_.speed_changes -= jump;
        }
        rot_prev_end = rot1;
        if (s.kind == Kind::standstill) continue;

        s.w_m = 0.5 * (wi0 + wi1);
        s.inv_w_m = s.w_m > 0 ? 1.0 / s.w_m : 0.0;
        const double w_m_clamped = std::min(s.w_m, m.max_speed());
        const detail::MachineAt at = detail::machine_at(m, w_m_clamped);
        s.machine_speed_pos = at.speed_pos;
        s.t_motor = s.w_m <= m.max_speed() ? at.t_motor : 0.0;
        s.t_generator = s.w_m <= m.max_speed() ? at.t_generator : 0.0;
        s.p_gear = s.p_wheel >= 0 ? s.p_wheel / eps_fd : s.p_wheel * eps_fd;
        const auto gi = static_cast<std::size_t>(s.gear - 1);
        gear_efficiencies.add(gb.efficiency_1[gi], gb.efficiency_2[gi], s.w_m, s.p_gear, s.p_in_inertia, &s.eps_1, &s.eps_2);

        // The engine, should it run: at the input speed, or at the clutch's engage speed at launch.
        s.engine_allowed = std::max(wi0, wi1) <= e.max_speed() && s.kind == Kind::traction;
        s.slip = std::min(wi0, wi1) < d.clutch_engage_speed;
        const double we0 = s.slip ? std::max(wi0, d.clutch_engage_speed) : wi0;
        const double we1 = s.slip ? std::max(wi1, d.clutch_engage_speed) : wi1;
        s.w_e = std::clamp(0.5 * (we0 + we1), e.min_speed(), e.max_speed());
        s.inv_w_e = 1.0 / s.w_e;
        s.slip_ratio = s.w_e * s.inv_w_m;
        curves.at(s.w_e, s.engine_speed_pos, s.t_max, s.t_mot, s.t_fr_extra);
        s.e_start = 0.5 * e.inertia * we0 * we0;
        s.e_end = 0.5 * e.inertia * we1 * we1;
        s.p_engine_inertia = (s.e_end - s.e_start) / dt;
    }
    fixed_audit_.rotational = rot_prev_end - rot_start;
    gear_efficiencies.flush();

    for (Step& s : steps_) {
        if (s.kind != Kind::traction) continue;
        // Bounds: generate at most the machine's limit, motor at most its limit and never
        // beyond the demand (more is electric-only all the same).
        const double p_need_hot = s.p_gear / s.eps_2 + s.p_in_inertia;
        s.lo = -s.t_generator * s.w_m;
        s.hi = std::min(s.t_motor * s.w_m, std::max(p_need_hot, 0.0));
        s.hi_is_demand = s.hi < s.t_motor * s.w_m;
        if (!s.engine_allowed) s.lo = s.hi;
        s.active = s.engine_allowed;
    }
}

P2Topology::State P2Topology::initial_state() const {
    return detail::initial_gearbox_side_state(car_.drivetrain, options_, soc_start_);
}

auto P2Topology::make_rule(const ParallelRule& rule) const -> RuleControl {
    const double kinetic_per_v2 = rule.regen_credit * 0.5 * car_.drivetrain.body.equivalent_mass();
    const auto& l = car_.battery.layout();
    // A plug-in's target is its SOC floor, where the battery gives no power: sustain just above.
    const double sustain = car_.plug_in ? std::max(soc_target_, l.soc_min + rule.floor_margin) : soc_target_;
    return RuleControl{rule, sustain, kinetic_per_v2 / car_.battery.nominal_energy_j(), car_.plug_in,
                       car_.drivetrain.auxiliary_power, 1.0 / cycle_.dt};
}

struct P2Topology::EngineOut {
    double p_ice = 0, torque = 0, fuel = 0, nox = 0;
    double short_w = 0;  ///< power the engine could not give [W]
    double p_slip = 0;   ///< clutch-1 slip loss [W]
    bool on = false;
};

/// The engine giving `p_clutch` to clutch 1 at a traction step (started if it was off).
[[gnu::always_inline]] inline P2Topology::EngineOut P2Topology::engine_step(const Step& s, double p_clutch, double th_e,
                                                                                      bool was_on, double e_prev_end) const {
    EngineOut o;
    if (!s.engine_allowed) {
        o.short_w = p_clutch;  // nothing can give it
        return o;
    }
    const auto& e = car_.drivetrain.engine;
    const bool qs = options_.quasi_static;
    o.on = true;
    const double spin = qs ? 0.0 : was_on ? std::max(0.0, s.e_start - e_prev_end) : s.e_start;
    o.p_slip = s.slip ? p_clutch * (s.slip_ratio - 1.0) : 0.0;
    const double p_ice = p_clutch + o.p_slip + (qs ? 0.0 : s.p_engine_inertia) + spin / cycle_.dt;
    double torque = p_ice * s.inv_w_e;
    if (torque > s.t_max) {
        o.short_w = (torque - s.t_max) * s.w_e;
        torque = s.t_max;
    }
    const double fr = th_e < e.warmup.warm_temperature_k
                          ? s.t_fr_extra * friction_factor_.at(friction_factor_.axis().locate(th_e, OutOfRange::clamp))
                          : 0.0;
    if (torque > s.t_mot - fr) {
        const auto fn = e.fuel_nox.at(s.engine_speed_pos, e.fuel.y().locate(torque + fr, OutOfRange::clamp));
        o.fuel = std::max(0.0, fn[0]);
        o.nox = std::max(0.0, fn[1]);
    }
    o.torque = torque;
    o.p_ice = torque * s.w_e;
    return o;
}

namespace {
/// The machine power a traction step applies for an asked one: clamped to the bounds; at or above
/// the demand (or at the upper bound where it is the demand) electric-only. `cut`: |asked − clamped|.
[[gnu::always_inline]] inline double applied_machine_power(const P2Topology::Step& s, double p_need, double asked,
                                                           double& cut) {
    const double clamped = std::clamp(asked, s.lo, std::max(s.hi, s.lo));
    cut = std::abs(asked - clamped);
    // The gearbox's temperature moves the demand a little within the run, hence the second test.
    const bool electric = clamped >= p_need || (s.hi_is_demand && clamped >= s.hi);
    return s.engine_allowed && !electric ? clamped : std::min(p_need, s.t_motor * s.w_m);
}

/// A running engine is needed when clutch 1 must carry more than rounding.
inline bool engine_needed(double p_clutch, double p_need) { return p_clutch > 1e-9 * std::abs(p_need) + 1e-12; }
}  // namespace

ParallelCandidate P2Topology::candidate(const ParallelNow& now, double p_em) const {
    if (now.k < 0 || now.k >= steps()) throw InputError("candidate", "k", "must be a step of the cycle");
    const Step& s = steps_[static_cast<std::size_t>(now.k)];
    if (s.kind != Kind::traction) throw InputError("candidate", "k", "must be a traction step");
    ParallelCandidate c;
    double cut = 0;
    c.p_em = applied_machine_power(s, now.p_need, p_em, cut);
    c.p_el = machine_electric(s, c.p_em);
    fit_battery(s, now.battery, c.p_em, c.p_el);
    const double p_clutch = now.p_need - c.p_em;
    if (engine_needed(p_clutch, now.p_need)) {
        const auto eo = engine_step(s, p_clutch, now.engine_temperature, now.engine_was_on, now.engine_energy);
        c.engine_on = eo.on;
        c.p_ice = eo.p_ice;
        c.fuel = eo.fuel;
        c.nox = eo.nox;
        c.not_supplied = eo.short_w;
    }
    c.p_batt = battery_power(now.battery, c.p_el, c.not_supplied);
    c.p_chem = detail::candidate_chemical_power(now.battery, now.v_ct, c.p_batt, c.not_supplied);
    return c;
}

template <bool Full, class Control>
[[gnu::always_inline]] inline P2Topology::Flows P2Topology::step(int k, const Step& s, State& st, const Battery::State& batt,
                                                                 const PackKernel::Point& lim, Control& control,
                                                                 Scratch& sc, double& saturated) const {
    const double dt = sc.dt, eps_fd = sc.eps_fd;
    const bool qs = sc.qs;
    Flows f;
    if (s.kind != Kind::standstill) {
        sc.gearbox_pos = gearbox_weight_.axis().locate_near(st.gearbox_temperature, OutOfRange::linear, sc.gearbox_pos.i);
        f.eps = Gearbox::blend(s.eps_1, s.eps_2, gearbox_weight_.at(sc.gearbox_pos));
        const double eps = f.eps;
        const double p_mesh_req = s.p_gear >= 0 ? s.p_gear / eps : s.p_gear * eps;
        const double p_need = p_mesh_req + s.p_in_inertia;  // power at the machine's shaft
        // The machine's power as asked, then its torque and the battery's limits.
        if (s.kind == Kind::traction) {
            const double asked =
                s.engine_allowed ? control(ParallelNow{k, batt.soc, p_need, st.engine_temperature, batt.v_ct,
                                                       st.engine_on, st.engine_energy, lim},
                                           s)
                                 : p_need;
            double cut;
            f.p_em = applied_machine_power(s, p_need, asked, cut);
            saturated += cut * dt;
        } else {
            f.p_em = p_need < 0 ? std::max(sc.regen * p_need, -s.t_generator * s.w_m) : std::min(p_need, s.t_motor * s.w_m);
        }
        f.p_el = machine_electric(s, f.p_em);
        const double cut = fit_battery(s, lim, f.p_em, f.p_el);
        if (s.kind == Kind::traction) {
            saturated += cut * dt;
            const double p_clutch = p_need - f.p_em;
            if (engine_needed(p_clutch, p_need)) {
                const auto eo = engine_step(s, p_clutch, st.engine_temperature, st.engine_on, st.engine_energy);
                f.on = eo.on;
                if constexpr (Full)
                    if (f.on && !qs) sc.engine_speed_j += st.engine_on ? std::max(0.0, st.engine_energy - s.e_start) : 0.0;
                if constexpr (Full) sc.slip_j += eo.p_slip * dt;
                f.short_w += eo.short_w;
                f.p_ice = eo.p_ice;
                f.torque = eo.torque;
                f.fuel = eo.fuel;
                f.nox = eo.nox;
            }
            f.p_gb_loss = std::abs(p_mesh_req - s.p_gear);
            if constexpr (Full) sc.final_drive_j += std::abs(s.p_gear - s.p_wheel) * dt;
        } else if (p_need > f.p_em) {
            // A braking step whose shaft still asks for power (a gear-change spin-up) beyond
            // the machine: the rest is not supplied.
            f.short_w += p_need - f.p_em;
            f.p_gb_loss = std::abs(p_mesh_req - s.p_gear);
            if constexpr (Full) sc.final_drive_j += std::abs(s.p_gear - s.p_wheel) * dt;
        } else {
            // Braking: the machine absorbs p_em at its shaft; the brakes take the rest at the wheels.
            const double p_mesh = f.p_em - s.p_in_inertia;
            const double p_gear = p_mesh >= 0 ? p_mesh * eps : p_mesh / eps;
            const double p_wd = p_gear >= 0 ? p_gear * eps_fd : p_gear / eps_fd;
            f.p_brake = p_wd - s.p_wheel;
            f.p_gb_loss = std::abs(p_mesh - p_gear);
            if constexpr (Full) sc.final_drive_j += std::abs(p_gear - p_wd) * dt;
        }
    }
    if constexpr (Full)
        if (!f.on && st.engine_on) sc.engine_speed_j += st.engine_energy;
    st.engine_energy = f.on && !qs ? s.e_end : 0.0;
    st.engine_on = f.on;

    // Battery: machine plus auxiliaries, within its limits.
    f.p_batt = battery_power(lim, f.p_el, f.short_w);
    if constexpr (Full) {
        sc.machine_j += std::abs(f.p_el - f.p_em) * dt;
        sc.gearbox_j += f.p_gb_loss * dt;
        sc.brake_j += f.p_brake * dt;
    }
    return f;
}

[[gnu::always_inline]] inline void P2Topology::record(History& h, std::size_t i, const Step& s,
                                                      const Flows& f, const State& st) const {
    detail::record_gearbox_side(h, i, s, f, st);
    h.engine_mode[i] = static_cast<int>(f.on ? (s.slip ? EngineMode::slip : EngineMode::drive) : EngineMode::off);
}

[[gnu::always_inline]] inline void P2Topology::heat(const Step& s, State& st, const Flows& f, const Scratch& sc) const {
    detail::heat_gearbox(s, st, f.p_gb_loss, sc.k_engine_gb, sc.ambient);
}

P2Topology::Scratch P2Topology::scratch() const {
    const auto& d = car_.drivetrain;
    Scratch sc;
    sc.dt = cycle_.dt;
    sc.eps_fd = d.final_drive_efficiency;
    sc.regen = car_.regen_share;
    sc.k_engine_gb = d.gearbox.thermal.engine_conductance_w_per_k;
    sc.ambient = options_.sim.ambient_k;
    sc.qs = options_.quasi_static;
    return sc;
}

void P2Topology::finish(EnergyAudit& a, Totals& t, const Scratch& sc, const State& st) const {
    a.speed_changes += sc.engine_speed_j;
    a.rotational += st.engine_energy;  // the engine started from rest
    a.clutch_slip = sc.slip_j;
    a.gearbox_losses = sc.gearbox_j;
    a.final_drive_losses = sc.final_drive_j;
    a.machine_losses = sc.machine_j;
    a.friction_brakes = sc.brake_j;
    t.final_gearbox_temperature_k = st.gearbox_temperature;
}

template class HybridProblem<P2Topology>;

}  // namespace hev
