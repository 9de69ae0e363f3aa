// Real-time strategies of the series hybrid: candidate() against the kernel, the TLM loss terms
// by hand and its argmin, engine-off at a high SOC, TLST's rules, ECMS's monotone SOC response,
// energy closure, the architecture check, plug-in charge depleting and a small calibration; the
// workflows' hybrid problem of a vehicle file and control_genes on both topologies.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <variant>

#include "hev/io/vehicle.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/strategies/candidates.hpp"
#include "hev/optim/benchmark.hpp"
#include "hev/strategies/calibration.hpp"
#include "hev/strategies/strategy.hpp"
#include "hev/units.hpp"
#include "hev/workflows.hpp"
#include "hybrid_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
using Recorder = test::Recorder<SeriesLaw, SeriesProblem, SeriesNow>;
using Constant = test::Constant<SeriesLaw, SeriesProblem, SeriesNow>;
using test::nedc;
using test::options;
const SeriesCar& car(const std::string& name = "series-ci") { return test::series_car(name); }
std::shared_ptr<const OopCube> cube(const SeriesCar& c) { return test::fuel_cube(c); }
SeriesProblem problem(bool hot, bool quasi_static = false, const std::string& name = "series-ci") {
    return SeriesProblem(car(name), nedc(), options(hot, quasi_static), cube(car(name)));
}
const SeriesProblem& hot_nedc() {
    static const SeriesProblem p = problem(true, true);
    return p;
}
const std::vector<StrategyKind> kAll{StrategyKind::tlm_tot, StrategyKind::tlm_rec, StrategyKind::tlst, StrategyKind::ecms,
                                     StrategyKind::aecms};

}  // namespace

TEST_CASE("candidate() is what the kernel applies, starts, curtailment and clamping included") {
    for (const int mode : {0, 1, 2}) {  // cold, hot, quasi-static
        CAPTURE(mode);
        const auto p = problem(mode > 0, mode == 2);
        for (const double w : {0.0, units::rpm_to_rad_s(1500), units::rpm_to_rad_s(2800), p.max_engine_speed() + 50}) {
            CAPTURE(w);
            Constant law(w);
            Recorder rec(&law);
            History h;
            Evaluation ev;
            const auto r = p.simulate_law(rec, h, &ev);
            REQUIRE(rec.seen.size() == static_cast<std::size_t>(p.steps()));
            CHECK(r.audit.closure_rel() < 1e-9);
            if (w > units::rpm_to_rad_s(2000)) CHECK(ev.saturated_j > 0);  // the charge limit curtails the generator
            for (const auto& [k, now] : rec.seen) {
                const auto c = p.candidate(now, w);
                const auto i = static_cast<std::size_t>(k);
                CHECK(c.engine_on == (h.engine_mode[i] != 0));
                CHECK(c.w == h.engine_speed_rad_s[i]);
                CHECK(c.p_ice == h.engine_torque_nm[i] * h.engine_speed_rad_s[i]);
                CHECK(c.fuel == h.fuel_rate_kg_s[i]);
                CHECK(c.nox == h.nox_rate_kg_s[i]);
                CHECK(c.p_batt == h.battery_power_w[i]);
                CHECK(now.p_traction == h.machine_electric_power_w[i]);
                CHECK(now.p_bus == Approx(now.p_traction + p.car().auxiliary_power));
                // the bus balance (Eq. 3.15) of the candidate itself
                CHECK(c.p_batt + c.not_supplied == Approx(now.p_bus - c.p_gen).epsilon(1e-12).scale(1e3));
            }
        }
    }
}

TEST_CASE("TLM loss terms by hand (Eq. 3.17b, 3.20, 3.23-3.25)") {
    const auto& p = hot_nedc();
    const auto& e = p.car().engine;
    SeriesNow now;
    now.k = 100;
    now.soc = 0.54;
    now.engine_temperature = 0.5 * (e.warmup.cold_temperature_k + e.warmup.warm_temperature_k);
    SeriesCandidate c;
    c.engine_on = true;
    c.fuel = 1.0e-3;
    c.nox = 2.0e-5;
    c.p_ice = 15000;
    c.p_gen = 13500;
    c.p_inertia = 400;
    c.p_batt = -4350;
    c.p_chem = -4200;
    TlmParams t;
    t.c1 = 1.3, t.c2 = 0.7, t.c3 = 1.1, t.c4 = 0.9, t.c5 = 0.4;
    t.soc = SocCost::around(0.6);
    const double q = e.lhv_j_per_kg, out = 13500 + 400;
    const double l_soc = 0.5 * std::abs(-4350 + 7500);
    const double l_batt = 150;
    const double l_th = 0.25 * -4350;
    const auto& line = p.line_best();
    SUBCASE("TOT") {
        const double expect = 1.3 * (q * 1e-3 - out) + 0.7 * l_th + 1.1 * l_batt + 0.9 * l_soc + 0.4 * (220e6 * 2e-5 - out);
        CHECK(TlmSeries(t).loss(p, now, c) == Approx(expect).epsilon(1e-12));
    }
    SUBCASE("REC") {
        t.basis = LossBasis::recoverable;
        const double expect = 1.3 * (line.best_efficiency * q * 1e-3 - out) + 0.7 * l_th + 1.1 * l_batt + 0.9 * l_soc +
                              0.4 * (line.best_power_per_nox * 2e-5 - out);
        CHECK(TlmSeries(t).loss(p, now, c) == Approx(expect).epsilon(1e-12));
        // Q_NOx scales REC's price of NOx too (3.25b: ε_NOx&EM2,max stated in Q_NOx,ref)
        t.q_nox = 0.5 * q_nox_reference;
        CHECK(TlmSeries(t).loss(p, now, c) == Approx(expect - 0.4 * 0.5 * line.best_power_per_nox * 2e-5).epsilon(1e-12));
        // the whole map's best system point (thesis: ≈ 34.8 % near 2050 rpm, 36 kW)
        CHECK(line.best_efficiency == Approx(p.oop().best_point().system_efficiency).epsilon(1e-12));
        CHECK(line.best_efficiency > 0.30);
        CHECK(line.best_efficiency < 0.40);
    }
    SUBCASE("engine off: no engine or NOx loss") {
        c.engine_on = false;
        const double expect = 0.7 * l_th + 1.1 * l_batt + 0.9 * l_soc;
        CHECK(TlmSeries(t).loss(p, now, c) == Approx(expect).epsilon(1e-12));
    }
}

TEST_CASE("TLM chooses the least loss among its candidates, engine-off included") {
    for (const bool qs : {true, false}) {
        const auto p = problem(true, qs);
        for (const auto basis : {LossBasis::total, LossBasis::recoverable}) {
            TlmParams t;
            t.basis = basis;
            t.soc = SocCost::around(p.soc_target());
            t.candidates = 21;
            TlmSeries tlm(t);
            Recorder rec(&tlm);
            p.evaluate_law(rec);
            int off = 0, on = 0;
            for (const auto& [k, now] : rec.seen) {
                const double chosen = rec.chosen[k];
                const double best = tlm.loss(p, now, p.candidate(now, chosen));
                double least = tlm.loss(p, now, p.candidate(now, 0.0));
                for (int i = 0; i < t.candidates; ++i)
                    least = std::min(least, tlm.loss(p, now, p.candidate(now, series_candidate_speed(p, i, t.candidates))));
                CHECK(best == least);
                (p.candidate(now, chosen).engine_on ? on : off) += 1;
            }
            CHECK(off > 0);
            CHECK(on > 0);
        }
    }
    CHECK(series_candidate_speed(hot_nedc(), 0, 5) == hot_nedc().idle_speed());
    CHECK(series_candidate_speed(hot_nedc(), 4, 5) == Approx(hot_nedc().max_engine_speed()));
}

TEST_CASE("engine off at a high SOC and a low demand") {
    const auto& p = hot_nedc();
    Constant off(0.0);
    Recorder rec(&off);
    p.evaluate_law(rec);
    int checked = 0;
    for (auto [k, now] : rec.seen) {
        if (now.p_bus > 3000 || now.p_bus < 0) continue;
        now.soc = 0.68;
        for (const auto kind : kAll) {
            CAPTURE(to_string(kind));
            auto law = make_law(StrategyParams::defaults(kind, p), p);
            CHECK(law->control(p, now) == 0.0);
        }
        if (++checked == 40) break;
    }
    CHECK(checked == 40);
}

TEST_CASE("TLST: generator off below c1, Eq. 3.30a on the optimal line, off for P_gen <= 0") {
    const auto& p = hot_nedc();
    TlstParams t;
    t.c1 = 10000;
    t.c2 = 4e5;
    t.c3 = 0.5;
    TlstSeries law(t, p, 0.6);
    int k = 0;
    while (p.demand()[static_cast<std::size_t>(k)].v < 10) ++k;
    const double v = p.demand()[static_cast<std::size_t>(k)].v;
    Constant off(0.0);
    Recorder rec(&off);
    p.evaluate_law(rec);
    SeriesNow now = rec.seen.at(k);
    now.soc = 0.6;
    now.p_bus = 9000;
    CHECK(law.control(p, now) == 0.0);  // below c1: electric
    now.p_bus = 20000;
    const double kinetic = 0.6 * 0.5 * p.car().body.equivalent_mass() / p.car().battery.nominal_energy_j();
    const double target = 0.6 - kinetic * v * v;
    const double p_best = p.line_best().best_power;
    CHECK(p_best == Approx(p.oop().best_point().electric_power));
    now.soc = target - 0.01;  // below SOC*: c2·0.01 more
    const double p_gen = 20000 + 0.5 * (p_best - 20000) + 4e5 * 0.01;
    const double w = law.control(p, now);
    CHECK(w == Approx(p.line_speed(p_gen)).epsilon(1e-12));
    CHECK(w > p.idle_speed());
    // On the line (hot, dω/dt = 0 in the quasi-static model) the pair delivers about that power.
    CHECK(p.candidate(now, w).p_gen == Approx(p_gen).epsilon(0.02));
    now.soc = target + 0.5;  // far above: P_gen ≤ 0, the engine stops
    CHECK(law.control(p, now) == 0.0);
}

TEST_CASE("ECMS: the final SOC rises with s, and shooting meets the target") {
    const auto& p = hot_nedc();
    auto params = StrategyParams::defaults(StrategyKind::ecms, p);
    CHECK(params.ecms.s == Approx(1.0 / p.line_best().best_efficiency));
    double last = 0;
    for (const double s : {2.0, 2.6, 2.85, 2.9, 2.95, 3.0, 3.5}) {
        params.set("s", s);
        const double soc = evaluate_strategy(p, params).final_soc;
        CHECK(soc >= last);
        last = soc;
    }
    const auto lim = Calibration::default_parameters(StrategyKind::ecms, p).front();
    const auto shot = shoot_soc(p, params, lim.lower, lim.upper);
    CHECK(std::abs(shot.evaluation.final_soc - p.soc_target()) <= 2e-3);
}

TEST_CASE("every strategy closes the energy audit on NEDC, hot and cold, and sustains the charge roughly") {
    for (const bool hot : {true, false}) {
        const auto p = problem(hot);
        for (const auto kind : kAll) {
            CAPTURE(hot);
            CAPTURE(to_string(kind));
            History h;
            Evaluation ev;
            const auto r = simulate_strategy(p, StrategyParams::defaults(kind, p), h, &ev);
            CHECK(r.audit.closure_rel() < 1e-9);
            CHECK(ev.not_supplied_share < 1e-3);
            CHECK(ev.fuel_kg > 0);
            CHECK(std::abs(ev.final_soc - 0.6) < 0.35);
            CHECK(ev.objective == Approx(evaluate_strategy(p, StrategyParams::defaults(kind, p)).objective));
        }
    }
}

TEST_CASE("parameters steer one architecture: the other is refused, and files keep it") {
    data::set_root(test::source(""));
    const ParallelProblem par(io::load_parallel_car(data::vehicle_path("parallel-ci")), nedc(), options(true, true));
    const auto& ser = hot_nedc();
    for (const auto kind : kAll) {
        const auto sp = StrategyParams::defaults(kind, ser);
        const auto pp = StrategyParams::defaults(kind, par);
        CHECK(sp.architecture == Architecture::series);
        CHECK(pp.architecture == Architecture::parallel);
        CHECK_THROWS_WITH_AS(make_law(pp, ser), doctest::Contains("steer a parallel hybrid, the vehicle is series"),
                             InputError);
        CHECK_THROWS_WITH_AS(make_law(sp, par), doctest::Contains("steer a series hybrid, the vehicle is parallel"),
                             InputError);
        CHECK_THROWS_WITH_AS(evaluate_strategy(ser, pp), doctest::Contains("architecture"), InputError);
        CHECK_THROWS_AS(Calibration(ser, pp, {{soc_parameter(kind), 0.1, 1.0}}), InputError);
    }
    auto params = StrategyParams::defaults(StrategyKind::tlst, ser);
    params.set("c1", 12345);
    const auto file = test::temp_dir() / "series-tlst.json";
    params.save(file);
    const auto back = StrategyParams::load(file);
    CHECK(back.architecture == Architecture::series);
    CHECK(back.get("c1") == 12345);
    CHECK_THROWS_WITH_AS(
        StrategyParams::load(test::mutate(file, "series-bad.json", [](auto& j) { j["architecture"] = "conventional"; })),
        doctest::Contains("architecture"), InputError);
    CHECK(soc_parameter(StrategyKind::tlm_tot, Architecture::series) == "c1");
    CHECK(soc_parameter(StrategyKind::tlm_rec, Architecture::series) == "soc_low");
    CHECK(soc_parameter(StrategyKind::tlm_rec) == "c1");
}

TEST_CASE("plug-in: charge depleting drives electrically until SOC_CS,start, then sustains it") {
    const SeriesProblem p(car("series-ci-plugin"), nedc(), options(true), cube(car("series-ci-plugin")));
    auto params = StrategyParams::defaults(StrategyKind::aecms, p);
    params.cs_start_soc = 0.55;
    auto law = make_law(params, p);
    Recorder rec(law.get());
    History h;
    const auto r = p.simulate_law(rec, h);
    CHECK(r.audit.closure_rel() < 1e-9);
    bool sustaining = false;
    int depleting = 0, depleting_on = 0, forced = 0;
    for (const auto& [k, now] : rec.seen) {
        if (now.soc <= 0.55) sustaining = true;
        if (sustaining) continue;
        ++depleting;
        if (rec.chosen[k] > 0) {
            ++depleting_on;
            forced += now.p_bus > now.battery.discharge;  // only where the battery cannot give the bus its demand
        }
    }
    CHECK(sustaining);
    CHECK(depleting > 100);
    CHECK(depleting_on == forced);
    CHECK(h.soc.back() == Approx(0.55).epsilon(0.03));
    auto* cd = dynamic_cast<SeriesChargeDepleting*>(law.get());
    REQUIRE(cd != nullptr);
    CHECK(cd->sustaining());
}

TEST_CASE("calibration: the GA over a series strategy's parameters, then the SOC shot") {
    const auto& p = hot_nedc();
    for (const auto kind : {StrategyKind::tlm_rec, StrategyKind::tlst}) {
        CAPTURE(to_string(kind));
        const auto base = StrategyParams::defaults(kind, p);
        const Calibration cal(p, base, Calibration::default_parameters(kind, p));
        const auto x0 = cal.vector(base);
        optim::GaSettings s;
        s.population = 16;
        s.generations = 8;
        s.stall_generations = 0;
        s.seed = 3;
        const optim::GeneticAlgorithm ga(s, cal.lower_bounds(), cal.upper_bounds());
        const auto r = ga.run(optim::objective_of(cal), x0);
        CHECK(r.best_fitness <= cal.evaluate(x0).objective);
        const std::string name = soc_parameter(kind, Architecture::series);
        const auto& f = cal.parameters();
        const auto it = std::find_if(f.begin(), f.end(), [&](const auto& q) { return q.name == name; });
        REQUIRE(it != f.end());
        const auto shot = shoot_soc(p, cal.params(r.best), it->lower, it->upper);
        CHECK(std::abs(shot.evaluation.final_soc - p.soc_target()) <= 5e-3);
    }
}

TEST_CASE("workflows: a vehicle file's hybrid problem of its architecture; control_genes reads each topology's control") {
    data::set_root(test::source(""));
    const Cycle cycle = nedc();
    const HybridOptions o = options(true);
    const auto parallel = load_hybrid_problem(data::vehicle_path("parallel-ci"), cycle, o, "the test");
    const auto series = load_hybrid_problem(data::vehicle_path("series-ci"), cycle, o, "the test");
    REQUIRE(std::holds_alternative<ParallelProblem>(parallel));
    REQUIRE(std::holds_alternative<SeriesProblem>(series));
    const auto& pp = std::get<ParallelProblem>(parallel);
    const auto& sp = std::get<SeriesProblem>(series);
    CHECK(architecture_of(pp) == Architecture::parallel);
    CHECK(architecture_of(sp) == Architecture::series);
    CHECK(vehicle_name(pp) == "parallel-ci");
    CHECK(vehicle_name(sp) == "series-ci");
    CHECK_THROWS_WITH_AS(load_hybrid_problem(data::vehicle_path("conventional-ci"), cycle, o, "the test"),
                         doctest::Contains("architecture: the test needs a hybrid"), InputError);

    // One step per gene: each gene is its step's applied control, P_EM or the engine speed.
    const auto steps_checked = [](const auto& problem, std::vector<double> History::*column) {
        History h;
        problem.simulate_rule({}, h);
        const auto genes = control_genes(problem, h);
        REQUIRE(static_cast<int>(genes.size()) == problem.dimension());
        int checked = 0;
        for (int k = 0; k < problem.steps(); ++k) {
            const int g = problem.genome().gene(k);
            if (g < 0) continue;
            CHECK(genes[static_cast<std::size_t>(g)] == (h.*column)[static_cast<std::size_t>(k)]);
            ++checked;
        }
        return checked;
    };
    CHECK(steps_checked(pp, &History::machine_power_w) > 100);
    CHECK(steps_checked(sp, &History::engine_speed_rad_s) == sp.steps());
}
