#include "hev/powertrains/parallel.hpp"

#include <algorithm>
#include <cmath>

#include "driveline.hpp"
#include "hev/errors.hpp"

namespace hev {

namespace {

double co2_per_litre(FuelType f) { return f == FuelType::diesel ? 2640.0 : 2340.0; }  // SPEC §7 [g/l]

/// Reads the control of a step from a control vector through the genome map.
struct VectorControl {
    const double* genes;
    const GenomeMap* genome;
    double operator()(const ParallelNow& now) const { return genes[genome->gene(now.k)]; }
};

/// The engine's best hot points at speed w (SPEC §6.2–6.3): the highest fuel efficiency and the
/// highest power per NOx rate, searched on the fuel map's torque nodes refined 4× up to full load.
void best_points(const Engine& e, double w, ParallelProblem::Step& s) {
    const Axis& torque = e.fuel.y();
    const double t_max = e.max_torque(w);
    for (int j = 0; j + 1 < torque.size(); ++j)
        for (int q = 0; q < 4; ++q) {
            const double t = std::min(torque[j] + 0.25 * q * (torque[j + 1] - torque[j]), t_max);
            if (t <= 0) continue;
            const double p = t * w, fuel = e.fuel(w, t), nox = e.nox(w, t);
            if (fuel > 0 && p / (fuel * e.lhv_j_per_kg) > s.best_efficiency) {
                s.best_efficiency = p / (fuel * e.lhv_j_per_kg);
                s.best_power = p;
            }
            if (nox > 0 && p / nox > s.best_power_per_nox) {
                s.best_power_per_nox = p / nox;
                s.best_nox_power = p;
            }
        }
}

struct RuleControl {
    ParallelRule rule;
    double soc_target;
    double kinetic_soc;  ///< SOC that braking from 1 m/s² of v² would bring back (Eq. 3.28 with ε = 0.6)
    const std::vector<ParallelProblem::Step>* steps;
    double operator()(const ParallelNow& now) const {
        const double soc = now.soc, p_need = now.p_need;
        // Aim below the target by the SOC that braking from the present speed will bring back.
        const double v = (*steps)[static_cast<std::size_t>(now.k)].v;
        const double aim = soc_target - kinetic_soc * v * v;
        if (p_need < rule.electric_below_w && soc > aim) return p_need;  // electric
        // negative: the engine charges; positive: the machine assists
        return std::clamp(rule.soc_gain_w * (soc - aim), -rule.max_shift_w, rule.max_shift_w);
    }
};

}  // namespace

struct ParallelProblem::Output {
    Evaluation evaluation;
    Result result;
};

ParallelProblem::ParallelProblem(ParallelCar car, Cycle cycle, HybridOptions options)
    : car_(std::move(car)), cycle_(std::move(cycle)), options_((options.validate(), options)),
      pack_(car_.battery, cycle_.dt, options.sim.ambient_k) {
    detail::check_cycle(cycle_);
    const auto& l = car_.battery.layout();
    soc_start_ = std::isnan(options_.soc_start) ? car_.soc_start : options_.soc_start;
    if (soc_start_ < l.soc_min || soc_start_ > l.soc_max)
        throw InputError("options", "soc_start", "must lie within the battery's SOC window");
    const double default_target = car_.plug_in ? l.soc_min : soc_start_;
    soc_target_ = std::isnan(options_.objective.soc_target) ? default_target : options_.objective.soc_target;
    build();
}

void ParallelProblem::build() {
    const auto& d = car_.drivetrain;
    const auto& e = d.engine;
    const auto& gb = d.gearbox;
    const auto& m = car_.machine;
    const double dt = cycle_.dt;
    const double radius = d.wheel.dynamic_radius;
    const double eps_fd = d.final_drive_efficiency;
    const int n = cycle_.steps();
    steps_.assign(static_cast<std::size_t>(n), Step{});
    friction_factor_ = detail::tabulate(std::min(150.0, options_.sim.ambient_k), e.warmup.warm_temperature_k,
                                        [&](double th) { return e.cold_friction_factor(th); });
    gearbox_weight_ = detail::tabulate(150.0, 500.0, [&](double th) { return gb.temperature_weight(th); });
    engine_thermal_ = ThermalStep::exact(e.warmup.heat_loss_w_per_k, e.warmup.thermal_capacity_j_per_k, options_.sim.ambient_k, dt);
    fixed_audit_ = {};
    required_energy_ = 0;

    const double shaft_inertia = gb.input_inertia + m.inertia;
    double rot_prev_end = 0, rot_start = 0;
    std::vector<bool> active(static_cast<std::size_t>(n), false);
    for (int k = 0; k < n; ++k) {
        Step& s = steps_[static_cast<std::size_t>(k)];
        const double v0 = cycle_.speed[static_cast<std::size_t>(k)];
        const double v1 = cycle_.speed[static_cast<std::size_t>(k) + 1];
        s.v = cycle_.step_speed(k);
        const RoadLoad f = d.body.road_load(s.v, cycle_.step_acceleration(k), cycle_.step_grade(k));
        s.p_wheel = f.total() * s.v;
        fixed_audit_.rolling += f.rolling * s.v * dt;
        fixed_audit_.aero += f.aero * s.v * dt;
        fixed_audit_.potential += f.grade * s.v * dt;
        required_energy_ += std::max(s.p_wheel, 0.0) * dt;
        s.gearbox_thermal = ThermalStep::exact(gb.conductance(s.v), gb.thermal.thermal_capacity_j_per_k, options_.sim.ambient_k, dt);

        double wi0 = 0, wi1 = 0;
        if (!(v0 == 0.0 && v1 == 0.0)) {
            s.kind = s.p_wheel >= 0 ? Kind::traction : Kind::braking;
            const int g = detail::schedule_gear(d, s.v, s.p_wheel, std::max(v0, v1));
            s.gear = g + 1;
            wi0 = v0 / radius * d.overall_ratio(g);
            wi1 = v1 / radius * d.overall_ratio(g);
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
        s.machine_speed_pos = m.efficiency.x().locate(w_m_clamped, OutOfRange::clamp);
        s.t_motor = s.w_m <= m.max_speed() ? m.max_motor_torque(w_m_clamped) : 0.0;
        s.t_generator = s.w_m <= m.max_speed() ? m.max_generator_torque(w_m_clamped) : 0.0;
        s.p_gear = s.p_wheel >= 0 ? s.p_wheel / eps_fd : s.p_wheel * eps_fd;
        const auto gi = static_cast<std::size_t>(s.gear - 1);
        s.eps_1 = detail::gear_efficiency(gb.efficiency_1[gi], s.w_m, s.p_gear, s.p_in_inertia);
        s.eps_2 = detail::gear_efficiency(gb.efficiency_2[gi], s.w_m, s.p_gear, s.p_in_inertia);

        // The engine, should it run: at the input speed, or at the clutch's engage speed at launch.
        s.engine_allowed = std::max(wi0, wi1) <= e.max_speed() && s.kind == Kind::traction;
        s.slip = std::min(wi0, wi1) < d.clutch_engage_speed;
        const double we0 = s.slip ? std::max(wi0, d.clutch_engage_speed) : wi0;
        const double we1 = s.slip ? std::max(wi1, d.clutch_engage_speed) : wi1;
        s.w_e = std::clamp(0.5 * (we0 + we1), e.min_speed(), e.max_speed());
        s.inv_w_e = 1.0 / s.w_e;
        s.slip_ratio = s.w_e * s.inv_w_m;
        s.engine_speed_pos = e.fuel.x().locate(s.w_e, OutOfRange::clamp);
        s.t_max = e.max_torque(s.w_e);
        s.t_mot = e.motoring_torque(s.w_e);
        s.t_fr_extra = e.warmup.cold_friction_torque(s.w_e);
        s.e_start = 0.5 * e.inertia * we0 * we0;
        s.e_end = 0.5 * e.inertia * we1 * we1;
        s.p_engine_inertia = (s.e_end - s.e_start) / dt;
        best_points(e, s.w_e, s);

        if (s.kind == Kind::traction) {
            // Bounds: generate at most the machine's limit, motor at most its limit and never
            // beyond the demand (more is electric-only all the same).
            const double p_need_hot = s.p_gear / s.eps_2 + s.p_in_inertia;
            s.lo = -s.t_generator * s.w_m;
            s.hi = std::min(s.t_motor * s.w_m, std::max(p_need_hot, 0.0));
            s.hi_is_demand = s.hi < s.t_motor * s.w_m;
            if (!s.engine_allowed) s.lo = s.hi;
            active[static_cast<std::size_t>(k)] = s.engine_allowed;
        }
    }
    distance_ = cycle_.distance();
    const double vb = cycle_.speed.back(), va = cycle_.speed.front();
    fixed_audit_.kinetic = 0.5 * d.body.equivalent_mass() * (vb * vb - va * va);
    fixed_audit_.rotational = rot_prev_end - rot_start;
    genome_ = GenomeMap::from_active(active, options_.hold_steps);
    lower_.assign(static_cast<std::size_t>(genome_.genes()), 0.0);
    upper_.assign(static_cast<std::size_t>(genome_.genes()), 0.0);
    std::vector<bool> seen(static_cast<std::size_t>(genome_.genes()), false);
    for (int k = 0; k < n; ++k) {
        const int g = genome_.gene(k);
        if (g < 0) continue;
        const auto& s = steps_[static_cast<std::size_t>(k)];
        const auto gi = static_cast<std::size_t>(g);
        lower_[gi] = seen[gi] ? std::min(lower_[gi], s.lo) : s.lo;
        upper_[gi] = seen[gi] ? std::max(upper_[gi], s.hi) : s.hi;
        seen[gi] = true;
    }
}

void ParallelProblem::check(std::span<const double> u) const { detail::check_controls(u, dimension()); }

Evaluation ParallelProblem::evaluate(std::span<const double> u) const {
    check(u);
    return run<VectorControl, false, false>(VectorControl{u.data(), &genome_}, nullptr).evaluation;
}

void ParallelProblem::evaluate_batch(std::span<const double> population, std::span<Evaluation> out, int threads) const {
    detail::evaluate_rows(population, out, dimension(), threads, [&](const double* genes) {
        return run<VectorControl, false, false>(VectorControl{genes, &genome_}, nullptr).evaluation;
    });
}

Result ParallelProblem::simulate(std::span<const double> u, History& h, Evaluation* ev) const {
    check(u);
    h.resize(steps_.size());
    auto o = run<VectorControl, true, true>(VectorControl{u.data(), &genome_}, &h);
    if (ev) *ev = o.evaluation;
    return o.result;
}

namespace {
RuleControl make_rule(const ParallelRule& rule, double soc_target, const ParallelCar& car,
                      const std::vector<ParallelProblem::Step>& steps) {
    const double kinetic_per_v2 = 0.6 * 0.5 * car.drivetrain.body.equivalent_mass();
    return RuleControl{rule, soc_target, kinetic_per_v2 / car.battery.nominal_energy_j(), &steps};
}
}  // namespace

double ParallelProblem::stage(int k, double soc, double control, double& soc_next) const {
    if (!options_.quasi_static) throw InputError("options", "quasi_static", "stages need the quasi-static model");
    RunState st = initial_state();
    st.battery.soc = soc;
    struct Constant {
        double u;
        double operator()(const ParallelNow&) const { return u; }
    };
    const auto o = run<Constant, false, false>(Constant{control}, nullptr, &st, k, k + 1);
    soc_next = st.battery.soc;
    return options_.objective.value(o.evaluation.fuel_kg, o.evaluation.nox_kg, o.evaluation.not_supplied_share);
}

double ParallelProblem::terminal_cost(double soc) const {
    return options_.objective.soc_term(soc, soc_target_, car_.plug_in);
}

ParallelProblem::State ParallelProblem::initial_state() const {
    const auto& d = car_.drivetrain;
    const bool hot = options_.sim.hot_start || options_.quasi_static;
    const double amb = options_.sim.ambient_k;
    State st{hot ? d.engine.warmup.warm_temperature_k : amb, hot ? d.gearbox.theta_2 : amb, {}, false, 0.0};
    st.battery.soc = soc_start_;
    st.battery.temperature = amb;
    return st;
}

namespace {
/// A law behind the kernel's control interface: one virtual call per traction step, which is
/// small beside what a strategy weighs there.
struct LawControl {
    ParallelLaw* law;
    const ParallelProblem* problem;
    double operator()(const ParallelNow& now) const { return law->control(*problem, now); }
};
}  // namespace

Evaluation ParallelProblem::evaluate_law(ParallelLaw& law) const {
    return run<LawControl, false, false>(LawControl{&law, this}, nullptr).evaluation;
}

Evaluation ParallelProblem::evaluate_law(ParallelLaw& law, State& state, int k0, int k1) const {
    if (k0 < 0 || k1 < k0 || k1 > steps()) throw InputError("evaluate_law", "k0, k1", "must satisfy 0 <= k0 <= k1 <= steps");
    return run<LawControl, false, false>(LawControl{&law, this}, nullptr, &state, k0, k1).evaluation;
}

Result ParallelProblem::simulate_law(ParallelLaw& law, History& h, Evaluation* ev) const {
    h.resize(steps_.size());
    auto o = run<LawControl, true, true>(LawControl{&law, this}, &h);
    if (ev) *ev = o.evaluation;
    return o.result;
}

Evaluation ParallelProblem::evaluate_rule(const ParallelRule& rule) const {
    return run<RuleControl, false, false>(make_rule(rule, soc_target_, car_, steps_), nullptr).evaluation;
}

Result ParallelProblem::result_rule(const ParallelRule& rule, Evaluation* ev) const {
    auto o = run<RuleControl, true, false>(make_rule(rule, soc_target_, car_, steps_), nullptr);
    if (ev) *ev = o.evaluation;
    return o.result;
}

Result ParallelProblem::simulate_rule(const ParallelRule& rule, History& h, Evaluation* ev) const {
    h.resize(steps_.size());
    auto o = run<RuleControl, true, true>(make_rule(rule, soc_target_, car_, steps_), &h);
    if (ev) *ev = o.evaluation;
    return o.result;
}

struct ParallelProblem::EngineOut {
    double p_ice = 0, torque = 0, fuel = 0, nox = 0;
    double short_w = 0;  ///< power the engine could not give [W]
    double p_slip = 0;   ///< clutch-1 slip loss [W]
    bool on = false;
};

[[gnu::always_inline]] inline double ParallelProblem::machine_electric(const Step& s, double p) const {
    const auto& m = car_.machine;
    const double t = p * s.inv_w_m;
    const double eta = m.efficiency.at(s.machine_speed_pos, m.efficiency.y().locate(t, OutOfRange::clamp));
    return p >= 0 ? p / eta : p * eta;
}

/// Scales the machine's power into the battery's limits (its efficiency barely moves); returns
/// the power cut [W].
[[gnu::always_inline]] inline double ParallelProblem::fit_battery(const Step& s, const PackKernel::Point& lim,
                                                                  double& p_em, double& p_el) const {
    const double p_aux = car_.drivetrain.auxiliary_power;
    double cut = 0;
    for (int it = 0; it < 2; ++it) {
        const double p_batt = p_el + p_aux;
        double limit_el;
        if (p_batt > lim.discharge) limit_el = lim.discharge - p_aux;
        else if (p_batt < -lim.charge) limit_el = -lim.charge - p_aux;
        else return cut;
        // Never more regeneration than asked to carry the accessories: they go short instead
        // (the caller's battery_power).
        if (p_el < 0 && limit_el < p_el) return cut;
        const double scaled = (p_el != 0 && limit_el * p_el > 0) ? p_em * (limit_el / p_el) * 0.999 : 0.0;
        cut += std::abs(p_em - scaled);
        p_em = scaled;
        p_el = machine_electric(s, p_em);
    }
    // A scaling or two land within the limits unless the machine's efficiency moves a lot with
    // its power: then the machine is left out of this step (the engine or the brakes take its part).
    if (p_el > std::max(lim.discharge - p_aux, 0.0) || p_el + p_aux < -lim.charge) [[unlikely]] {
        cut += std::abs(p_em);
        p_em = 0;
        p_el = 0;
    }
    return cut;
}

/// The battery's terminal power for machine power p_el with the accessories: what lies beyond
/// the discharge limit (only the accessories can still be there after fit_battery) is not
/// supplied, added to `short_w` [W].
[[gnu::always_inline]] inline double ParallelProblem::battery_power(const PackKernel::Point& lim, double p_el,
                                                                    double& short_w) const {
    const double p_batt = p_el + car_.drivetrain.auxiliary_power;
    if (p_batt > lim.discharge) [[unlikely]] {
        short_w += p_batt - lim.discharge;
        return lim.discharge;
    }
    return p_batt;
}

/// The engine giving `p_clutch` to clutch 1 at a traction step (started if it was off).
[[gnu::always_inline]] inline ParallelProblem::EngineOut ParallelProblem::engine_step(const Step& s, double p_clutch, double th_e,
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
[[gnu::always_inline]] inline double applied_machine_power(const ParallelProblem::Step& s, double p_need, double asked,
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

ParallelCandidate ParallelProblem::candidate(const ParallelNow& now, double p_em) const {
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
    bool feasible = true;
    double p = c.p_batt;
    const double i = PackKernel::current(now.battery, now.v_ct, p, feasible);
    if (!feasible) c.not_supplied += c.p_batt - p;
    c.p_chem = now.battery.ocv * i;
    return c;
}

template <class Control, bool Full, bool Record>
ParallelProblem::Output ParallelProblem::run(const Control& control, History* h, RunState* from, int k0, int k1) const {
    const auto& d = car_.drivetrain;
    const auto& e = d.engine;
    const double dt = cycle_.dt;
    const double eps_fd = d.final_drive_efficiency;
    const double lhv = e.lhv_j_per_kg;
    const double amb = options_.sim.ambient_k;
    const double x_heat = e.warmup.heat_fraction;
    const double k_engine_gb = d.gearbox.thermal.engine_conductance_w_per_k;
    const double th_warm = e.warmup.warm_temperature_k;
    const double p_aux = d.auxiliary_power;
    const double regen = car_.regen_share;

    // Quasi-static: hot engine and gearbox held, battery at ambient with the RC pair at rest, no
    // engine inertia: the model dynamic programming solves, with SOC the only state.
    const bool qs = options_.quasi_static;
    RunState st = from ? *from : initial_state();
    double th_e = st.engine_temperature, th_gb = st.gearbox_temperature;
    Battery::State batt = st.battery;
    bool was_on = st.engine_on;
    double e_prev_end = st.engine_energy;
    double fuel_kg = 0, nox_kg = 0, fuel_j = 0, work_j = 0, not_supplied = 0, saturated = 0;
    double traction_short_j = 0;  // Totals::not_supplied_j: each step's shortfall up to its demand
    double gb_j = 0, fd_j = 0, slip_j = 0, brake_j = 0, machine_j = 0, batt_chem_j = 0, batt_loss_j = 0,
           engine_speed_j = 0;
    Battery::Step bs;
    // Where the slowly changing states lay on their tables a step ago (Axis::locate_near).
    PackKernel::Point lim;
    AxisPos gb_pos;

    const int n = k1 < 0 ? steps() : k1;
    for (int k = k0; k < n; ++k) {
        const Step& s = steps_[static_cast<std::size_t>(k)];
        lim = pack_.at(batt, lim);
        double p_em = 0, p_el = 0, p_brake = 0, eps = 1, p_gb_loss = 0, p_ice = 0, torque = 0, fuel = 0, nox = 0;
        double short_w = 0;  // this step's power not supplied [W]
        bool on = false;
        if (s.kind != Kind::standstill) {
            gb_pos = gearbox_weight_.axis().locate_near(th_gb, OutOfRange::linear, gb_pos.i);
            eps = Gearbox::blend(s.eps_1, s.eps_2, gearbox_weight_.at(gb_pos));
            const double p_mesh_req = s.p_gear >= 0 ? s.p_gear / eps : s.p_gear * eps;
            const double p_need = p_mesh_req + s.p_in_inertia;  // power at the machine's shaft
            // The machine's power as asked, then its torque and the battery's limits.
            if (s.kind == Kind::traction) {
                const double asked =
                    s.engine_allowed ? control(ParallelNow{k, batt.soc, p_need, th_e, batt.v_ct, was_on, e_prev_end, lim})
                                     : p_need;
                double cut;
                p_em = applied_machine_power(s, p_need, asked, cut);
                saturated += cut * dt;
            } else {
                p_em = p_need < 0 ? std::max(regen * p_need, -s.t_generator * s.w_m) : std::min(p_need, s.t_motor * s.w_m);
            }
            p_el = machine_electric(s, p_em);
            const double cut = fit_battery(s, lim, p_em, p_el);
            if (s.kind == Kind::traction) {
                saturated += cut * dt;
                const double p_clutch = p_need - p_em;
                if (engine_needed(p_clutch, p_need)) {
                    const auto eo = engine_step(s, p_clutch, th_e, was_on, e_prev_end);
                    on = eo.on;
                    if constexpr (Full)
                        if (on && !qs) engine_speed_j += was_on ? std::max(0.0, e_prev_end - s.e_start) : 0.0;
                    if constexpr (Full) slip_j += eo.p_slip * dt;
                    short_w += eo.short_w;
                    p_ice = eo.p_ice;
                    torque = eo.torque;
                    fuel = eo.fuel;
                    nox = eo.nox;
                }
                p_gb_loss = std::abs(p_mesh_req - s.p_gear);
                if constexpr (Full) fd_j += std::abs(s.p_gear - s.p_wheel) * dt;
            } else if (p_need > p_em) {
                // A braking step whose shaft still asks for power (a gear-change spin-up) beyond
                // the machine: the rest is not supplied.
                short_w += p_need - p_em;
                p_gb_loss = std::abs(p_mesh_req - s.p_gear);
                if constexpr (Full) fd_j += std::abs(s.p_gear - s.p_wheel) * dt;
            } else {
                // Braking: the machine absorbs p_em at its shaft; the brakes take the rest at the wheels.
                const double p_mesh = p_em - s.p_in_inertia;
                const double p_gear = p_mesh >= 0 ? p_mesh * eps : p_mesh / eps;
                const double p_wd = p_gear >= 0 ? p_gear * eps_fd : p_gear / eps_fd;
                p_brake = p_wd - s.p_wheel;
                p_gb_loss = std::abs(p_mesh - p_gear);
                if constexpr (Full) fd_j += std::abs(p_gear - p_wd) * dt;
            }
        }
        if constexpr (Full)
            if (!on && was_on) engine_speed_j += e_prev_end;
        e_prev_end = on && !qs ? s.e_end : 0.0;
        was_on = on;

        // Battery: machine plus auxiliaries, within its limits.
        const double p_batt = battery_power(lim, p_el, short_w);
        pack_.advance(batt, lim, p_batt, bs);
        if (qs) {
            batt.v_ct = 0;
            batt.temperature = amb;
        }
        if (!bs.feasible) short_w += p_batt - bs.voltage * bs.current;
        if (short_w != 0.0) [[unlikely]] {
            not_supplied += short_w * dt;
            traction_short_j += std::min(short_w, std::max(s.p_wheel, 0.0)) * dt;
        }
        fuel_kg += fuel * dt;
        nox_kg += nox * dt;
        if constexpr (Full) {
            batt_chem_j += bs.chemical_power * dt;
            batt_loss_j += (bs.ocv - bs.voltage) * bs.current * dt;
            machine_j += std::abs(p_el - p_em) * dt;
            gb_j += p_gb_loss * dt;
            brake_j += p_brake * dt;
            fuel_j += fuel * lhv * dt;
            work_j += p_ice * dt;
        }

        if constexpr (Record) {
            const auto i = static_cast<std::size_t>(k);
            h->time_s[i] = k * dt;
            h->speed_m_s[i] = s.v;
            h->wheel_power_w[i] = s.p_wheel;
            h->brake_power_w[i] = p_brake;
            h->engine_speed_rad_s[i] = on ? s.w_e : 0.0;
            h->engine_torque_nm[i] = torque;
            h->fuel_rate_kg_s[i] = fuel;
            h->nox_rate_kg_s[i] = nox;
            h->engine_temperature_k[i] = th_e;
            h->gearbox_temperature_k[i] = th_gb;
            h->gearbox_efficiency[i] = eps;
            h->gear[i] = s.gear;
            h->engine_mode[i] = static_cast<int>(on ? (s.slip ? EngineMode::slip : EngineMode::drive) : EngineMode::off);
            h->machine_power_w[i] = p_em;
            h->machine_electric_power_w[i] = p_el;
            h->battery_power_w[i] = p_batt;
            h->soc[i] = batt.soc;
            h->battery_temperature_k[i] = batt.temperature;
        }

        // Thermal states; the thermostat holds θ_warm once reached.
        const double th_e_next = std::min(engine_thermal_.next(th_e, x_heat * (fuel * lhv - p_ice)), std::max(th_e, th_warm));
        if (!qs) {
            th_gb = s.gearbox_thermal.next(th_gb, p_gb_loss + k_engine_gb * (th_e - amb));
            th_e = th_e_next;
        }
    }

    if (from) *from = RunState{th_e, th_gb, batt, was_on, e_prev_end};
    Output o;
    if constexpr (Full) {  // the evaluation path skips the audit and the totals
        auto& a = o.result.audit;
        a = fixed_audit_;
        a.fuel_chemical = fuel_j;
        a.battery_chemical = batt_chem_j;
        a.not_supplied = not_supplied;
        a.engine_losses = fuel_j - work_j;
        a.auxiliaries = p_aux * dt * n;
        a.speed_changes += engine_speed_j;
        a.rotational += e_prev_end;  // the engine started from rest
        a.clutch_slip = slip_j;
        a.gearbox_losses = gb_j;
        a.final_drive_losses = fd_j;
        a.machine_losses = machine_j;
        a.battery_losses = batt_loss_j;
        a.friction_brakes = brake_j;
        auto& t = o.result.totals;
        t.fuel_kg = fuel_kg;
        t.nox_kg = nox_kg;
        t.distance_m = distance_;
        t.duration_s = cycle_.duration();
        t.required_energy_j = required_energy_;
        t.not_supplied_j = traction_short_j;
        t.final_soc = batt.soc;
        t.final_engine_temperature_k = th_e;
        t.final_gearbox_temperature_k = th_gb;
        finish_totals(t, e.density_kg_per_m3, co2_per_litre(e.fuel_type));
        if (car_.plug_in && t.distance_km > 0)  // Eq. 4.4: net battery energy from the grid
            t.co2_wtw_g_per_km += std::max(batt_chem_j, 0.0) / 3.6e6 * 400.0 / (0.93 * t.distance_km);
    }

    auto& ev = o.evaluation;
    const auto& obj = options_.objective;
    ev.fuel_kg = fuel_kg;
    ev.nox_kg = nox_kg;
    ev.final_soc = batt.soc;
    ev.not_supplied_share = required_energy_ > 0 ? traction_short_j / required_energy_ : 0.0;
    ev.saturated_j = saturated;
    ev.objective = obj.value(fuel_kg, nox_kg, ev.not_supplied_share, terminal_cost(batt.soc));
    return o;
}

}  // namespace hev
