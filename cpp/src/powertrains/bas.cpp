#include "hev/powertrains/bas.hpp"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <numbers>

#include "driveline.hpp"
#include "gearbox_side.hpp"
#include "hev/errors.hpp"
#include "hybrid_problem.ipp"

namespace hev {

namespace {

/// 10^(0.1·ΔCN): the noise's power relative to the reference level (Eq. 4.10's form).
inline double noise_dose(double dcn_db) { return std::exp(dcn_db * (0.1 * std::numbers::ln10)); }

/// Mesh power at the wheels' side from power p_mesh at the gearbox input, and on to the wheels.
struct WheelSide {
    double p_gear, p_wd;
};
inline WheelSide to_wheels(double p_mesh, double eps, double eps_fd) {
    const double p_gear = p_mesh >= 0 ? p_mesh * eps : p_mesh / eps;
    return {p_gear, p_gear >= 0 ? p_gear * eps_fd : p_gear / eps_fd};
}

}  // namespace

struct BasTopology::RuleControl {
    BasRule rule;
    double aim;           ///< SOC reference at standstill: the target plus the cycle's offset
    double kinetic_soc;   ///< SOC that braking from 1 m/s of speed (per v²) brings back (Eq. 3.28)
    double inv_eps_belt;  ///< 1/ε_belt
    double operator()(const BasNow& now, const Step& s) const {
        const double reference = aim - kinetic_soc * s.v * s.v;
        // positive: the machine assists; negative: the engine charges
        const double shift = std::clamp(rule.soc_gain_w * (now.soc - reference), -rule.max_shift_w, rule.max_shift_w);
        // What the crank must give beyond 95 % of the engine's full load, the machine gives.
        const double p_total = now.p_need * s.slip_ratio + s.p_crank_inertia + s.p_start;
        const double beyond = (p_total - 0.95 * s.t_max * s.w_e) * inv_eps_belt;
        return std::max({shift, beyond, s.lo});
    }
};

struct BasTopology::BestTable : detail::BestPointsTable {};

struct BasTopology::EngineOut {
    double p_ice = 0, torque = 0, fuel = 0, nox = 0;
    double short_w = 0;  ///< power the engine could not give [W]
    double cut = 0;      ///< machine power cut where it would drag the engine below its lowest torque [W]
};

BasTopology::BasTopology(BasCar car, Cycle cycle, HybridOptions options, Extra)
    : GearboxSideCore(std::move(car), std::move(cycle), options), inv_belt_efficiency_(1.0 / car_.belt_efficiency),
      best_(std::make_shared<BestTable>()) {
    const auto& e = car_.drivetrain.engine;
    if (options_.objective.noise_weight > 0 && !e.has_combustion_noise())
        throw InputError("options", "objective.noise_weight",
                         "needs an engine with a combustion_noise_db map (" + e.name + " has none)");
    if (e.has_combustion_noise()) cn_ref_ = e.combustion_noise_reference_db();
    const Axis& theta = friction_factor_.axis();
    std::vector<double> fuel(static_cast<std::size_t>(theta.size())), nox(fuel.size());
    const double w_idle = std::clamp(e.idle_speed, e.min_speed(), e.max_speed());
    for (int i = 0; i < theta.size(); ++i) {
        const double fr = e.warmup.cold_friction_torque(w_idle) * friction_factor_.at(theta.locate(theta[i], OutOfRange::clamp));
        fuel[static_cast<std::size_t>(i)] = std::max(0.0, e.fuel(w_idle, fr));
        nox[static_cast<std::size_t>(i)] = std::max(0.0, e.nox(w_idle, fr));
    }
    idle_fuel_ = Table1D(theta, std::move(fuel), "idle fuel");
    idle_nox_ = Table1D(theta, std::move(nox), "idle NOx");
    if (static_cast<int>(car_.release_braking_torque.size()) != car_.drivetrain.gearbox.gears())
        throw InputError(name_of(car_), "regenerative_braking.release_limit.torque_nm", "needs one row per gear of the gearbox");
    build();
}

const BasTopology::BestPoints& BasTopology::best_points(int k) const {
    return best_->at(car_.drivetrain.engine, steps_, k, [](const Step& s) { return s.mode != EngineMode::off; });
}

void BasTopology::build() {
    const auto& d = car_.drivetrain;
    const auto& e = d.engine;
    const auto& gb = d.gearbox;
    const auto& m = car_.machine;
    const double dt = cycle_.dt;
    const double radius = d.wheel.dynamic_radius;
    const double eps_fd = d.final_drive_efficiency;
    const double r_belt = car_.belt_ratio;
    const double i_crank = e.inertia + r_belt * r_belt * m.inertia;  // the rotor lumped into the crank
    const double full_pedal_force = car_.max_braking_deceleration * d.body.equivalent_mass();
    const int n = cycle_.steps();
    steps_.assign(static_cast<std::size_t>(n), Step{});
    gearbox_weight_ = detail::gearbox_weight_table(gb);
    const auto road = road_demand();
    const detail::EngineCurves curves(e);
    detail::GearboxThermalSteps gearbox_thermal(gb, options_.sim.ambient_k, dt);
    detail::GearEfficiencies gear_efficiencies;  // solved side by side once every step is queued

    double in_prev_end = 0, in_start = 0, crank_prev_end = 0, crank_start = 0;
    for (int k = 0; k < n; ++k) {
        Step& s = steps_[static_cast<std::size_t>(k)];
        const auto ku = static_cast<std::size_t>(k);
        const double v0 = cycle_.speed[ku], v1 = cycle_.speed[ku + 1];
        s.v = road[ku].v;
        s.p_wheel = road[ku].p_wheel;
        s.gearbox_thermal = gearbox_thermal.at(s.v);

        // Mode, gear and the shafts' speeds at the step's ends: the input shaft turns with the
        // wheels in gear; the crank with it once the clutch closes, at the engage speed while a
        // launch clutch slips, at idle with the clutch open, not at all at standstill.
        double wi0 = 0, wi1 = 0, we0 = 0, we1 = 0;
        int g = -1;
        if (!road[ku].standstill) {
            s.kind = s.p_wheel >= 0 ? Kind::traction : Kind::braking;
            g = detail::schedule_gear(d, s.v, s.p_wheel, std::max(v0, v1));
            wi0 = v0 / radius * d.overall_ratio(g);
            wi1 = v1 / radius * d.overall_ratio(g);
            if (std::max(wi0, wi1) > e.max_speed()) s.mode = EngineMode::idle;  // the car cannot follow
            else if (s.kind == Kind::braking) s.mode = std::min(wi0, wi1) >= e.idle_speed ? EngineMode::drive : EngineMode::idle;
            else s.mode = std::min(wi0, wi1) >= d.clutch_engage_speed ? EngineMode::drive : EngineMode::slip;
        }
        s.gear = g + 1;
        switch (s.mode) {
            case EngineMode::off: break;
            case EngineMode::idle: we0 = we1 = e.idle_speed; break;
            case EngineMode::drive: we0 = wi0, we1 = wi1; break;
            case EngineMode::slip:
                we0 = std::max(wi0, d.clutch_engage_speed);
                we1 = std::max(wi1, d.clutch_engage_speed);
                break;
        }
        // ½·I·ω² of both shafts at the step's ends: a rise between steps is drawn in this step
        // (from the engine, or at a restart from rest from the machine), a drop is dissipated.
        const double in0 = 0.5 * gb.input_inertia * wi0 * wi0, in1 = 0.5 * gb.input_inertia * wi1 * wi1;
        const double c0 = 0.5 * i_crank * we0 * we0, c1 = 0.5 * i_crank * we1 * we1;
        s.p_in_inertia = (in1 - in0) / dt;
        s.p_crank_inertia = (c1 - c0) / dt;
        if (k == 0) {
            in_start = in0;
            crank_start = c0;
        } else {
            const double jump_in = in0 - in_prev_end;
            if (jump_in > 0) s.p_in_inertia += jump_in / dt;
            else fixed_audit_.speed_changes -= jump_in;
            const double jump = c0 - crank_prev_end;
            if (jump > 0 && crank_prev_end == 0.0) s.p_start = jump / dt;  // a restart: the machine spins the crank up
            else if (jump > 0) s.p_crank_inertia += jump / dt;
            else fixed_audit_.speed_changes -= jump;
        }
        in_prev_end = in1;
        crank_prev_end = c1;
        s.e_end = c1;
        s.p_crank_fixed = s.p_crank_inertia + s.p_start;
        if (s.mode == EngineMode::off) continue;

        s.w_e = std::clamp(0.5 * (we0 + we1), e.min_speed(), e.max_speed());
        s.inv_w_e = 1.0 / s.w_e;
        curves.at(s.w_e, s.engine_speed_pos, s.t_max, s.t_mot, s.t_fr_extra);
        s.cutoff = s.mode == EngineMode::drive && s.w_e >= d.fuel_cutoff_min_speed;
        s.t_low = s.cutoff ? s.t_mot : 0.0;

        s.w_m = std::min(r_belt * s.w_e, m.max_speed());
        s.inv_w_m = 1.0 / s.w_m;
        const detail::MachineAt at = detail::machine_at(m, s.w_m);
        s.machine_speed_pos = at.speed_pos;
        s.t_motor = at.t_motor;
        s.t_generator = at.t_generator;

        const double w_in = 0.5 * (wi0 + wi1);
        s.slip_ratio = s.mode == EngineMode::slip ? s.w_e / w_in : 1.0;
        s.p_gear = s.p_wheel >= 0 ? s.p_wheel / eps_fd : s.p_wheel * eps_fd;
        const auto gi = static_cast<std::size_t>(g);
        gear_efficiencies.add(gb.efficiency_1[gi], gb.efficiency_2[gi], w_in, s.p_gear, s.p_in_inertia, &s.eps_1, &s.eps_2);

        if (s.kind == Kind::braking && s.mode == EngineMode::drive) {
            // Regeneration with the clutch engaged (Fig. 4.37): the driveability limit of this
            // gear on release, and the machine's share at the pedal that the braking asks for.
            s.p_release = std::max(0.0, car_.release_braking_torque[gi](s.w_e)) * s.w_e;
            const double pedal = std::clamp(-s.p_wheel / (full_pedal_force * std::max(s.v, 1e-3)), 0.0, 1.0);
            s.share = std::clamp(car_.brake_share(pedal, s.v), 0.0, 1.0);
        }
    }
    fixed_audit_.rotational = in_prev_end - in_start + crank_prev_end - crank_start;
    gear_efficiencies.flush();

    for (Step& s : steps_) {
        if (s.mode == EngineMode::off) continue;  // at standstill: no bounds
        const double motor = s.t_motor * s.w_m, generator = s.t_generator * s.w_m;
        if (s.kind == Kind::traction && s.mode != EngineMode::idle) {
            // Bounds (hot gearbox, which asks least): generate at most the machine's limit; motor
            // at most its limit and never so much that the engine drops below its lowest torque;
            // at a restart at least the spin-up through the belt.
            const double p_total_hot = (s.p_gear / s.eps_2 + s.p_in_inertia) * s.slip_ratio + s.p_crank_inertia + s.p_start;
            s.lo = -generator;
            s.hi = std::min(motor, machine_power_for_belt(p_total_hot - s.t_low * s.w_e));
            if (s.p_start > 0) s.lo = std::min(std::max(s.lo, machine_power_for_belt(s.p_start)), motor);
            s.hi = std::max(s.hi, s.lo);
            s.active = true;
        } else if (s.p_start > 0) {
            s.lo = s.hi = std::min(machine_power_for_belt(s.p_start), motor);  // a restart with the clutch open
        }
    }
}

BasTopology::State BasTopology::initial_state() const {
    return detail::initial_gearbox_side_state(car_.drivetrain, options_, soc_start_);
}

auto BasTopology::make_rule(const BasRule& rule) const -> RuleControl {
    const double kinetic_soc = rule.regen_credit * 0.5 * car_.drivetrain.body.equivalent_mass() / car_.battery.nominal_energy_j();
    if (!std::isnan(rule.soc_offset)) return RuleControl{rule, soc_target_ + rule.soc_offset, kinetic_soc, 1.0 / car_.belt_efficiency};
    // The offset that ends the cycle at the target: secant steps from no offset (the final SOC
    // rises about one for one with it), at most four runs.
    const auto& problem = static_cast<const HybridProblem<BasTopology>&>(*this);
    auto miss = [&](double offset) {
        BasRule r = rule;
        r.soc_offset = offset;
        return problem.evaluate_rule(r).final_soc - soc_target_;
    };
    double x0 = 0, f0 = miss(x0);
    double x1 = -f0, f1 = std::abs(f0) < 1e-4 ? f0 : miss(x1);
    double best = std::abs(f0) <= std::abs(f1) ? x0 : x1, best_miss = std::min(std::abs(f0), std::abs(f1));
    for (int it = 0; it < 2 && best_miss > 1e-4 && f1 != f0; ++it) {
        const double x2 = std::clamp(x1 - f1 * (x1 - x0) / (f1 - f0), -0.2, 0.2);
        x0 = x1, f0 = f1;
        x1 = x2, f1 = miss(x2);
        if (std::abs(f1) < best_miss) best = x1, best_miss = std::abs(f1);
    }
    return RuleControl{rule, soc_target_ + best, kinetic_soc, 1.0 / car_.belt_efficiency};
}

/// ΔT_fr at the engine's temperature (zero once warm).
[[gnu::always_inline]] inline double BasTopology::cold_friction(const Step& s, double th_e) const {
    return th_e < car_.drivetrain.engine.warmup.warm_temperature_k
               ? s.t_fr_extra * friction_factor_.at(friction_factor_.axis().locate(th_e, OutOfRange::clamp))
               : 0.0;
}

/// The engine with the machine at a traction step: the crank needs `p_total`, the machine gives
/// belt_power(p_em), the engine the rest within full load and above its lowest torque (where the
/// machine would drag it lower, the machine gives only what the engine can take).
[[gnu::always_inline]] inline BasTopology::EngineOut BasTopology::traction(const Step& s, double p_total, double fr,
                                                                           double& p_em, double& p_el) const {
    const auto& e = car_.drivetrain.engine;
    EngineOut o;
    double torque = (p_total - belt_power(p_em)) * s.inv_w_e;
    const double floor = s.t_low - (s.cutoff ? fr : 0.0);
    if (torque > s.t_max) {
        o.short_w = (torque - s.t_max) * s.w_e;
        torque = s.t_max;
    } else if (torque < floor) [[unlikely]] {
        torque = floor;
        const double p_new = machine_power_for_belt(p_total - floor * s.w_e);
        o.cut = std::abs(p_em - p_new);
        p_em = p_new;
        p_el = machine_electric(s, p_em);
    }
    if (torque > s.t_mot - fr) {
        const auto fn = e.fuel_nox.at(s.engine_speed_pos, e.fuel.y().locate(torque + fr, OutOfRange::clamp));
        o.fuel = std::max(0.0, fn[0]);
        o.nox = std::max(0.0, fn[1]);
    }
    o.torque = torque;
    o.p_ice = torque * s.w_e;
    return o;
}

BasCandidate BasTopology::candidate(const BasNow& now, double p_em) const {
    if (now.k < 0 || now.k >= steps()) throw InputError("candidate", "k", "must be a step of the cycle");
    const Step& s = steps_[static_cast<std::size_t>(now.k)];
    if (!s.active) throw InputError("candidate", "k", "must be a traction step with the clutch closed or slipping");
    BasCandidate c;
    c.engine_on = true;
    c.p_em = std::clamp(p_em, s.lo, s.hi);
    c.p_el = machine_electric(s, c.p_em);
    fit_battery(s, now.battery, c.p_em, c.p_el);
    const double fr = cold_friction(s, now.engine_temperature);
    const auto eo = traction(s, now.p_need * s.slip_ratio + s.p_crank_fixed, fr, c.p_em, c.p_el);
    c.p_ice = eo.p_ice;
    c.fuel = eo.fuel;
    c.nox = eo.nox;
    c.not_supplied = eo.short_w;
    const auto& e = car_.drivetrain.engine;
    if (c.fuel > 0 && e.has_combustion_noise()) {
        c.cn_db = e.combustion_noise.at(s.engine_speed_pos, e.combustion_noise.y().locate(eo.torque, OutOfRange::clamp));
        c.dcn_db = c.cn_db - cn_ref_;
    }
    c.p_batt = battery_power(now.battery, c.p_el, c.not_supplied);
    c.p_chem = detail::candidate_chemical_power(now.battery, now.v_ct, c.p_batt, c.not_supplied);
    return c;
}

template <bool Full, class Control>
[[gnu::always_inline]] inline BasTopology::Flows BasTopology::step(int k, const Step& s, State& st, const Battery::State& batt,
                                                                   const PackKernel::Point& lim, Control& control,
                                                                   Scratch& sc, double& saturated) const {
    const double dt = sc.dt, eps_fd = sc.eps_fd;
    Flows f;
    if (s.mode != EngineMode::off) {
        f.on = true;
        sc.gearbox_pos = gearbox_weight_.axis().locate_near(st.gearbox_temperature, OutOfRange::linear, sc.gearbox_pos.i);
        f.eps = Gearbox::blend(s.eps_1, s.eps_2, gearbox_weight_.at(sc.gearbox_pos));
        const double eps = f.eps;
        const double p_mesh_req = s.p_gear >= 0 ? s.p_gear / eps : s.p_gear * eps;
        const double p_need = p_mesh_req + s.p_in_inertia;  // power at the gearbox input
        double p_clutch = p_need;  // what the clutch passes to the gearbox input
        if (s.active) {
            const double asked = control(BasNow{k, batt.soc, p_need, st.engine_temperature, batt.v_ct, st.engine_on,
                                                st.engine_energy, lim},
                                         s);
            f.p_em = std::clamp(asked, s.lo, s.hi);
            saturated += std::abs(asked - f.p_em) * dt;
            f.p_el = machine_electric(s, f.p_em);
            saturated += fit_battery(s, lim, f.p_em, f.p_el) * dt;
            // Cold friction only now, where the engine needs it (fewer values live across the machine's part).
            const double fr = cold_friction(s, st.engine_temperature);
            const auto eo = traction(s, p_need * s.slip_ratio + s.p_crank_fixed, fr, f.p_em, f.p_el);
            saturated += eo.cut * dt;
            f.short_w += eo.short_w;
            f.p_ice = eo.p_ice;
            f.torque = eo.torque;
            f.fuel = eo.fuel;
            f.nox = eo.nox;
            if constexpr (Full) sc.slip_j += p_need * (s.slip_ratio - 1.0) * dt;
        } else if (s.mode == EngineMode::drive) {
            // Braking, clutch engaged: the engine drags (fuel cut-off above its speed, else at zero
            // torque); what the braking asks beyond, the machine takes up to the driveability limit
            // on release, or its share once the driver brakes, within its and the battery's limits.
            const double fr = cold_friction(s, st.engine_temperature);
            const double p_total = p_need + s.p_crank_inertia;
            const double t_floor = s.cutoff ? s.t_mot - fr : 0.0;
            const double p_drag = t_floor * s.w_e;
            if (p_total >= p_drag) {
                f.torque = std::min(p_total * s.inv_w_e, s.t_max);
                f.short_w += std::max(0.0, p_total - f.torque * s.w_e);
            } else {
                const double braking = p_drag - p_total;
                const double crank = std::min({braking, std::max(s.p_release, s.share * braking),
                                               machine_power_for_belt(s.t_generator * s.w_m)});
                f.p_em = machine_power_for_belt(-crank);
                f.p_el = machine_electric(s, f.p_em);
                fit_battery(s, lim, f.p_em, f.p_el);
                f.torque = t_floor;
                p_clutch = p_drag + belt_power(f.p_em) - s.p_crank_inertia;
            }
            if (f.torque > s.t_mot - fr) {
                const auto& e = car_.drivetrain.engine;
                const auto fn = e.fuel_nox.at(s.engine_speed_pos, e.fuel.y().locate(f.torque + fr, OutOfRange::clamp));
                f.fuel = std::max(0.0, fn[0]);
                f.nox = std::max(0.0, fn[1]);
            }
            f.p_ice = f.torque * s.w_e;
        } else {
            // Clutch open: the engine idles (the machine gives a restart's spin-up), the gearbox
            // input turns with the wheels, the brakes take the braking.
            if (s.p_start > 0) {
                f.p_em = s.lo;
                f.p_el = machine_electric(s, f.p_em);
                fit_battery(s, lim, f.p_em, f.p_el);
            }
            f.torque = std::max(0.0, (s.p_crank_fixed - belt_power(f.p_em)) * s.inv_w_e);
            f.short_w += std::max(0.0, s.p_crank_fixed - belt_power(f.p_em) - f.torque * s.w_e);
            if (f.torque > 0) [[unlikely]] {  // a restart the battery could not give
                const auto& e = car_.drivetrain.engine;
                const double fr = cold_friction(s, st.engine_temperature);
                const auto fn = e.fuel_nox.at(s.engine_speed_pos, e.fuel.y().locate(f.torque + fr, OutOfRange::clamp));
                f.fuel = std::max(0.0, fn[0]);
                f.nox = std::max(0.0, fn[1]);
            } else {
                const AxisPos at = friction_factor_.axis().locate(st.engine_temperature, OutOfRange::clamp);
                f.fuel = idle_fuel_.at(at);
                f.nox = idle_nox_.at(at);
            }
            f.p_ice = f.torque * s.w_e;
            if (p_need > 0) f.short_w += p_need;  // the car cannot follow: nothing drives the wheels
            else p_clutch = 0.0;
        }
        // The driveline from what the clutch passes: the brakes take what the wheels ask beyond it.
        if (p_clutch == p_need) {
            f.p_gb_loss = std::abs(p_mesh_req - s.p_gear);
            if constexpr (Full) sc.final_drive_j += std::abs(s.p_gear - s.p_wheel) * dt;
        } else {
            const double p_mesh = p_clutch - s.p_in_inertia;
            const auto w = to_wheels(p_mesh, eps, eps_fd);
            f.p_brake = w.p_wd - s.p_wheel;
            f.p_gb_loss = std::abs(p_mesh - w.p_gear);
            if constexpr (Full) sc.final_drive_j += std::abs(w.p_gear - w.p_wd) * dt;
        }
        if (Full || sc.noise) {
            const auto& e = car_.drivetrain.engine;
            if (f.fuel > 0 && e.has_combustion_noise()) {
                f.cn_db = e.combustion_noise.at(s.engine_speed_pos, e.combustion_noise.y().locate(f.torque, OutOfRange::clamp));
                f.dcn_db = f.cn_db - sc.cn_ref;
                f.noise_dose = noise_dose(f.dcn_db);
            }
        }
        if constexpr (Full) {
            sc.machine_j += std::abs(f.p_el - f.p_em) * dt;
            sc.belt_j += std::abs(f.p_em - belt_power(f.p_em)) * dt;
            sc.gearbox_j += f.p_gb_loss * dt;
            sc.brake_j += f.p_brake * dt;
        }
    }
    st.engine_energy = s.e_end;
    st.engine_on = f.on;
    f.p_batt = battery_power(lim, f.p_el, f.short_w);
    return f;
}

[[gnu::always_inline]] inline void BasTopology::record(History& h, std::size_t i, const Step& s,
                                                       const Flows& f, const State& st) const {
    detail::record_gearbox_side(h, i, s, f, st);
    h.engine_mode[i] = static_cast<int>(s.mode);
    h.combustion_noise_delta_db[i] = f.dcn_db;
}

[[gnu::always_inline]] inline void BasTopology::heat(const Step& s, State& st, const Flows& f, const Scratch& sc) const {
    detail::heat_gearbox(s, st, f.p_gb_loss, sc.k_engine_gb, sc.ambient);
}

BasTopology::Scratch BasTopology::scratch() const {
    const auto& d = car_.drivetrain;
    Scratch sc;
    sc.dt = cycle_.dt;
    sc.eps_fd = d.final_drive_efficiency;
    sc.k_engine_gb = d.gearbox.thermal.engine_conductance_w_per_k;
    sc.ambient = options_.sim.ambient_k;
    sc.cn_ref = cn_ref_;
    sc.noise = options_.objective.noise_weight > 0;
    return sc;
}

void BasTopology::finish(EnergyAudit& a, Totals& t, const Scratch& sc, const State& st) const {
    a.clutch_slip = sc.slip_j;
    a.gearbox_losses = sc.gearbox_j;
    a.final_drive_losses = sc.final_drive_j;
    a.machine_losses = sc.machine_j + sc.belt_j;  // the belt's loss is the machine's drive's
    a.friction_brakes = sc.brake_j;
    t.final_gearbox_temperature_k = st.gearbox_temperature;
}

template class HybridProblem<BasTopology>;

}  // namespace hev
