#include "hev/powertrains/conventional.hpp"

#include <algorithm>
#include <cmath>

#include "driveline.hpp"
#include "hev/errors.hpp"
#include "hev/units.hpp"

namespace hev {

namespace {

double co2_per_litre(FuelType f) { return f == FuelType::diesel ? 2640.0 : 2340.0; }  // SPEC §7 [g/l]

}  // namespace

ConventionalProblem::ConventionalProblem(ConventionalCar car, Cycle cycle, SimOptions options)
    : car_(std::move(car)), cycle_(std::move(cycle)), options_(options) {
    options_.validate();
    detail::check_cycle(cycle_);
    check_gears(cycle_, car_.gearbox.gears());
    build();
}

std::vector<int> ConventionalProblem::gears() const {
    std::vector<int> g(steps_.size());
    std::transform(steps_.begin(), steps_.end(), g.begin(), [](const Step& s) { return s.gear; });
    return g;
}

void ConventionalProblem::build() {
    const auto& e = car_.engine;
    const auto& gb = car_.gearbox;
    const double dt = cycle_.dt;
    const double eps_fd = car_.final_drive_efficiency;
    const int n = cycle_.steps();
    // Each step is copied from a blank one where it is filled, not in a pass of its own over
    // the whole array first; the capacity is reserved, so that the queued efficiencies' targets
    // stay in place.
    const Step blank{};
    steps_.clear();
    steps_.reserve(static_cast<std::size_t>(n));
    const detail::EngineCurves curves(e);
    detail::GearboxThermalSteps gearbox_thermal(gb, options_.ambient_k, dt);

    const auto& wu = e.warmup;
    friction_factor_ = detail::cold_friction_table(e, std::min(150.0, options_.ambient_k));
    gearbox_weight_ = detail::gearbox_weight_table(gb);
    engine_thermal_ = ThermalStep::exact(wu.heat_loss_w_per_k, wu.thermal_capacity_j_per_k, options_.ambient_k, dt);

    auto w_in_at = [&](int g, double v) { return detail::input_speed(car_, g, v); };
    auto schedule = [&](double v, double p_wheel, double v_top) { return detail::schedule_gear(car_, v, p_wheel, v_top); };

    // The gearbox efficiencies: the map is over input torque, which itself depends on the
    // efficiency, so a fixed point at each reference temperature (detail::gear_efficiency); in
    // overrun with fuel cut-off the input torque can be the engine's drag. Queued as the steps
    // come and solved side by side.
    detail::GearEfficiencies gear_efficiencies;

    fixed_audit_ = {};
    required_energy_ = auxiliary_energy_ = 0;
    double rot_prev_end = 0, rot_start = 0;
    for (int k = 0; k < n; ++k) {
        Step& s = steps_.emplace_back(blank);
        const double v0 = cycle_.speed[static_cast<std::size_t>(k)];
        const double v1 = cycle_.speed[static_cast<std::size_t>(k) + 1];
        s.v = cycle_.step_speed(k);
        s.gearbox_thermal = gearbox_thermal.at(s.v);
        const RoadLoad f = car_.body.road_load(s.v, cycle_.step_acceleration(k), cycle_.step_grade(k));
        s.p_wheel = f.total() * s.v;
        fixed_audit_.rolling += f.rolling * s.v * dt;
        fixed_audit_.aero += f.aero * s.v * dt;
        fixed_audit_.potential += f.grade * s.v * dt;
        required_energy_ += std::max(s.p_wheel, 0.0) * dt;

        // Mode, gear and the shaft speeds at both ends of the step.
        double we0 = 0, we1 = 0, wi0 = 0, wi1 = 0;
        const bool standstill = v0 == 0.0 && v1 == 0.0;
        int g = -1;
        if (standstill) {
            s.mode = car_.stop_start ? EngineMode::off : EngineMode::idle;
        } else {
            const int prescribed = cycle_.gear.empty() ? 0 : cycle_.gear[static_cast<std::size_t>(k)];
            g = prescribed > 0 ? std::min(prescribed, gb.gears()) - 1 : schedule(s.v, s.p_wheel, std::max(v0, v1));
            wi0 = w_in_at(g, v0);
            wi1 = w_in_at(g, v1);
            if (std::max(wi0, wi1) > e.max_speed()) {
                // Faster than the engine can turn even in this gear: the car cannot follow;
                // the clutch opens and the traction demand counts as not supplied.
                s.mode = EngineMode::idle;
            } else if (s.p_wheel < 0) {
                // A gearless box passes no braking power back: the engine idles (docs/file-formats.md).
                s.mode = std::min(wi0, wi1) >= e.idle_speed && !gb.gearless() ? EngineMode::drive : EngineMode::idle;
            } else {
                s.mode = std::min(wi0, wi1) >= car_.clutch_engage_speed ? EngineMode::drive : EngineMode::slip;
            }
        }
        switch (s.mode) {
            case EngineMode::off: wi0 = wi1 = 0; break;
            case EngineMode::idle: we0 = we1 = wi0 = wi1 = e.idle_speed; g = -1; break;
            case EngineMode::drive: we0 = wi0, we1 = wi1; break;
            case EngineMode::slip:
                we0 = std::max(wi0, car_.clutch_engage_speed);
                we1 = std::max(wi1, car_.clutch_engage_speed);
                break;
        }
        s.gear = g + 1;
        const double rot0 = 0.5 * (e.inertia * we0 * we0 + gb.input_inertia * wi0 * wi0);
        const double rot1 = 0.5 * (e.inertia * we1 * we1 + gb.input_inertia * wi1 * wi1);
        if (k == 0) {
            rot_start = rot0;
        } else {
            const double jump = rot0 - rot_prev_end;
            if (jump > 0) s.p_engine_fixed += jump / dt;  // the engine spins itself up
            else fixed_audit_.speed_changes -= jump;      // dropped into the clutch or engine friction
        }
        rot_prev_end = rot1;
        if (s.mode == EngineMode::off) continue;

        s.p_engine_fixed += car_.auxiliary_power + 0.5 * e.inertia * (we1 * we1 - we0 * we0) / dt;
        auxiliary_energy_ += car_.auxiliary_power * dt;
        s.w_e = std::clamp(0.5 * (we0 + we1), e.min_speed(), e.max_speed());
        s.inv_w_e = 1.0 / s.w_e;
        curves.at(s.w_e, s.speed_pos, s.t_max, s.t_mot, s.t_fr_extra);
        s.cutoff = s.mode == EngineMode::drive && s.w_e >= car_.fuel_cutoff_min_speed;
        if (s.mode == EngineMode::idle) continue;

        const double w_in = 0.5 * (wi0 + wi1);
        s.slip = s.w_e / w_in;
        s.p_in_inertia = 0.5 * gb.input_inertia * (wi1 * wi1 - wi0 * wi0) / dt;
        s.p_gear = s.p_wheel >= 0 ? s.p_wheel / eps_fd : s.p_wheel * eps_fd;
        const auto gi = static_cast<std::size_t>(g);
        const Table2D &map_1 = gb.efficiency_1[gi], &map_2 = gb.efficiency_2[gi];
        if (s.cutoff)
            gear_efficiencies.add(map_1, map_2, w_in, s.p_gear, s.p_in_inertia, {s.slip, s.p_engine_fixed, s.w_e, s.t_mot},
                                  &s.eps_1, &s.eps_2);
        else
            gear_efficiencies.add(map_1, map_2, w_in, s.p_gear, s.p_in_inertia, &s.eps_1, &s.eps_2);
    }
    gear_efficiencies.flush();
    const double m_eq = car_.body.equivalent_mass();
    const double vb = cycle_.speed.back(), va = cycle_.speed.front();
    fixed_audit_.kinetic = 0.5 * m_eq * (vb * vb - va * va);
    fixed_audit_.rotational = rot_prev_end - rot_start;
    fixed_audit_.auxiliaries = auxiliary_energy_;
}

Result ConventionalProblem::evaluate() const { return run<false>(nullptr); }

Result ConventionalProblem::simulate(History& history) const {
    history.resize(steps_.size());
    return run<true>(&history);
}

template <bool Record>
Result ConventionalProblem::run(History* h) const {
    const auto& e = car_.engine;
    const auto& gb = car_.gearbox;
    const double dt = cycle_.dt;
    const double eps_fd = car_.final_drive_efficiency;
    const double lhv = e.lhv_j_per_kg;
    const double amb = options_.ambient_k;
    const double x_heat = e.warmup.heat_fraction;
    const double k_engine_gb = gb.thermal.engine_conductance_w_per_k;
    const double th_warm = e.warmup.warm_temperature_k;
    const Axis& torque_axis = e.fuel.y();

    double th_e = options_.hot_start ? th_warm : amb;
    double th_gb = options_.hot_start ? gb.theta_2 : amb;
    double fuel_kg = 0, nox_kg = 0, fuel_j = 0, work_j = 0, not_supplied = 0;
    double traction_short_j = 0;  // Totals::not_supplied_j: each step's shortfall up to its demand
    double gb_loss_j = 0, fd_loss_j = 0, slip_j = 0, brake_j = 0;

    // ΔCN for the history only (evaluations never read it): the BAS's definition, CN at the brake
    // torque where the engine fires, minus the map's reference level (engine.hpp).
    const bool record_noise = Record && e.has_combustion_noise();
    const double cn_ref = record_noise ? e.combustion_noise_reference_db() : 0.0;

    const int n = steps();
    for (int k = 0; k < n; ++k) {
        const Step& s = steps_[static_cast<std::size_t>(k)];
        double fuel = 0, nox = 0, torque = 0, p_e = 0, p_brake = 0, eps = 1, p_gb_loss = 0;
        double short_w = 0;  // this step's power not supplied [W]
        if (s.mode == EngineMode::off || s.mode == EngineMode::idle) {
            p_brake = std::max(-s.p_wheel, 0.0);
            short_w = std::max(s.p_wheel, 0.0);
        }
        if (s.mode != EngineMode::off) {
            // Once warm the thermostat holds θ_warm and the cold-friction term vanishes.
            const double fr = th_e < th_warm ? s.t_fr_extra * friction_factor_.at(friction_factor_.axis().locate(th_e, OutOfRange::clamp)) : 0.0;
            double p_mesh = 0, t_req;
            if (s.mode == EngineMode::idle) {
                t_req = s.p_engine_fixed * s.inv_w_e;
            } else {
                eps = Gearbox::blend(s.eps_1, s.eps_2, gearbox_weight_.at(gearbox_weight_.axis().locate(th_gb, OutOfRange::linear)));
                p_mesh = s.p_gear >= 0 ? s.p_gear / eps : s.p_gear * eps;
                t_req = ((p_mesh + s.p_in_inertia) * s.slip + s.p_engine_fixed) * s.inv_w_e;
            }
            const double t_mot = s.t_mot - fr;
            torque = t_req;
            if (torque > s.t_max) {
                short_w += (torque - s.t_max) * s.w_e;
                torque = s.t_max;
            } else {
                torque = std::max(torque, s.cutoff ? t_mot : 0.0);
            }
            if (torque > t_mot) {
                const AxisPos tp = torque_axis.locate(torque + fr, OutOfRange::clamp);
                const auto fn = e.fuel_nox.at(s.speed_pos, tp);
                fuel = std::max(0.0, fn[0]);
                nox = std::max(0.0, fn[1]);
            }
            p_e = torque * s.w_e;
            if (s.mode != EngineMode::idle) {
                double p_gear = s.p_gear, p_clutch = p_mesh + s.p_in_inertia, p_wd = s.p_wheel;
                if (torque > t_req) {  // the engine drags less than the braking needs: brakes take the rest
                    p_clutch = (p_e - s.p_engine_fixed) / s.slip;
                    p_mesh = p_clutch - s.p_in_inertia;
                    p_gear = p_mesh >= 0 ? p_mesh * eps : p_mesh / eps;
                    p_wd = p_gear >= 0 ? p_gear * eps_fd : p_gear / eps_fd;
                    p_brake = p_wd - s.p_wheel;
                }
                p_gb_loss = std::abs(p_mesh - p_gear);
                gb_loss_j += p_gb_loss * dt;
                fd_loss_j += std::abs(p_gear - p_wd) * dt;
                slip_j += p_clutch * (s.slip - 1.0) * dt;
            }
        }
        not_supplied += short_w * dt;
        traction_short_j += std::min(short_w, std::max(s.p_wheel, 0.0)) * dt;
        brake_j += p_brake * dt;
        fuel_kg += fuel * dt;
        nox_kg += nox * dt;
        fuel_j += fuel * lhv * dt;
        work_j += p_e * dt;

        if constexpr (Record) {
            const auto i = static_cast<std::size_t>(k);
            h->time_s[i] = k * dt;
            h->speed_m_s[i] = s.v;
            h->wheel_power_w[i] = s.p_wheel;
            h->brake_power_w[i] = p_brake;
            h->engine_speed_rad_s[i] = s.w_e;
            h->engine_torque_nm[i] = torque;
            h->fuel_rate_kg_s[i] = fuel;
            h->nox_rate_kg_s[i] = nox;
            h->engine_temperature_k[i] = th_e;
            h->gearbox_temperature_k[i] = th_gb;
            h->gearbox_efficiency[i] = eps;
            h->gear[i] = s.gear;
            h->engine_mode[i] = static_cast<int>(s.mode);
            if (record_noise && fuel > 0)
                h->combustion_noise_delta_db[i] =
                    e.combustion_noise.at(s.speed_pos, e.combustion_noise.y().locate(torque, OutOfRange::clamp)) - cn_ref;
        }

        // Thermal states: exact one-step updates with the step's constant heat inputs; the
        // thermostat holds θ_warm once reached.
        const double th_e_next = std::min(engine_thermal_.next(th_e, x_heat * (fuel * lhv - p_e)), std::max(th_e, th_warm));
        th_gb = s.gearbox_thermal.next(th_gb, p_gb_loss + k_engine_gb * (th_e - amb));
        th_e = th_e_next;
    }

    Result r;
    r.audit = fixed_audit_;
    r.audit.fuel_chemical = fuel_j;
    r.audit.not_supplied = not_supplied;
    r.audit.engine_losses = fuel_j - work_j;
    r.audit.gearbox_losses = gb_loss_j;
    r.audit.final_drive_losses = fd_loss_j;
    r.audit.clutch_slip = slip_j;
    r.audit.friction_brakes = brake_j;
    auto& t = r.totals;
    t.fuel_kg = fuel_kg;
    t.nox_kg = nox_kg;
    t.distance_m = cycle_.distance();
    t.duration_s = cycle_.duration();
    t.required_energy_j = required_energy_;
    t.not_supplied_j = traction_short_j;
    t.final_engine_temperature_k = th_e;
    t.final_gearbox_temperature_k = th_gb;
    finish_totals(t, e.density_kg_per_m3, co2_per_litre(e.fuel_type));
    return r;
}

template Result ConventionalProblem::run<false>(History*) const;
template Result ConventionalProblem::run<true>(History*) const;

}  // namespace hev
