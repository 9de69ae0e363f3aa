// The definitions of HybridCore and HybridProblem (hev/powertrains/hybrid_problem.hpp). Each
// topology's source includes this after its own step physics and instantiates the problem
// there, so that the step inlines into the run loop.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "driveline.hpp"
#include "hev/errors.hpp"
#include "hev/powertrains/hybrid_problem.hpp"

namespace hev {

namespace detail {
inline double co2_per_litre(FuelType f) { return f == FuelType::diesel ? 2640.0 : 2340.0; }  // SPEC §7 [g/l]

/// Reads the control of a step from a control vector through the genome map.
struct VectorControl {
    const double* genes;
    const GenomeMap* genome;
    template <class Now, class Step>
    double operator()(const Now& now, const Step& /*s*/) const { return genes[genome->gene(now.k)]; }
};

/// A step's shortfall that no control changes (`p_short` where the topology's steps have one) [W].
template <class Step>
double fixed_shortfall(const Step& s) {
    if constexpr (requires { s.p_short; }) return s.p_short;
    else return 0.0;
}

/// A candidate's battery: the chemical power V_oc·i at terminal power `p_batt` from the pack's
/// state now; what the circuit cannot deliver is added to `not_supplied` [W].
inline double candidate_chemical_power(const PackKernel::Point& battery, double v_ct, double p_batt, double& not_supplied) {
    bool feasible = true;
    double p = p_batt;
    const double i = PackKernel::current(battery, v_ct, p, feasible);
    if (!feasible) not_supplied += p_batt - p;
    return battery.ocv * i;
}

/// One control for every step (a dynamic-programming stage).
struct ConstantControl {
    double u;
    template <class Now, class Step>
    double operator()(const Now& /*now*/, const Step& /*s*/) const { return u; }
};

/// A law behind the kernel's control interface: one virtual call per control step, which is
/// small beside what a strategy weighs there.
template <class Topology>
struct LawControl {
    HybridLaw<Topology>* law;
    const HybridProblem<Topology>* problem;
    template <class Step>
    double operator()(const typename Topology::Now& now, const Step& /*s*/) const { return law->control(*problem, now); }
};
}  // namespace detail

template <class Car>
HybridCore<Car>::HybridCore(Car car, Cycle cycle, HybridOptions options)
    : car_(std::move(car)), cycle_(std::move(cycle)), options_((options.validate(), options)),
      pack_(car_.battery, cycle_.dt, options.sim.ambient_k) {
    detail::check_cycle(cycle_);
    const auto& l = car_.battery.layout();
    soc_start_ = std::isnan(options_.soc_start) ? car_.soc_start : options_.soc_start;
    if (soc_start_ < l.soc_min || soc_start_ > l.soc_max)
        throw InputError("options", "soc_start", "must lie within the battery's SOC window");
    const double default_target = car_.plug_in ? l.soc_min : soc_start_;
    soc_target_ = std::isnan(options_.objective.soc_target) ? default_target : options_.objective.soc_target;
    const Engine& e = engine_of(car_);
    const double amb = options_.sim.ambient_k;
    friction_factor_ = detail::cold_friction_table(e, std::min(150.0, amb));
    engine_thermal_ = ThermalStep::exact(e.warmup.heat_loss_w_per_k, e.warmup.thermal_capacity_j_per_k, amb, cycle_.dt);
}

template <class Car>
auto HybridCore<Car>::road_demand() -> std::vector<Road> {
    const Body& body = body_of(car_);
    const double dt = cycle_.dt;
    const int n = cycle_.steps();
    std::vector<Road> road(static_cast<std::size_t>(n));
    fixed_audit_ = {};
    required_energy_ = 0;
    for (int k = 0; k < n; ++k) {
        Road& r = road[static_cast<std::size_t>(k)];
        r.v = cycle_.step_speed(k);
        const RoadLoad f = body.road_load(r.v, cycle_.step_acceleration(k), cycle_.step_grade(k));
        r.p_wheel = f.total() * r.v;
        r.standstill = cycle_.speed[static_cast<std::size_t>(k)] == 0.0 && cycle_.speed[static_cast<std::size_t>(k) + 1] == 0.0;
        fixed_audit_.rolling += f.rolling * r.v * dt;
        fixed_audit_.aero += f.aero * r.v * dt;
        fixed_audit_.potential += f.grade * r.v * dt;
        required_energy_ += std::max(r.p_wheel, 0.0) * dt;
    }
    const double vb = cycle_.speed.back(), va = cycle_.speed.front();
    fixed_audit_.kinetic = 0.5 * body.equivalent_mass() * (vb * vb - va * va);
    return road;
}

template <class T>
HybridProblem<T>::HybridProblem(Car car, Cycle cycle, HybridOptions options, typename T::Extra extra)
    : T(std::move(car), std::move(cycle), options, std::move(extra)) {
    build_genome();
}

template <class T>
void HybridProblem<T>::build_genome() {
    const auto& steps = this->steps_;
    std::vector<bool> active(steps.size());
    for (std::size_t k = 0; k < steps.size(); ++k) active[k] = steps[k].active;
    genome_ = GenomeMap::from_active(active, this->options_.hold_steps);
    lower_.assign(static_cast<std::size_t>(genome_.genes()), 0.0);
    upper_.assign(static_cast<std::size_t>(genome_.genes()), 0.0);
    // Genes are numbered in the order of their steps: a gene is new where its number passes the last one's.
    int last = -1;
    for (int k = 0; k < genome_.steps(); ++k) {
        const int g = genome_.gene(k);
        if (g < 0) continue;
        const auto& s = steps[static_cast<std::size_t>(k)];
        const auto gi = static_cast<std::size_t>(g);
        const bool seen = g <= last;
        lower_[gi] = seen ? std::min(lower_[gi], s.lo) : s.lo;
        upper_[gi] = seen ? std::max(upper_[gi], s.hi) : s.hi;
        last = g;
    }
}

template <class T>
Evaluation HybridProblem<T>::evaluate(std::span<const double> u) const {
    detail::check_controls(u, dimension());
    return run<false, false>(detail::VectorControl{u.data(), &genome_}, nullptr).evaluation;
}

template <class T>
void HybridProblem<T>::evaluate_batch(std::span<const double> population, std::span<Evaluation> out, int threads) const {
    detail::evaluate_rows(population, out, dimension(), threads, [&](const double* genes) {
        return run<false, false>(detail::VectorControl{genes, &genome_}, nullptr).evaluation;
    });
}

template <class T>
Result HybridProblem<T>::simulate(std::span<const double> u, History& h, Evaluation* ev) const {
    detail::check_controls(u, dimension());
    h.resize(this->steps_.size());
    auto o = run<true, true>(detail::VectorControl{u.data(), &genome_}, &h);
    if (ev) *ev = o.evaluation;
    return o.result;
}

template <class T>
double HybridProblem<T>::stage(int k, double soc, double control, double& soc_next) const {
    if (!this->options_.quasi_static) throw InputError("options", "quasi_static", "stages need the quasi-static model");
    if (k < 0 || k >= this->steps())
        throw InputError("stage", "k", "must lie within 0.." + std::to_string(this->steps() - 1) + " (got " + std::to_string(k) + ")");
    // The quasi-static state: hot engine, battery at ambient with its RC pair at rest.
    State st = this->initial_state();
    st.battery.soc = soc;
    const auto o = run<false, false>(detail::ConstantControl{control}, nullptr, &st, k, k + 1);
    soc_next = st.battery.soc;
    return this->options_.objective.value(o.evaluation.fuel_kg, o.evaluation.nox_kg, o.evaluation.not_supplied_share, 0.0,
                                          o.noise_dose_s);
}

template <class T>
double HybridProblem<T>::stage(int k, State& state, double control) const {
    if (k < 0 || k >= this->steps())
        throw InputError("stage", "k", "must lie within 0.." + std::to_string(this->steps() - 1) + " (got " + std::to_string(k) + ")");
    const auto o = run<false, false>(detail::ConstantControl{control}, nullptr, &state, k, k + 1);
    return this->options_.objective.value(o.evaluation.fuel_kg, o.evaluation.nox_kg, o.evaluation.not_supplied_share, 0.0,
                                          o.noise_dose_s);
}

template <class T>
double HybridProblem<T>::terminal_cost(double soc) const {
    return this->options_.objective.soc_term(soc, this->soc_target_, this->car_.plug_in);
}

template <class T>
Evaluation HybridProblem<T>::evaluate_law(Law& law) const {
    return run<false, false>(detail::LawControl<T>{&law, this}, nullptr).evaluation;
}

template <class T>
Evaluation HybridProblem<T>::evaluate_law(Law& law, State& state, int k0, int k1) const {
    if (k0 < 0 || k1 < k0 || k1 > this->steps())
        throw InputError("evaluate_law", "k0, k1", "must satisfy 0 <= k0 <= k1 <= steps");
    return run<false, false>(detail::LawControl<T>{&law, this}, nullptr, &state, k0, k1).evaluation;
}

template <class T>
Result HybridProblem<T>::simulate_law(Law& law, History& h, Evaluation* ev) const {
    h.resize(this->steps_.size());
    auto o = run<true, true>(detail::LawControl<T>{&law, this}, &h);
    if (ev) *ev = o.evaluation;
    return o.result;
}

template <class T>
Evaluation HybridProblem<T>::evaluate_rule(const Rule& rule) const {
    return run<false, false>(this->make_rule(rule), nullptr).evaluation;
}

template <class T>
Result HybridProblem<T>::result_rule(const Rule& rule, Evaluation* ev) const {
    auto o = run<true, false>(this->make_rule(rule), nullptr);
    if (ev) *ev = o.evaluation;
    return o.result;
}

template <class T>
Result HybridProblem<T>::simulate_rule(const Rule& rule, History& h, Evaluation* ev) const {
    h.resize(this->steps_.size());
    auto o = run<true, true>(this->make_rule(rule), &h);
    if (ev) *ev = o.evaluation;
    return o.result;
}

template <class T>
template <bool Full, bool Record, class Control>
auto HybridProblem<T>::run(Control control, History* h) const -> Output {
    return run<Full, Record>(control, h, nullptr, 0, -1);
}

template <class T>
template <bool Full, bool Record, class Control>
[[gnu::always_inline]] inline auto HybridProblem<T>::run(Control control, History* h, State* from, int k0, int k1) const
    -> Output {
    const Engine& e = engine_of(this->car_);
    const double dt = this->cycle_.dt;
    const double lhv = e.lhv_j_per_kg;
    const double amb = this->options_.sim.ambient_k;
    const double x_heat = e.warmup.heat_fraction;
    const double th_warm = e.warmup.warm_temperature_k;
    const double p_aux = auxiliary_power_of(this->car_);
    const auto& steps = this->steps_;

    // Quasi-static: hot engine held, battery at ambient with the RC pair at rest, no inertia:
    // SOC is the only state, the model dynamic programming solves.
    const bool qs = this->options_.quasi_static;
    State st = from ? *from : this->initial_state();
    // The battery's state apart from the others: only it goes to the pack's (out-of-line) calls,
    // so that the topology's states stay in registers.
    Battery::State batt = st.battery;
    double fuel_kg = 0, nox_kg = 0, not_supplied = 0, saturated = 0;
    double traction_short_j = 0;  // Totals::not_supplied_j: each step's shortfall up to its demand
    double fuel_j = 0, work_j = 0, batt_chem_j = 0, batt_loss_j = 0;  // audit only
    double noise_s = 0;  // the combustion-noise dose of a topology that has one [s]
    auto scratch = this->scratch();  // the topology's constants and sums for this run
    Battery::Step bs;
    PackKernel::Point lim;  // the circuit and its limits, once per step (near a step ago's cells)

    const int n = k1 < 0 ? this->steps() : k1;
    for (int k = k0; k < n; ++k) {
        const Step& s = steps[static_cast<std::size_t>(k)];
        lim = this->pack_.at(batt, lim);
        auto f = this->template step<Full>(k, s, st, batt, lim, control, scratch, saturated);

        // Battery: within its limits.
        this->pack_.advance(batt, lim, f.p_batt, bs);
        if (qs) {
            batt.v_ct = 0;
            batt.temperature = amb;
        }
        if (!bs.feasible)
            f.short_w += f.p_batt - bs.voltage * bs.current;
        // This step's shortfall beyond the one no control changes (p_short), up to its demand.
        if (f.short_w != 0.0) [[unlikely]] {
            not_supplied += f.short_w * dt;
            const double demand = std::max(s.p_wheel, 0.0);
            const double fixed = detail::fixed_shortfall(s);
            traction_short_j += (std::min(f.short_w + fixed, demand) - std::min(fixed, demand)) * dt;
        }
        fuel_kg += f.fuel * dt;
        nox_kg += f.nox * dt;
        if constexpr (requires { f.noise_dose; }) noise_s += f.noise_dose * dt;
        if constexpr (Full) {
            batt_chem_j += bs.chemical_power * dt;
            batt_loss_j += (bs.ocv - bs.voltage) * bs.current * dt;
            fuel_j += f.fuel * lhv * dt;
            work_j += f.p_ice * dt;
        }
        if constexpr (Record) {
            const auto i = static_cast<std::size_t>(k);
            h->time_s[i] = k * dt;
            h->speed_m_s[i] = s.v;
            h->wheel_power_w[i] = s.p_wheel;
            h->fuel_rate_kg_s[i] = f.fuel;
            h->nox_rate_kg_s[i] = f.nox;
            h->engine_temperature_k[i] = st.engine_temperature;
            h->battery_power_w[i] = f.p_batt;
            h->soc[i] = batt.soc;
            h->battery_temperature_k[i] = batt.temperature;
            this->record(*h, i, s, f, st);
        }

        // Warm-up balance, exact over the step, held at θ_warm by the thermostat (SPEC §2.1).
        const double th_e = st.engine_temperature;
        const double th_e_next = std::min(this->engine_thermal_.next(th_e, x_heat * (f.fuel * lhv - f.p_ice)), std::max(th_e, th_warm));
        if (!qs) {
            this->heat(s, st, f, scratch);
            st.engine_temperature = th_e_next;
        }
    }
    st.battery = batt;
    if (from) *from = st;

    // The shortfall no control changes: the whole cycle's precomputed sum, or the range's.
    double fixed_ns = this->fixed_not_supplied_, fixed_traction = this->fixed_traction_short_;
    if (k0 != 0 || n != this->steps()) {
        fixed_ns = 0;
        fixed_traction = 0;
        for (int k = k0; k < n; ++k) {
            const Step& s = steps[static_cast<std::size_t>(k)];
            fixed_ns += detail::fixed_shortfall(s) * dt;
            fixed_traction += std::min(detail::fixed_shortfall(s), std::max(s.p_wheel, 0.0)) * dt;
        }
    }
    traction_short_j += fixed_traction;

    Output o;
    if constexpr (Full) {  // the evaluation path skips the audit and the totals
        auto& a = o.result.audit;
        a = this->fixed_audit_;
        a.fuel_chemical = fuel_j;
        a.battery_chemical = batt_chem_j;
        a.not_supplied = fixed_ns + not_supplied;
        a.engine_losses = fuel_j - work_j;
        a.auxiliaries = p_aux * dt * (n - k0);
        a.battery_losses = batt_loss_j;
        auto& t = o.result.totals;
        t.fuel_kg = fuel_kg;
        t.nox_kg = nox_kg;
        t.distance_m = this->cycle_.distance();
        t.duration_s = this->cycle_.duration();
        t.required_energy_j = this->required_energy_;
        t.not_supplied_j = traction_short_j;
        t.final_soc = st.battery.soc;
        t.final_engine_temperature_k = st.engine_temperature;
        this->finish(a, t, scratch, st);
        finish_totals(t, e.density_kg_per_m3, detail::co2_per_litre(e.fuel_type));
        if (this->car_.plug_in && t.distance_km > 0)  // Eq. 4.4: net battery energy from the grid
            t.co2_wtw_g_per_km += std::max(batt_chem_j, 0.0) / 3.6e6 * 400.0 / (0.93 * t.distance_km);
    }
    o.noise_dose_s = noise_s;
    auto& ev = o.evaluation;
    const double required = this->required_energy_;
    ev.fuel_kg = fuel_kg;
    ev.nox_kg = nox_kg;
    ev.final_soc = st.battery.soc;
    ev.not_supplied_share = required > 0 ? traction_short_j / required : 0.0;
    ev.saturated_j = saturated;
    ev.objective = this->options_.objective.value(fuel_kg, nox_kg, ev.not_supplied_share, terminal_cost(st.battery.soc), noise_s);
    return o;
}

}  // namespace hev
