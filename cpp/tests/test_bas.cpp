// BAS mild hybrid: the preset, Eq. 4.8 by hand (belt losses), the restart through the machine,
// regeneration (driveability limit and pedal share), no electric-only driving, combustion noise
// and its objective term, the energy audit for any control, the default rule, and bad input.
#include <doctest/doctest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <random>

#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/io/vehicle.hpp"
#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/strategies/bas_laws.hpp"
#include "hev/strategies/strategy.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;
using nlohmann::json;

namespace {
BasCar car(const std::string& name = "bas-ci") {
    data::set_root(test::source(""));
    return io::load_bas_car(data::vehicle_path(name));
}
Cycle nedc() { return Cycle::load(test::source("cycles/nedc.csv")); }
Cycle constant(double kmh, int samples) {
    std::vector<double> v(static_cast<std::size_t>(samples), kmh / 3.6);
    return Cycle::from_speeds("constant", 1.0, v);
}
HybridOptions hot() {
    HybridOptions o;
    o.sim.hot_start = true;
    return o;
}
std::vector<double> random_controls(const BasProblem& p, unsigned seed) {
    std::mt19937 g(seed);
    std::vector<double> u(static_cast<std::size_t>(p.dimension()));
    for (std::size_t i = 0; i < u.size(); ++i)
        u[i] = std::uniform_real_distribution<double>(p.lower_bounds()[i], p.upper_bounds()[i])(g);
    return u;
}
/// The machine's losses from a history: its own |P_el − P_EM| and the belt's.
struct Losses {
    double machine = 0, belt = 0;
};
Losses losses(const History& h, double eps_belt, double dt) {
    Losses l;
    for (std::size_t i = 0; i < h.machine_power_w.size(); ++i) {
        const double p = h.machine_power_w[i];
        l.machine += std::abs(h.machine_electric_power_w[i] - p) * dt;
        l.belt += (p >= 0 ? p * (1 - eps_belt) : -p * (1 / eps_belt - 1)) * dt;
    }
    return l;
}
}  // namespace

TEST_CASE("the bas-ci preset: belt, machine, battery and both braking tables") {
    const auto c = car();
    CHECK(c.belt_ratio == 2.6);
    CHECK(c.belt_efficiency == 0.95);
    CHECK(c.machine.rated_power() == Approx(15000).epsilon(0.01));
    CHECK(c.battery.nominal_energy_j() / 3.6e6 == Approx(0.78).epsilon(0.01));
    REQUIRE(c.release_braking_torque.size() == 6);
    CHECK(c.release_braking_torque[2](units::rpm_to_rad_s(2000)) == Approx(38));
    CHECK(c.release_braking_torque[0](units::rpm_to_rad_s(850)) == 0.0);  // faded out at idle: never stalls
    CHECK(c.brake_share(0.1, 50 / 3.6) == Approx(0.9));
    CHECK(c.brake_share(1.0, 50 / 3.6) == Approx(0.15));
    CHECK(c.max_braking_deceleration == 9.0);
    CHECK(std::holds_alternative<BasCar>(io::load_vehicle(data::vehicle_path("bas-ci-downsized"))));
    CHECK(architecture_of(io::load_vehicle(data::vehicle_path("bas-ci"))) == Architecture::bas);
}

TEST_CASE("Eq. 4.8 by hand: the engine gives the crank's demand less the machine through the belt") {
    const BasProblem p(car(), constant(60, 41), hot());
    const int k = 20;
    const auto& s = p.demand()[k];
    REQUIRE(s.kind == StepKind::traction);
    REQUIRE(s.mode == EngineMode::drive);
    CHECK(s.w_m == Approx(2.6 * s.w_e));
    CHECK(s.p_crank_inertia == Approx(0.0).epsilon(1e-9));
    for (double u : {3000.0, -3000.0}) {
        std::vector<double> controls(static_cast<std::size_t>(p.dimension()), u);
        History h;
        const auto r = p.simulate(controls, h);
        const double eps = h.gearbox_efficiency[k];
        // assist: the crank gets 0.95·3 kW; load shift: the crank gives 3 kW / 0.95
        const double belt = u > 0 ? 0.95 * u : u / 0.95;
        CHECK(h.machine_power_w[k] == Approx(u));
        CHECK(h.engine_torque_nm[k] == Approx((s.p_gear / eps - belt) / s.w_e).epsilon(1e-9));
        // The audit's machine losses are the machine's own plus the belt's 5 % of what it carries.
        const auto l = losses(h, 0.95, 1.0);
        CHECK(l.belt == Approx(std::abs(u - belt) * 40).epsilon(1e-9));
        CHECK(r.audit.machine_losses == Approx(l.machine + l.belt).epsilon(1e-12));
        CHECK(r.audit.closure_rel() < 1e-9);
    }
}

TEST_CASE("Stop&Start through the BAS: engine off at standstill, the machine restarts it") {
    const auto c = car();
    const BasProblem p(c, nedc(), hot());
    History h;
    p.simulate(p.lower_bounds(), h);
    int restarts = 0;
    for (int k = 1; k < p.steps(); ++k) {
        const auto& s = p.demand()[static_cast<std::size_t>(k)];
        const auto& before = p.demand()[static_cast<std::size_t>(k - 1)];
        if (s.mode == EngineMode::off) {
            CHECK(h.fuel_rate_kg_s[static_cast<std::size_t>(k)] == 0.0);
            CHECK(h.engine_speed_rad_s[static_cast<std::size_t>(k)] == 0.0);
            continue;
        }
        if (before.mode != EngineMode::off) continue;
        ++restarts;
        // ½·(I_ICE + r_belt²·I_EM)·ω_engage² over the step, through the belt: the machine's least power.
        const double w = c.drivetrain.clutch_engage_speed;
        const double spin_up = 0.5 * (c.drivetrain.engine.inertia + 2.6 * 2.6 * c.machine.inertia) * w * w;
        CHECK(s.p_start == Approx(spin_up).epsilon(1e-12));
        CHECK(s.lo == Approx(spin_up / 0.95).epsilon(1e-12));
        CHECK(h.machine_power_w[static_cast<std::size_t>(k)] == Approx(spin_up / 0.95).epsilon(1e-9));
        // The engine gives the launch through the slipping clutch, the start not at all.
        const double eps = h.gearbox_efficiency[static_cast<std::size_t>(k)];
        const double p_need = s.p_gear / eps + s.p_in_inertia;
        CHECK(h.engine_torque_nm[static_cast<std::size_t>(k)] * s.w_e ==
              Approx(p_need * s.slip_ratio + s.p_crank_inertia).epsilon(1e-9));
    }
    CHECK(restarts == 13);  // NEDC's stops, the first start included
}

TEST_CASE("no electric-only driving: the engine turns whenever the car moves") {
    const BasProblem p(car(), nedc(), hot());
    History h;
    p.simulate(p.upper_bounds(), h);  // the most assist the bounds allow
    for (int k = 0; k < p.steps(); ++k) {
        const auto i = static_cast<std::size_t>(k);
        const bool moving = p.demand()[i].kind != StepKind::standstill;
        CHECK((h.engine_speed_rad_s[i] > 0) == moving);
        if (p.demand()[i].active) CHECK(h.engine_torque_nm[i] >= p.demand()[i].t_low - 1e-9);  // never dragged below
    }
}

TEST_CASE("regeneration: the driveability limit on release, the pedal's share beyond it") {
    const BasProblem p(car(), nedc(), hot());
    History h;
    p.simulate_rule(BasRule{}, h);  // the SOC mid-window: the battery's charge limit stays out of the way
    int released = 0, pedalled = 0;
    for (int k = 0; k < p.steps(); ++k) {
        const auto i = static_cast<std::size_t>(k);
        const auto& s = p.demand()[i];
        if (s.kind != StepKind::braking || s.mode != EngineMode::drive) continue;
        const double eps = h.gearbox_efficiency[i];
        const double p_total = s.p_gear * eps + s.p_in_inertia + s.p_crank_inertia;
        const double drag = s.t_mot * s.w_e;  // hot engine in fuel cut-off (a stop's cooling leaves a trace of cold friction)
        REQUIRE(s.cutoff);
        if (p_total >= drag) continue;
        const double braking = drag - p_total;
        const double crank = std::min({braking, std::max(s.p_release, s.share * braking), s.t_generator * s.w_m / 0.95});
        CHECK(h.machine_power_w[i] == Approx(-0.95 * crank).epsilon(1e-4));
        CHECK(h.brake_power_w[i] >= -1e-9);
        (crank == braking ? released : pedalled) += 1;
    }
    CHECK(released > 10);   // gentle decelerations: engine drag and the machine alone
    CHECK(pedalled > 10);   // beyond the driveability limit the brakes work too
}

TEST_CASE("combustion noise: ΔCN where the engine fires, and the objective's noise term") {
    const auto c = car();
    HybridOptions o = hot();
    const BasProblem quiet(c, nedc(), o);
    o.objective.noise_weight = 0.02;
    const BasProblem noisy(c, nedc(), o);
    const auto u = random_controls(quiet, 3);
    History h;
    noisy.simulate(u, h);
    const double ref = c.drivetrain.engine.combustion_noise_reference_db();
    double dose = 0, peak = -1e9;
    for (std::size_t i = 0; i < h.fuel_rate_kg_s.size(); ++i) {
        if (h.fuel_rate_kg_s[i] > 0) {
            CHECK(h.combustion_noise_delta_db[i] ==
                  Approx(c.drivetrain.engine.combustion_noise_db(h.engine_speed_rad_s[i], h.engine_torque_nm[i]) - ref));
            dose += std::pow(10.0, 0.1 * h.combustion_noise_delta_db[i]);
            peak = std::max(peak, h.combustion_noise_delta_db[i]);
        } else {
            CHECK(h.combustion_noise_delta_db[i] == 0.0);
        }
    }
    CHECK(peak > 3.0);
    CHECK(noisy.evaluate(u).objective - quiet.evaluate(u).objective == Approx(0.02 * dose).epsilon(1e-9));
    CHECK(noisy.evaluate(u).fuel_kg == quiet.evaluate(u).fuel_kg);
    // The stages carry the noise term too: along a path they sum to J less the terminal cost.
    HybridOptions qs = o;
    qs.quasi_static = true;
    const BasProblem stages(c, nedc(), qs);
    auto st = stages.initial_state();
    double sum = 0;
    const auto per_step = stages.genome().expand(random_controls(stages, 3));
    for (int k = 0; k < stages.steps(); ++k) sum += stages.stage(k, st, std::isnan(per_step[static_cast<std::size_t>(k)]) ? 0.0 : per_step[static_cast<std::size_t>(k)]);
    const auto ev = stages.evaluate(random_controls(stages, 3));
    CHECK(sum + stages.terminal_cost(st.battery.soc) == Approx(ev.objective).epsilon(1e-9));
}

TEST_CASE("the conventional baselines record ΔCN in their history, from the same map, where the engine fires") {
    data::set_root(test::source(""));
    for (const char* name : {"conventional-ci", "conventional-ci-ss"}) {
        CAPTURE(name);
        const auto c = io::load_conventional_car(data::vehicle_path(name));
        REQUIRE(c.engine.has_combustion_noise());
        const ConventionalProblem p(c, nedc(), SimOptions{});
        History h;
        const Result r = p.simulate(h);
        CHECK(r.totals.fuel_kg == p.evaluate().totals.fuel_kg);  // recording changes nothing
        double peak = 0;
        for (std::size_t i = 0; i < h.time_s.size(); ++i) {
            if (h.fuel_rate_kg_s[i] > 0) {
                CHECK(h.combustion_noise_delta_db[i] ==
                      Approx(c.engine.combustion_noise_delta_db(h.engine_speed_rad_s[i], h.engine_torque_nm[i])));
                if (h.time_s[i] < 195) peak = std::max(peak, h.combustion_noise_delta_db[i]);
            } else {
                CHECK(h.combustion_noise_delta_db[i] == 0.0);
            }
        }
        CHECK(peak > 6.0);  // the first ECE's first acceleration (thesis Fig. 4.45: about 7.6 dB)
    }
}

TEST_CASE("energy audit closes for any control on every cycle, both presets, cold and hot") {
    data::set_root(test::source(""));
    for (std::string name : {"bas-ci", "bas-ci-downsized"}) {
        const auto c = car(name);
        for (const auto& cn : data::cycle_presets()) {
            const auto cycle = Cycle::load(data::cycle_path(cn));
            for (bool warm : {false, true}) {
                HybridOptions o;
                o.sim.hot_start = warm;
                const BasProblem p(c, cycle, o);
                History h;
                const std::string where = name + " / " + cn + (warm ? " hot" : " cold");
                INFO(where);
                CHECK(p.simulate(random_controls(p, 7), h).audit.closure_rel() < 1e-9);
                CHECK(p.simulate(p.lower_bounds(), h).audit.closure_rel() < 1e-9);
                CHECK(p.simulate(p.upper_bounds(), h).audit.closure_rel() < 1e-9);
                const auto rule = p.simulate_rule(BasRule{}, h);
                CHECK(rule.audit.closure_rel() < 1e-9);
                // The 1.36 l engine and the machine together fall short only in US06's hardest launches.
                CHECK(rule.totals.energy_not_supplied_pct <= (name == "bas-ci" ? 0.0 : 0.15));
                CHECK(rule.totals.final_soc == Approx(0.6).epsilon(0.005 / 0.6));
            }
        }
    }
}

TEST_CASE("the default rule: a load-point shift both ways, cheaper than the car without the machine") {
    const BasProblem p(car(), nedc(), HybridOptions{});
    History h;
    const auto r = p.simulate_rule(BasRule{}, h);
    double charge = 0, assist = 0;
    for (std::size_t i = 0; i < h.machine_power_w.size(); ++i)
        if (p.demand()[i].active) (h.machine_power_w[i] > 0 ? assist : charge) += std::abs(h.machine_power_w[i]);
    CHECK(charge > 0);
    CHECK(assist > 0);
    CHECK(r.totals.final_soc == Approx(0.6).epsilon(0.005 / 0.6));
    // A fixed offset is taken as given (the per-cycle search runs only for NaN).
    BasRule fixed;
    fixed.soc_offset = 0.02;
    CHECK(p.evaluate_rule(fixed).final_soc > r.totals.final_soc + 0.01);
}

TEST_CASE("bad input: belt, braking tables and the noise map name the file, the field and the rule") {
    const auto preset = test::source("maps/vehicles/bas-ci.json");
    auto absolute = [&](json& j) {
        for (const char* k : {"engine", "gearbox", "wheel", "machine"}) j[k] = (preset.parent_path() / j[k].get<std::string>()).string();
        j["battery"]["cell"] = (preset.parent_path() / j["battery"]["cell"].get<std::string>()).string();
    };
    auto rejects = [&](const std::string& name, const std::function<void(json&)>& edit, const std::string& field,
                       const std::string& rule) {
        const auto p = test::mutate(preset, name, [&](json& j) { absolute(j); edit(j); });
        try {
            (void)io::load_vehicle(p);
            FAIL("accepted a broken file: " << name);
        } catch (const InputError& e) {
            const std::string msg = e.what();
            CHECK_MESSAGE(msg.find(p.string() + ": " + field + ": ") == 0, msg);
            CHECK_MESSAGE(msg.find(rule) != std::string::npos, msg);
        }
    };
    rejects("bas_ratio0.json", [](json& j) { j["belt"]["ratio"] = 0; }, "belt.ratio", "must be > 0");
    rejects("bas_ratio_neg.json", [](json& j) { j["belt"]["ratio"] = -2.6; }, "belt.ratio", "must be > 0");
    rejects("bas_ratio_fast.json", [](json& j) { j["belt"]["ratio"] = 3.5; }, "belt.ratio", "beyond its speed range");
    rejects("bas_eff0.json", [](json& j) { j["belt"]["efficiency"] = 0; }, "belt.efficiency", "must be > 0");
    rejects("bas_eff_high.json", [](json& j) { j["belt"]["efficiency"] = 1.05; }, "belt.efficiency", "must be <= 1");
    rejects("bas_gears.json", [](json& j) { j["regenerative_braking"]["release_limit"]["torque_nm"].erase(5); },
            "regenerative_braking.release_limit.torque_nm", "one row per gear of the gearbox (6 rows, gear 1 first; got 5)");
    rejects("bas_ragged.json", [](json& j) { j["regenerative_braking"]["release_limit"]["torque_nm"][2].erase(0); },
            "regenerative_braking.release_limit.torque_nm[2]", "ragged");
    rejects("bas_share.json", [](json& j) { j["regenerative_braking"]["brake_share"]["share"][0][1] = 1.5; },
            "regenerative_braking.brake_share.share[0][1]", "must be <= 1");
    rejects("bas_share_rows.json", [](json& j) { j["regenerative_braking"]["brake_share"]["share"].erase(0); },
            "regenerative_braking.brake_share.share", "must have 6 rows");
    rejects("bas_stop_start.json", [](json& j) { j["stop_start"] = true; }, "stop_start", "conventional cars only");
    // The engine's noise map of the wrong shape: the engine file is named.
    const auto engine = test::mutate(test::source("maps/engine_ci_1p7l.json"), "bas_engine_noise.json",
                                     [](json& j) { j["combustion_noise_db"].erase(0); });
    const auto p = test::mutate(preset, "bas_noise.json", [&](json& j) {
        absolute(j);
        j["engine"] = engine.string();
    });
    CHECK_THROWS_WITH_AS((void)io::load_vehicle(p),
                         doctest::Contains((engine.string() + ": combustion_noise_db: must have").c_str()), InputError);
    // The noise objective needs a noise map.
    auto si = car();
    si.drivetrain.engine.combustion_noise = Table2D();
    HybridOptions o;
    o.objective.noise_weight = 1.0;
    CHECK_THROWS_WITH_AS(BasProblem(si, nedc(), o), doctest::Contains("options: objective.noise_weight: needs an engine"),
                         InputError);
    o.objective.noise_weight = -1.0;
    CHECK_THROWS_WITH_AS(BasProblem(car(), nedc(), o), doctest::Contains("noise_weight"), InputError);
}

TEST_CASE("TLM's noise term by hand (Eq. 4.9-4.11): threshold, speed weight, v_limit") {
    const BasProblem p(car(), nedc(), hot());
    int k = 0;  // a traction step below 50 km/h
    while (!p.demand()[static_cast<std::size_t>(k)].active || p.demand()[static_cast<std::size_t>(k)].v > 40 / 3.6) ++k;
    const double v = p.demand()[static_cast<std::size_t>(k)].v;
    BasNow now;
    now.k = k;
    now.soc = 0.6;
    now.engine_temperature = p.car().drivetrain.engine.warmup.warm_temperature_k;
    BasCandidate c;
    c.engine_on = true;
    c.fuel = 4.0e-4;
    c.p_ice = 8000;
    c.dcn_db = 5.0;
    TlmParams t;
    t.soc = SocCost::around(0.6);
    const double old_loss = TlmBas(t).loss(p, now, c);
    t.c6 = 1.7, t.cn_target_db = 2.0, t.cn_b_w = 800, t.cn_a = 3, t.cn_v_limit_kmh = 50;
    const double p_star = 800 * std::pow(10.0, 0.1 * (5.0 - 2.0));  // b·P*_CN [W]
    const double expect = std::pow(1 - v / (50 / 3.6), 3) * p_star;
    CHECK(TlmBas(t).noise_loss(p, now, c) == Approx(expect).epsilon(1e-12));
    CHECK(TlmBas(t).loss(p, now, c) - old_loss == Approx(1.7 * expect).epsilon(1e-9));
    t.cn_a = 1;  // a flatter speed weight
    CHECK(TlmBas(t).noise_loss(p, now, c) == Approx((1 - v / (50 / 3.6)) * p_star).epsilon(1e-12));
    t.cn_v_limit_kmh = 0.9 * v * 3.6;  // at or above v_limit: no term
    CHECK(TlmBas(t).noise_loss(p, now, c) == 0.0);
    t.cn_v_limit_kmh = 50, t.cn_a = 3;
    // Eq. 4.9: the number (1 − v/v_limit)^a·10^(0.1·(ΔCN − ΔCN_target)), before b, against c6/b.
    const double number = expect / 800;
    t.c6 = 1.01 * number * 800;  // just above it: off
    CHECK(TlmBas(t).noise_loss(p, now, c) == 0.0);
    t.c6 = 0.99 * number * 800;  // just below it: on, and c6 does not change P_CN itself
    CHECK(TlmBas(t).noise_loss(p, now, c) == Approx(expect).epsilon(1e-12));
    t.c6 = 800;  // c6 = b: the target at v = 0; this candidate is 3 dB over it but weighted below 1
    CHECK((number < 1.0) == (TlmBas(t).noise_loss(p, now, c) == 0.0));
    c.dcn_db = 1.9;  // below the target: off wherever c6 >= b
    CHECK(TlmBas(t).noise_loss(p, now, c) == 0.0);
    c.dcn_db = 5.0;
    t.c6 = 1.7;
    c.fuel = 0;  // the engine does not fire: no noise
    CHECK(TlmBas(t).noise_loss(p, now, c) == 0.0);
    t.cn_b_w = 0;
    CHECK_THROWS_WITH_AS(TlmBas{t}, doctest::Contains("cn_b_w"), InputError);
}

TEST_CASE("TLM with c6 = 0 is the TLM without the noise term, to the bit, and with it quieter at low speed") {
    const BasProblem p(car(), nedc(), HybridOptions{});
    auto base = StrategyParams::defaults(StrategyKind::tlm_tot, p);
    CHECK(base.tlm.c6 == 0.0);
    auto reshaped = base;  // the noise term's shape alone changes nothing while c6 = 0
    reshaped.set("cn_a", 1.0);
    reshaped.set("cn_v_limit_kmh", 70.0);
    reshaped.set("cn_target_db", -3.0);
    const auto e0 = evaluate_strategy(p, base), e1 = evaluate_strategy(p, reshaped);
    CHECK(e0.objective == e1.objective);
    CHECK(e0.fuel_kg == e1.fuel_kg);
    CHECK(e0.final_soc == e1.final_soc);
    // A noise weight moves the choice: the first ECE's ΔCN peak drops.
    auto quiet = base;
    quiet.set("c6", 10.0);
    auto peak = [&](const StrategyParams& s) {
        History h;
        simulate_strategy(p, s, h);
        double m = 0;
        for (std::size_t i = 0; i < 195; ++i) m = std::max(m, h.combustion_noise_delta_db[i]);
        return m;
    };
    CHECK(peak(quiet) < peak(base) - 0.5);
    // The parameters belong to the BAS: another architecture's TLM has none.
    StrategyParams parallel;
    CHECK_THROWS_WITH_AS(parallel.get("c6"), doctest::Contains("c6"), InputError);
}
