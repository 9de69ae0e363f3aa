// Real-time strategies of the parallel hybrid: the loss terms of TLM by hand, the argmin over
// candidates, TLST's rules, ECMS's monotone SOC response, plug-in charge depleting, energy
// closure, parameter files, calibration and on-road recalibration.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <map>

#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/strategies/candidates.hpp"
#include "hev/optim/benchmark.hpp"
#include "hev/strategies/calibration.hpp"
#include "hev/strategies/recalibration.hpp"
#include "hev/strategies/strategy.hpp"
#include "hybrid_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
using Recorder = test::Recorder<ParallelLaw, ParallelProblem, ParallelNow>;
using Constant = test::Constant<ParallelLaw, ParallelProblem, ParallelNow>;
using test::nedc;
using test::options;
ParallelCar car(const std::string& name = "parallel-ci") { return test::parallel_car(name); }
const ParallelProblem& hot_nedc() {
    static const ParallelProblem p(car(), nedc(), options(true, true));
    return p;
}

}  // namespace

TEST_CASE("SocCost: zero between the inner knots, linear weight and shift outside (SPEC §6.2)") {
    const SocCost c = SocCost::around(0.6);
    CHECK(c.bottom == Approx(0.50));
    CHECK(c.top == Approx(0.70));
    CHECK(c.weight(0.60) == 0.0);
    CHECK(c.loss(0.61, 5000) == 0.0);
    CHECK(c.weight(0.54) == Approx(0.5));
    CHECK(c.shift(0.54) == Approx(-7500));
    CHECK(c.loss(0.54, 1000) == Approx(0.5 * 8500));      // pulls towards charging
    CHECK(c.weight(0.66) == Approx(0.5));
    CHECK(c.loss(0.66, 0) == Approx(0.5 * 7500));         // pulls towards discharging
    CHECK(c.weight(0.46) == Approx(1.5));                 // rises on beyond the bottom knot
    CHECK(c.shift(0.46) == Approx(-15000));               // the shift holds there
    SocCost bad = c;
    bad.high = 0.57;
    CHECK_THROWS_WITH_AS(bad.check(), doctest::Contains("soc_high"), InputError);
}

TEST_CASE("TLM loss terms by hand (Eq. 3.17a-3.22)") {
    const auto& p = hot_nedc();
    int k = 0;
    while (p.demand()[k].kind != ParallelProblem::Kind::traction || !p.demand()[k].engine_allowed) ++k;
    const auto& e = p.car().drivetrain.engine;
    ParallelNow now;
    now.k = k;
    now.soc = 0.54;
    now.engine_temperature = 0.5 * (e.warmup.cold_temperature_k + e.warmup.warm_temperature_k);
    ParallelCandidate c;
    c.engine_on = true;
    c.fuel = 1.0e-3;
    c.nox = 2.0e-5;
    c.p_ice = 15000;
    c.p_em = -5000;
    c.p_el = -4600;
    c.p_batt = -4350;
    c.p_chem = -4200;
    TlmParams t;
    t.c1 = 1.3, t.c2 = 0.7, t.c3 = 1.1, t.c4 = 0.9, t.c5 = 0.4;
    t.soc = SocCost::around(0.6);
    const double q = e.lhv_j_per_kg;
    const double l_soc = 0.5 * std::abs(-4350 + 7500);
    const double l_el = 400 + 150;
    const double l_th = 0.25 * -4350;
    SUBCASE("TOT") {
        const double expect = 1.3 * (q * 1e-3 - 15000) + 0.7 * l_th + 1.1 * l_el + 0.9 * l_soc + 0.4 * (220e6 * 2e-5 - 15000);
        CHECK(TlmParallel(t).loss(p, now, c) == Approx(expect).epsilon(1e-12));
    }
    SUBCASE("REC") {
        t.basis = LossBasis::recoverable;
        const auto& best = p.best_points(now.k);
        const double expect = 1.3 * (best.best_efficiency * q * 1e-3 - 15000) + 0.7 * l_th + 1.1 * l_el + 0.9 * l_soc +
                              0.4 * (best.best_power_per_nox * 2e-5 - 15000);
        CHECK(TlmParallel(t).loss(p, now, c) == Approx(expect).epsilon(1e-12));
        // Q_NOx scales REC's price of NOx too (3.22b: ε_NOx,max stated in Q_NOx,ref)
        t.q_nox = 2 * q_nox_reference;
        CHECK(TlmParallel(t).loss(p, now, c) == Approx(expect + 0.4 * best.best_power_per_nox * 2e-5).epsilon(1e-12));
        CHECK(best.best_efficiency > 0.3);
        CHECK(best.best_efficiency < 0.45);
    }
}

TEST_CASE("candidate() is what the kernel applies") {
    for (const bool hot : {true, false}) {
        const ParallelProblem p(car(), nedc(), options(hot));
        for (const double u : {-6000.0, 0.0, 4000.0}) {
            Constant law(u);
            Recorder rec(&law);
            History h;
            p.simulate_law(rec, h);
            REQUIRE(rec.seen.size() > 300);
            for (const auto& [k, now] : rec.seen) {
                const auto c = p.candidate(now, u);
                const auto i = static_cast<std::size_t>(k);
                CHECK(c.p_em == h.machine_power_w[i]);
                CHECK(c.fuel == h.fuel_rate_kg_s[i]);
                CHECK(c.p_batt == h.battery_power_w[i]);
                CHECK(c.engine_on == (h.engine_mode[i] != 0));
            }
        }
    }
}

TEST_CASE("TLM chooses the least loss among its candidates, engine-off included") {
    const auto& p = hot_nedc();
    for (const auto basis : {LossBasis::total, LossBasis::recoverable}) {
        TlmParams t;
        t.basis = basis;
        t.soc = SocCost::around(p.soc_target());
        TlmParallel tlm(t);
        Recorder rec(&tlm);
        p.evaluate_law(rec);
        int electric = 0;
        for (const auto& [k, now] : rec.seen) {
            const double best = tlm.loss(p, now, p.candidate(now, rec.chosen[k]));
            CHECK(best <= tlm.loss(p, now, p.candidate(now, now.p_need)));
            for (int i = 0; i < t.candidates; ++i)
                CHECK(best <= tlm.loss(p, now, p.candidate(now, parallel_candidate_power(p, k, i, t.candidates))));
            electric += !p.candidate(now, rec.chosen[k]).engine_on;
        }
        CHECK(electric > 0);
    }
}

TEST_CASE("TLST: electric below c1, Eq. 3.27 load shift capped at the optimal line") {
    const auto& p = hot_nedc();
    TlstParams t;
    t.c1 = 6000;
    t.c2 = 2e5;
    TlstParallel law(t, p, 0.6);
    int k = 0;
    while (p.demand()[k].kind != ParallelProblem::Kind::traction || p.demand()[k].v < 10) ++k;
    const auto& s = p.demand()[k];
    ParallelNow now;
    now.k = k;
    now.soc = 0.6;
    now.p_need = 3000;
    CHECK(law.control(p, now) == 3000);  // electric
    now.p_need = 12000;
    const double kinetic = 0.6 * 0.5 * p.car().drivetrain.body.equivalent_mass() / p.car().battery.nominal_energy_j();
    const double target = 0.6 - kinetic * s.v * s.v;
    now.soc = target + 0.01;  // above: the machine assists by c2·0.01
    CHECK(law.control(p, now) == Approx(2000));
    now.soc = target - 0.5;   // far below: charging, capped at the optimal line
    CHECK(law.control(p, now) == Approx(12000 - std::max(12000.0, p.best_points(k).best_power)));
}

TEST_CASE("ECMS: a higher equivalence factor saves the battery, and shooting meets the target") {
    const auto& p = hot_nedc();
    auto params = StrategyParams::defaults(StrategyKind::ecms, p);
    double last = 0;
    for (const double s : {1.5, 2.2, 2.9, 3.6}) {
        params.set("s", s);
        const double soc = evaluate_strategy(p, params).final_soc;
        CHECK(soc >= last);
        last = soc;
    }
    const auto shot = shoot_soc(p, params, 1.0, 5.0);
    CHECK(shot.converged);
    CHECK(std::abs(shot.evaluation.final_soc - p.soc_target()) <= 1e-3);
}

TEST_CASE("ECMS with a cold engine: a constant s jumps over the target, the SOC feedback makes the shot meet it") {
    const ParallelProblem p(car(), nedc(), options(false));
    auto params = StrategyParams::defaults(StrategyKind::ecms, p);
    const auto final_soc = [&](double s, double feedback) {
        params.set("s", s);
        params.ecms.soc_feedback = feedback;
        return evaluate_strategy(p, params).final_soc;
    };
    // s held constant: one engine-on decision flips within 1e-8 of s, the engine's temperature
    // follows and the flip repeats over tens of steps, so the final SOC jumps by 0.1.
    const double jump_at = 2.9380954735;
    CHECK(final_soc(jump_at + 1e-8, 0) - final_soc(jump_at - 1e-8, 0) > 0.05);
    const double g = EcmsParams{}.soc_feedback;
    CHECK(g > 0);
    // Near the target the feedback's final SOC moves with s in steps far smaller than the jump.
    const auto widest_step = [&](double feedback, double from, double to) {
        double last = final_soc(from, feedback), widest = 0;
        for (int i = 1; i <= 40; ++i) {
            const double soc = final_soc(from + (to - from) * i / 40, feedback);
            widest = std::max(widest, std::abs(soc - last));
            last = soc;
        }
        return widest;
    };
    CHECK(widest_step(0, 2.8, 3.1) > 0.05);   // around the constant s's jump: 0.15
    CHECK(widest_step(g, 2.1, 2.4) < 0.005);  // around the shot's s (2.24): 0.0026
    params.ecms.soc_feedback = g;
    const auto shot = shoot_soc(p, params, 0.5, 5.0);
    CHECK(shot.converged);
    CHECK(std::abs(shot.evaluation.final_soc - p.soc_target()) <= 1e-3);
    CHECK(adaptive_ecms_defaults().soc_feedback == 0);  // A-ECMS's PI law steers alone
}

TEST_CASE("ECMS's factor: s·(1 + g·(SOC_target − SOC)), and A-ECMS's PI law beside it") {
    EcmsParams e;
    e.s = 2.0;
    e.soc_feedback = 3.0;
    EquivalenceFactor f(e, 0.6, 1500, 1e6);
    CHECK(f.at(0, 0.55, 0, 1) == Approx(2.0 * (1 + 3.0 * 0.05)));
    CHECK(f.at(1, 0.62, 10, 1) == Approx(2.0 * (1 - 3.0 * 0.02)));  // no kinetic credit in ECMS's own term
    EcmsParams a = adaptive_ecms_defaults();
    EquivalenceFactor pi(a, 0.6, 0, 1e6);  // no kinetic term: SOC* = target
    CHECK(pi.at(0, 0.58, 0, 1) == Approx(a.s + a.kp * 0.02));
}

TEST_CASE("every strategy closes the energy audit and sustains the charge roughly") {
    for (const bool hot : {true, false}) {
        const ParallelProblem p(car(), nedc(), options(hot));
        for (const auto kind : {StrategyKind::tlm_tot, StrategyKind::tlm_rec, StrategyKind::tlst, StrategyKind::ecms,
                                StrategyKind::aecms}) {
            CAPTURE(to_string(kind));
            History h;
            Evaluation ev;
            const auto r = simulate_strategy(p, StrategyParams::defaults(kind, p), h, &ev);
            CHECK(r.audit.closure_rel() < 1e-9);
            CHECK(ev.not_supplied_share < 1e-3);
            CHECK(ev.fuel_kg > 0);
            CHECK(std::abs(ev.final_soc - 0.6) < 0.35);
        }
    }
}

TEST_CASE("plug-in: charge depleting drives electrically until SOC_CS,start, then sustains it") {
    const ParallelProblem p(car("parallel-ci-plugin"), nedc(), options(true));
    auto params = StrategyParams::defaults(StrategyKind::ecms, p);
    params.cs_start_soc = 0.55;
    params.set("s", 2.6);
    History h;
    simulate_strategy(p, params, h);
    bool sustaining = false;
    int forced = 0, depleting_on = 0;
    for (int k = 0; k < p.steps(); ++k) {
        const auto i = static_cast<std::size_t>(k);
        if (h.soc[i] <= 0.55) sustaining = true;
        const auto& s = p.demand()[i];
        if (!sustaining && h.engine_mode[i] != 0) {
            ++depleting_on;
            forced += !s.hi_is_demand;  // the demand was beyond the machine: the engine had to help
        }
    }
    CHECK(sustaining);
    CHECK(depleting_on == forced);
    CHECK(h.soc.back() == Approx(0.55).epsilon(0.06));
    CHECK(h.soc.back() < 0.75 - 0.1);

    // Hybrid charge depleting: the same law runs the engine in the depleting phase too, so the
    // depletion is slower than driving electrically.
    params.hybrid_depleting = true;
    params.set("s", 3.5);  // battery energy dear: ECMS runs the engine where it pays
    History hh;
    simulate_strategy(p, params, hh);
    int on = 0;
    for (std::size_t i = 0; i < hh.soc.size() && hh.soc[i] > 0.55; ++i) on += hh.engine_mode[i] != 0;
    CHECK(on > depleting_on);
    const auto file = test::temp_dir() / "plugin.json";
    params.save(file);
    CHECK(StrategyParams::load(file).hybrid_depleting);
}

TEST_CASE("parameter files: round trip and clear errors") {
    const auto& p = hot_nedc();
    auto params = StrategyParams::defaults(StrategyKind::tlm_rec, p);
    params.set("c1", 1.7);
    const auto file = test::temp_dir() / "tlm.json";
    params.save(file);
    const auto back = StrategyParams::load(file);
    CHECK(back.kind == StrategyKind::tlm_rec);
    for (const auto& n : params.names()) CHECK(back.get(n) == params.get(n));
    auto edit = [&](const std::string& name, const std::function<void(nlohmann::json&)>& f) {
        return test::mutate(file, name, f);
    };
    CHECK_THROWS_WITH_AS(StrategyParams::load(edit("missing.json", [](auto& j) { j["parameters"].erase("c4"); })),
                         doctest::Contains("c4"), InputError);
    CHECK_THROWS_WITH_AS(StrategyParams::load(edit("extra.json", [](auto& j) { j["parameters"]["c9"] = 1; })),
                         doctest::Contains("c9"), InputError);
    CHECK_THROWS_WITH_AS(StrategyParams::load(edit("knots.json", [](auto& j) { j["parameters"]["soc_low"] = 0.65; })),
                         doctest::Contains("soc_high"), InputError);
    CHECK_THROWS_WITH_AS(StrategyParams::load(edit("kind.json", [](auto& j) { j["strategy"] = "mpc"; })),
                         doctest::Contains("strategy"), InputError);
    CHECK_THROWS_WITH_AS(StrategyParams::load(edit("arch.json", [](auto& j) { j["architecture"] = "conventional"; })),
                         doctest::Contains("architecture"), InputError);
    const auto nan = test::write_file("nan.json", "{\"format\": \"hevcpp-strategy\", \"format_version\": 1, "
                                                  "\"strategy\": \"ecms\", \"architecture\": \"parallel\", "
                                                  "\"parameters\": {\"s\": NaN}}");
    CHECK_THROWS_WITH_AS(StrategyParams::load(nan), doctest::Contains("nan.json"), InputError);
    CHECK_THROWS_AS(params.set("s", 1.0), InputError);  // not a TLM parameter
    CHECK_THROWS_AS(params.set("c1", std::nan("")), InputError);
}

TEST_CASE("calibration: the GA over a strategy's parameters, then the SOC shot") {
    const auto& p = hot_nedc();
    const auto base = StrategyParams::defaults(StrategyKind::tlm_tot, p);
    const Calibration cal(p, base, Calibration::default_parameters(StrategyKind::tlm_tot, p));
    CHECK(cal.dimension() >= 4);
    const auto x0 = cal.vector(base);
    const double j0 = cal.evaluate(x0).objective;
    optim::GaSettings s;
    s.population = 16;
    s.generations = 10;
    s.stall_generations = 0;
    s.seed = 3;
    const optim::GeneticAlgorithm ga(s, cal.lower_bounds(), cal.upper_bounds());
    const std::vector<double> seeds = x0;
    const auto r = ga.run(optim::objective_of(cal), seeds);
    CHECK(r.best_fitness <= j0);
    const auto shot = shoot_soc(p, cal.params(r.best), 0.1, 3.0);
    CHECK(std::abs(shot.evaluation.final_soc - p.soc_target()) <= 5e-3);
    CHECK_THROWS_WITH_AS(Calibration(p, base, {{"s", 1, 2}}), doctest::Contains("s"), InputError);
    CHECK_THROWS_WITH_AS(Calibration(p, base, {{"c1", 2, 1}}), doctest::Contains("c1"), InputError);
}

TEST_CASE("on-road recalibration brings the final SOC of an achieved cycle nearer its target") {
    const auto& ref = hot_nedc();
    auto params = shoot_soc(ref, StrategyParams::defaults(StrategyKind::ecms, ref), 1.0, 5.0).params;
    for (const std::uint64_t seed : {1u, 3u}) {
        const ParallelProblem achieved(ref.car(), achieved_cycle(ref.cycle(), {seed}), ref.options());
        RecalibrationSettings rs;
        rs.lower = 1.0;
        rs.upper = 5.0;
        const auto r = recalibrate_on_road(ref, achieved, params, rs);
        CHECK(r.coefficient.size() >= 100);
        CHECK(std::abs(r.with.final_soc - 0.6) < std::abs(r.without.final_soc - 0.6));
        CHECK(std::abs(r.with.final_soc - 0.6) < 0.015);
    }
}
