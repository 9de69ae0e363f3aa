// Series hybrid: steps by hand (standstill, cruise, the engine–generator on its OOP), the
// battery's limits, the batch kernel's determinism, bad input, the rule-based strategy, and
// the energy audit for any control vector.
#include <doctest/doctest.h>

#include <cmath>
#include <map>
#include <memory>
#include <random>

#include "hev/io/vehicle.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/powertrains/series.hpp"
#include "hev/units.hpp"
#include "hybrid_util.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;
using nlohmann::json;

namespace {
const std::vector<std::string> kPresets{"series-ci", "series-ci-plugin", "series-si", "series-si-plugin"};

const SeriesCar& car(const std::string& name = "series-ci") { return test::series_car(name); }
std::shared_ptr<const OopCube> cube(const SeriesCar& c) { return test::fuel_cube(c); }
SeriesProblem problem(const SeriesCar& c, const Cycle& cycle, const HybridOptions& o = {}) {
    return SeriesProblem(c, cycle, o, cube(c));
}
Cycle constant(double kmh, int samples) {
    return Cycle::from_speeds("constant", 1.0, std::vector<double>(static_cast<std::size_t>(samples), kmh / 3.6));
}
Cycle nedc() { return Cycle::load(test::source("cycles/nedc.csv")); }
HybridOptions hot() {
    HybridOptions o;
    o.sim.hot_start = true;
    return o;
}
std::vector<double> random_controls(const SeriesProblem& p, unsigned seed, double spread = 1.0) {
    std::mt19937 g(seed);
    std::vector<double> u(static_cast<std::size_t>(p.dimension()));
    for (std::size_t i = 0; i < u.size(); ++i) {
        const double lo = p.lower_bounds()[i], hi = p.upper_bounds()[i];
        const double mid = 0.5 * (lo + hi), half = 0.5 * (hi - lo) * spread;
        u[i] = std::uniform_real_distribution<double>(mid - half, mid + half)(g);
    }
    return u;
}
std::vector<double> constant_controls(const SeriesProblem& p, double w) {
    return std::vector<double>(static_cast<std::size_t>(p.dimension()), w);
}
/// A mutated copy of a shipped vehicle file, its component paths made absolute.
std::filesystem::path mutated(const std::string& preset, const std::string& name, const std::function<void(json&)>& edit) {
    const auto src = test::source("maps/vehicles/" + preset + ".json");
    return test::mutate(src, name, [&](json& j) {
        for (const char* k : {"engine", "wheel", "traction_machine", "generator"})
            if (j.contains(k)) j[k] = (src.parent_path() / j[k].get<std::string>()).string();
        j["battery"]["cell"] = (src.parent_path() / j["battery"]["cell"].get<std::string>()).string();
        edit(j);
    });
}
}  // namespace

TEST_CASE("loader: four presets, EM1 lumped into M_eq, OOP blend speeds") {
    for (const auto& name : kPresets) {
        const auto& c = car(name);
        INFO(name);
        CHECK(c.plug_in == (name.find("plugin") != std::string::npos));
        CHECK(c.soc_start == Approx(c.plug_in ? 0.75 : 0.6));
        CHECK(c.battery.layout().parallel == (c.plug_in ? 2 : 1));
        CHECK(c.traction.rated_power() == Approx(90e3).epsilon(0.01));
        CHECK(c.generator.rated_power() == Approx(100e3).epsilon(0.01));
        const double r = c.wheel.dynamic_radius;
        CHECK(c.body.wheel_inertia_mass ==
              Approx((4 * c.wheel.inertia + c.traction.inertia * c.final_drive_ratio * c.final_drive_ratio) / (r * r)));
        // EM1's top speed covers about 170 km/h through the reduction.
        const double v_top = c.traction.max_speed() / c.final_drive_ratio * r * 3.6;
        CHECK(v_top > 165);
        CHECK(v_top < 180);
    }
    CHECK(car("series-ci").body.mass_kg == 1645);
    CHECK(car("series-ci-plugin").body.mass_kg == 1680);
    CHECK(car("series-si").body.mass_kg == 1685);
    CHECK(car("series-si-plugin").body.mass_kg == 1720);
    CHECK(*car("series-ci").oop_blend_speed == Approx(units::rpm_to_rad_s(1500)));
    CHECK(*car("series-ci").oop_nox_blend_speed == Approx(units::rpm_to_rad_s(1100)));
    CHECK(*car("series-si").oop_blend_speed == Approx(units::rpm_to_rad_s(1700)));
    CHECK(cube(car("series-ci"))->blend_speed() == Approx(units::rpm_to_rad_s(1500)));
    // The shipped maps' speed nodes lie on the kernel's speed grid: resampling them is exact.
    for (const auto& name : kPresets) CHECK(problem(car(name), constant(10, 3)).resampling_exact());
}

TEST_CASE("standstill, engine off: the battery supplies exactly the auxiliaries") {
    const auto& c = car("series-ci");
    const SeriesProblem p = problem(c, Cycle::from_speeds("still", 1.0, std::vector<double>(101, 0.0)), hot());
    CHECK(p.dimension() == 100);  // every step carries a gene, standstill too
    History h;
    Evaluation ev;
    const auto r = p.simulate(constant_controls(p, 0.0), h, &ev);
    CHECK(ev.fuel_kg == 0.0);
    for (int k = 0; k < p.steps(); ++k) {
        CHECK(h.battery_power_w[static_cast<std::size_t>(k)] == 250.0);
        CHECK(h.machine_electric_power_w[static_cast<std::size_t>(k)] == 0.0);
    }
    // SOC drop = ∫i dt/Q, i from the reference battery model at 250 W.
    Battery::State s;
    s.soc = 0.6;
    s.temperature = 298.15;
    double charge = 0, ocv_i = 0;
    for (int k = 0; k < 100; ++k) {
        const auto st = c.battery.advance(s, 250.0, 1.0, 298.15);
        charge += st.current;
        ocv_i += st.chemical_power;
    }
    CHECK(ev.final_soc == Approx(0.6 - charge / c.battery.capacity_c()).epsilon(1e-9));
    // By hand: i ≈ P/V_oc at SOC 0.6.
    CHECK(charge == Approx(250.0 * 100 / c.battery.ocv(0.6, 298.15)).epsilon(2e-3));
    CHECK(r.audit.battery_chemical == Approx(ocv_i).epsilon(1e-9));
    CHECK(r.audit.auxiliaries == Approx(250.0 * 100));
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("constant cruise, engine off: EM1's electric power by hand from the road load and its map") {
    const auto& c = car("series-ci");
    const SeriesProblem p = problem(c, constant(50, 201), hot());
    History h;
    const auto r = p.simulate(constant_controls(p, 0.0), h);
    const double v = 50 / 3.6;
    const double p_wheel = (0.009 * 1645 * units::g + 0.5 * 1.2 * 0.65 * v * v) * v;
    const double p_mech = p_wheel / 0.97;
    const double w1 = v / c.wheel.dynamic_radius * 5.4;
    const Machine em1 = Machine::load(test::source("maps/machine_pm_90kw.json"));
    const double p_el = p_mech / em1.efficiency(w1, p_mech / w1);
    CHECK(h.wheel_power_w[0] == Approx(p_wheel).epsilon(1e-12));
    CHECK(h.machine_power_w[0] == Approx(p_mech).epsilon(1e-12));
    CHECK(h.machine_electric_power_w[0] == Approx(p_el).epsilon(1e-12));
    CHECK(h.battery_power_w[0] == Approx(p_el + 250.0).epsilon(1e-12));
    CHECK(p_el > p_mech * 1.02);  // the machine's losses
    CHECK(r.audit.rolling == Approx(0.009 * 1645 * units::g * v * 200));
    CHECK(r.audit.final_drive_losses == Approx((p_mech - p_wheel) * 200));
    CHECK(r.audit.fuel_chemical == 0.0);
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("engine below idle is off, above it runs on the OOP and Eq. 3.13–3.15 hold") {
    const auto& c = car("series-ci");
    const auto oop = cube(c);
    const SeriesProblem p = problem(c, constant(50, 21), hot());  // short: the battery stays below its charge derating
    const double idle = c.engine.idle_speed;
    {
        History h;
        Evaluation ev;
        p.simulate(constant_controls(p, idle * 0.999), h, &ev);
        CHECK(ev.fuel_kg == 0.0);
        for (int m : h.engine_mode) CHECK(m == static_cast<int>(EngineMode::off));
        for (double w : h.engine_speed_rad_s) CHECK(w == 0.0);
    }
    const double w = units::rpm_to_rad_s(2000);
    History h;
    Evaluation ev;
    const auto r = p.simulate(constant_controls(p, w), h, &ev);
    CHECK(ev.fuel_kg > 0);
    CHECK(ev.saturated_j == 0.0);
    const double inertia = c.engine.inertia + c.generator.inertia;
    const double th = c.engine.warmup.warm_temperature_k;
    // Step 0 starts the engine: dω/dt = ω/dt (clamped into the cube), the spin-up ½·I·ω² comes
    // from the engine's work.
    CHECK(h.engine_speed_rad_s[0] == Approx(w));
    CHECK(h.engine_torque_nm[0] == Approx(oop->torque(w, w, th)).epsilon(1e-12));
    const double p2m_0 = -(h.engine_torque_nm[0] * w - 0.5 * inertia * w * w);
    const double p2el_0 = -c.generator.electric_power(w, p2m_0 / w);
    CHECK(h.battery_power_w[0] == Approx(h.machine_electric_power_w[0] - p2el_0 + 250.0).epsilon(1e-9));
    // Step 10: steady speed, dω/dt = 0; Eq. 3.13 and Eq. 3.15 by hand.
    const double t = oop->torque(w, 0.0, th);
    CHECK(h.engine_torque_nm[10] == Approx(t).epsilon(1e-12));
    const double p2el = -c.generator.electric_power(w, -t);
    CHECK(p2el == Approx(oop->electric_power(w, 0.0, th)).epsilon(1e-3));
    CHECK(h.battery_power_w[10] == Approx(h.machine_electric_power_w[10] - p2el + 250.0).epsilon(1e-9));
    CHECK(h.fuel_rate_kg_s[10] == Approx(c.engine.fuel_rate(w, t, th)).epsilon(1e-12));
    CHECK(h.battery_power_w[10] < 0);  // the generator out-powers a 50 km/h cruise
    CHECK(ev.final_soc > p.soc_start());
    // The engine stays on to the end: its shaft's energy is stored.
    CHECK(r.audit.rotational == Approx(0.5 * inertia * w * w));
    CHECK(r.audit.speed_changes == 0.0);
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("a stopping engine dissipates its rotational energy, a speed change is drawn from the engine") {
    const auto& c = car("series-ci");
    const SeriesProblem p = problem(c, constant(30, 31), hot());
    const double w1 = units::rpm_to_rad_s(1800), w2 = units::rpm_to_rad_s(2600);
    std::vector<double> u(static_cast<std::size_t>(p.dimension()), 0.0);
    for (int k = 5; k < 10; ++k) u[static_cast<std::size_t>(k)] = w1;
    for (int k = 10; k < 15; ++k) u[static_cast<std::size_t>(k)] = w2;
    History h;
    const auto r = p.simulate(u, h);
    const double inertia = c.engine.inertia + c.generator.inertia;
    CHECK(r.audit.speed_changes == Approx(0.5 * inertia * w2 * w2));
    CHECK(r.audit.rotational == 0.0);
    // The speed step: dω/dt beyond the cube's axis is clamped to its end.
    const auto& oop = *cube(c);
    CHECK(h.engine_torque_nm[10] ==
          Approx(oop.torque(w2, oop.acceleration_axis().back(), c.engine.warmup.warm_temperature_k)).epsilon(1e-12));
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("battery limits: a full battery curtails the generator, an empty one leaves energy not supplied") {
    const auto& c = car("series-ci");
    HybridOptions o = hot();
    o.soc_start = 0.795;  // inside the derating band below soc_max
    const SeriesProblem full = problem(c, constant(20, 21), o);
    const auto u = constant_controls(full, units::rpm_to_rad_s(2400));  // about 40 kW on the OOP
    History h;
    Evaluation ev;
    const auto r = full.simulate(u, h, &ev);
    CHECK(ev.saturated_j > 1e4);
    CHECK(ev.final_soc <= 0.8 + 1e-6);
    {
        // A steady curtailed step: the generator delivers what the bus takes, and EM2's map at
        // the engine's lowered torque gives exactly that electric power (Eq. 3.2).
        const double w = units::rpm_to_rad_s(2400);
        const double t = h.engine_torque_nm[10];
        CHECK(t < cube(c)->torque(w, 0.0, c.engine.warmup.warm_temperature_k) - 10);
        const double p2el = h.machine_electric_power_w[10] + 250.0 - h.battery_power_w[10];
        CHECK(p2el > 0);
        CHECK(-c.generator.electric_power(w, -t) == Approx(p2el).epsilon(1e-9));
        CHECK(h.fuel_rate_kg_s[10] == Approx(c.engine.fuel_rate(w, t, c.engine.warmup.warm_temperature_k)).epsilon(1e-9));
    }
    double fuel_full = 0;
    for (double f : h.fuel_rate_kg_s) fuel_full += f;
    CHECK(fuel_full == Approx(ev.fuel_kg));
    CHECK(r.audit.closure_rel() < 1e-9);
    // The same speeds with room in the battery burn more: the curtailed torque needs less fuel.
    o.soc_start = 0.5;
    const auto free = problem(c, constant(20, 21), o).evaluate(u);
    CHECK(free.fuel_kg > ev.fuel_kg * 1.5);
    CHECK(free.saturated_j == 0.0);

    o.soc_start = 0.201;  // the discharge limit derates to nothing at soc_min
    const SeriesProblem empty = problem(c, constant(60, 61), o);
    const auto re = empty.simulate(constant_controls(empty, 0.0), h, &ev);
    CHECK(ev.not_supplied_share > 0.5);
    CHECK(ev.final_soc >= 0.2 - 1e-6);
    CHECK(re.audit.not_supplied > 0);
    CHECK(re.audit.closure_rel() < 1e-9);
    // Regeneration with a full battery: the brakes take what the battery cannot.
    o.soc_start = 0.8;
    std::vector<double> v;
    for (int k = 0; k <= 20; ++k) v.push_back((100.0 - 4.0 * k) / 3.6);
    const SeriesProblem braking = problem(c, Cycle::from_speeds("brake", 1.0, v), o);
    const auto rb = braking.simulate(constant_controls(braking, 0.0), h, &ev);
    o.soc_start = 0.6;
    const auto rb_free = problem(c, Cycle::from_speeds("brake", 1.0, v), o).evaluate(constant_controls(braking, 0.0));
    CHECK(rb.audit.friction_brakes > 0);
    CHECK(ev.final_soc <= 0.8 + 1e-6);
    CHECK(rb_free.final_soc > 0.6);
    CHECK(rb.audit.closure_rel() < 1e-9);
}

TEST_CASE("controls outside [0, ω_max] are clamped and counted") {
    const auto& c = car("series-ci");
    const SeriesProblem p = problem(c, constant(40, 21), hot());
    const auto inside = p.evaluate(constant_controls(p, p.max_engine_speed()));
    const auto beyond = p.evaluate(constant_controls(p, p.max_engine_speed() * 1.1));
    CHECK(beyond.fuel_kg == inside.fuel_kg);
    CHECK(beyond.saturated_j > inside.saturated_j);
    const auto negative = p.evaluate(constant_controls(p, -50.0));
    CHECK(negative.fuel_kg == 0.0);
    CHECK(negative.saturated_j == Approx(20 * 0.5 * (c.engine.inertia + c.generator.inertia) * 2500.0));
    CHECK(p.upper_bounds().front() == p.max_engine_speed());
    CHECK(p.max_engine_speed() == Approx(std::min(c.engine.max_speed(), c.generator.max_speed())));
    CHECK(p.lower_bounds().front() == 0.0);
}

TEST_CASE("energy audit closes for zero, random and rule controls on every cycle, hot and cold, four presets") {
    data::set_root(test::source(""));
    for (const auto& name : kPresets) {
        const auto& c = car(name);
        for (const auto& cy : data::cycle_presets()) {
            const auto cycle = Cycle::load(data::cycle_path(cy));
            for (bool warm : {false, true}) {
                HybridOptions o;
                o.sim.hot_start = warm;
                const SeriesProblem p = problem(c, cycle, o);
                INFO(name << " / " << cy << (warm ? " hot" : " cold"));
                History h;
                auto check = [&](const Result& r, const char* what) {
                    INFO(what);
                    CHECK(r.audit.closure_rel() < 1e-9);
                    CHECK(r.audit.friction_brakes >= -1e-9);
                    CHECK(r.audit.machine_losses > 0);
                    CHECK(r.audit.battery_losses > 0);
                    CHECK(r.audit.speed_changes >= 0);
                    CHECK(r.totals.final_soc >= c.battery.layout().soc_min - 1e-3);
                    CHECK(r.totals.final_soc <= c.battery.layout().soc_max + 1e-3);
                };
                check(p.simulate(constant_controls(p, 0.0), h), "zero");
                check(p.simulate(random_controls(p, 7), h), "random");
                check(p.simulate(random_controls(p, 11, 1.4), h), "random beyond the bounds");
                check(p.simulate_rule({}, h), "rule");
            }
        }
    }
}

TEST_CASE("quasi-static: hot engine, battery at ambient with its RC pair at rest, no shaft inertia, and the audit closes") {
    data::set_root(test::source(""));
    for (const auto& name : kPresets) {
        const auto& c = car(name);
        const double th_warm = c.engine.warmup.warm_temperature_k;
        for (const std::string cy : {"nedc", "artemis-urban"}) {
            HybridOptions o;  // cold start asked: the quasi-static model holds the engine hot anyway
            o.quasi_static = true;
            const SeriesProblem p = problem(c, Cycle::load(data::cycle_path(cy)), o);
            INFO(name << " / " << cy);
            History h;
            auto check = [&](const Result& r, const char* what) {
                INFO(what);
                CHECK(r.audit.closure_rel() < 1e-9);
                CHECK(r.audit.rotational == 0.0);
                CHECK(r.audit.speed_changes == 0.0);
                CHECK(r.audit.battery_losses > 0);
                CHECK(r.totals.final_engine_temperature_k == th_warm);
                for (std::size_t k = 0; k < h.time_s.size(); ++k) {
                    CHECK(h.engine_temperature_k[k] == th_warm);
                    CHECK(h.battery_temperature_k[k] == o.sim.ambient_k);
                }
            };
            check(p.simulate(constant_controls(p, 0.0), h), "zero");
            check(p.simulate(random_controls(p, 7), h), "random");
            check(p.simulate(random_controls(p, 11, 1.4), h), "random beyond the bounds");
            check(p.simulate_rule({}, h), "rule");
        }
    }
    // The OOP at dω/dt = 0 from the start step on, and a step independent of the previous speed.
    const auto& c = car("series-ci");
    HybridOptions o;
    o.quasi_static = true;
    const SeriesProblem p = problem(c, constant(40, 21), o);
    const double w1 = units::rpm_to_rad_s(1800), w2 = units::rpm_to_rad_s(2600);
    std::vector<double> a(static_cast<std::size_t>(p.dimension()), w2), b = a;
    a[0] = w1;
    b[0] = 0.0;
    History ha, hb;
    p.simulate(a, ha);
    p.simulate(b, hb);
    CHECK(ha.engine_torque_nm[0] == Approx(cube(c)->torque(w1, 0.0, c.engine.warmup.warm_temperature_k)).epsilon(1e-12));
    CHECK(ha.engine_torque_nm[1] == hb.engine_torque_nm[1]);
    CHECK(ha.fuel_rate_kg_s[1] == hb.fuel_rate_kg_s[1]);
    CHECK(ha.battery_power_w[1] == hb.battery_power_w[1]);
    // Against the full model: the full one pays the spin-up and heats the battery.
    const SeriesProblem full = problem(c, constant(40, 21), hot());
    History hf;
    const auto rf = full.simulate(a, hf);
    CHECK(rf.audit.rotational > 0);
    CHECK(hf.battery_temperature_k.back() > o.sim.ambient_k);
}

TEST_CASE("evaluate, simulate and evaluate_batch agree, and the batch is bit-identical for 1 and 2 threads") {
    const SeriesProblem p = problem(car("series-ci"), nedc());
    const int n = 6;
    std::vector<double> pop;
    for (int i = 0; i < n; ++i) {
        const auto u = random_controls(p, 100 + static_cast<unsigned>(i));
        pop.insert(pop.end(), u.begin(), u.end());
    }
    std::vector<Evaluation> one(n), two(n);
    p.evaluate_batch(pop, one, 1);
    p.evaluate_batch(pop, two, 2);
    for (int i = 0; i < n; ++i) {
        const auto& a = one[static_cast<std::size_t>(i)];
        const auto& b = two[static_cast<std::size_t>(i)];
        CHECK(a.objective == b.objective);
        CHECK(a.fuel_kg == b.fuel_kg);
        CHECK(a.final_soc == b.final_soc);
        CHECK(a.saturated_j == b.saturated_j);
        const std::span<const double> u(pop.data() + static_cast<std::size_t>(i) * p.dimension(),
                                        static_cast<std::size_t>(p.dimension()));
        const auto e = p.evaluate(u);
        CHECK(e.objective == a.objective);
        CHECK(e.fuel_kg == a.fuel_kg);
        CHECK(e.nox_kg == a.nox_kg);
        CHECK(e.final_soc == a.final_soc);
        CHECK(e.not_supplied_share == a.not_supplied_share);
        History h;
        Evaluation es;
        const auto r = p.simulate(u, h, &es);
        CHECK(es.objective == e.objective);
        double fuel = 0;
        for (double f : h.fuel_rate_kg_s) fuel += f;
        CHECK(fuel == Approx(r.totals.fuel_kg));
        CHECK(h.soc.back() == doctest::Approx(r.totals.final_soc).epsilon(0.01));
    }
    // Eq. 3.16 with the default weights.
    const auto& e = one[0];
    const double dsoc = std::abs(e.final_soc - p.soc_target());
    CHECK(e.objective == Approx(e.fuel_kg * 1e3 + 5000.0 * dsoc + 1e4 * e.not_supplied_share));
}

TEST_CASE("hold_steps: one gene per hold_steps steps") {
    HybridOptions o;
    o.hold_steps = 4;
    const SeriesProblem p = problem(car("series-ci"), nedc(), o);
    CHECK(p.dimension() == (p.steps() + 3) / 4);
    History h;
    const auto r = p.simulate(random_controls(p, 3), h);
    CHECK(h.engine_speed_rad_s[0] == h.engine_speed_rad_s[3]);
    CHECK(r.audit.closure_rel() < 1e-9);
}

TEST_CASE("bad input: wrong length, NaN, no generator, small plug-in battery, foreign cube") {
    const SeriesProblem p = problem(car("series-ci"), constant(30, 11), hot());
    std::vector<double> u(static_cast<std::size_t>(p.dimension()), 0.0);
    std::vector<double> shorter(u.begin(), u.end() - 1);
    CHECK_THROWS_WITH_AS(p.evaluate(shorter), doctest::Contains("controls: length"), InputError);
    u[3] = std::nan("");
    CHECK_THROWS_WITH_AS(p.evaluate(u), doctest::Contains("controls: [3]: must be finite"), InputError);
    History h;
    CHECK_THROWS_AS(p.simulate(u, h), InputError);
    std::vector<Evaluation> out(1);
    CHECK_THROWS_WITH_AS(p.evaluate_batch(u, out, 1), doctest::Contains("population: [0][3]"), InputError);
    u[3] = 0;
    std::vector<Evaluation> two(2);
    CHECK_THROWS_AS(p.evaluate_batch(u, two, 1), InputError);

    const auto no_gen = mutated("series-ci", "s_nogen.json", [](json& j) { j.erase("generator"); });
    CHECK_THROWS_WITH_AS(io::load_series_car(no_gen), doctest::Contains((no_gen.string() + ": generator: is required").c_str()),
                         InputError);
    const auto small = mutated("series-ci", "s_small.json", [](json& j) {
        j["plug_in"] = true;
        j["soc_start"] = 0.75;
    });
    CHECK_THROWS_WITH_AS(io::load_series_car(small), doctest::Contains((small.string() + ": plug_in: needs a battery of at least 3 kWh").c_str()),
                         InputError);
    const auto arch = mutated("series-ci", "s_arch.json", [](json& j) { j["architecture"] = "parallel"; });
    CHECK_THROWS_WITH_AS(io::load_series_car(arch), doctest::Contains("architecture"), InputError);
    const auto blend = mutated("series-ci", "s_blend.json", [](json& j) { j["oop_blend_speed_rpm"] = 700; });
    CHECK_THROWS_WITH_AS(io::load_series_car(blend), doctest::Contains("oop_blend_speed_rpm"), InputError);
    const auto gearbox = mutated("series-ci", "s_gb.json", [](json& j) { j["gearbox"] = "../gearbox_6mt.json"; });
    CHECK_THROWS_WITH_AS(io::load_series_car(gearbox), doctest::Contains("gearbox: unknown key"), InputError);
    // A cube of the SI pair does not fit the CI car.
    CHECK_THROWS_WITH_AS(SeriesProblem(car("series-ci"), constant(30, 11), hot(), cube(car("series-si"))),
                         doctest::Contains("oop: cube"), InputError);
}

TEST_CASE("a cube on a speed grid the maps do not share: resampled, and the audit still closes") {
    const auto& c = car("series-ci");
    OopOptions o = oop_options(c, OopTarget::fuel);
    o.speed_step = units::rpm_to_rad_s(70);  // 850 rpm + k·(about 70 rpm): the maps' 50 rpm nodes miss it
    o.acceleration_points = 3;
    o.temperature_points = 2;
    const auto coarse = std::make_shared<const OopCube>(OopCube::generate(c.engine, c.generator, o));
    const SeriesProblem p(c, nedc(), {}, coarse);
    CHECK_FALSE(p.resampling_exact());
    History h;
    CHECK(p.simulate(random_controls(p, 5), h).audit.closure_rel() < 1e-9);
    CHECK(p.simulate_rule({}, h).audit.closure_rel() < 1e-9);
}

TEST_CASE("the objective's target picks the cube: NOx when only NOx is weighted") {
    HybridOptions o = hot();
    o.objective.fuel_weight = 0;
    o.objective.nox_weight = 1;
    const SeriesProblem p(car("series-ci"), constant(30, 11), o);
    CHECK(p.oop().target() == OopTarget::nox);
    CHECK(p.oop().blend_speed() == Approx(units::rpm_to_rad_s(1100)));
    CHECK(SeriesProblem(car("series-ci"), constant(30, 11), hot()).oop().target() == OopTarget::fuel);
}

TEST_CASE("rule-based strategy: charge sustaining on NEDC within ±0.005, cold start costs fuel") {
    for (const std::string name : {"series-ci", "series-si"}) {
        double fuel[2] = {0, 0};
        for (bool warm : {false, true}) {
            HybridOptions o;
            o.sim.hot_start = warm;
            const SeriesProblem p = problem(car(name), nedc(), o);
            History h;
            Evaluation ev;
            const auto r = p.simulate_rule({}, h, &ev);
            INFO(name << (warm ? " hot" : " cold") << ": final SOC " << ev.final_soc << ", fuel " << ev.fuel_kg * 1e3
                      << " g");
            CHECK(std::abs(ev.final_soc - p.soc_start()) <= 0.005);
            CHECK(ev.not_supplied_share < 1e-6);
            CHECK(ev.fuel_kg > 0);
            CHECK(r.audit.closure_rel() < 1e-9);
            const auto e2 = p.evaluate_rule();
            CHECK(e2.objective == ev.objective);
            fuel[warm ? 1 : 0] = ev.fuel_kg;
        }
        CHECK(fuel[0] > fuel[1]);
    }
    // Plug-in: charge depleting from 0.75, the engine only where the demand needs it.
    for (const std::string name : {"series-ci-plugin", "series-si-plugin"}) {
        const SeriesProblem p = problem(car(name), nedc());
        const auto ev = p.evaluate_rule();
        CHECK(ev.final_soc < p.soc_start() - 0.1);
        CHECK(ev.final_soc > p.soc_target());
        CHECK(ev.not_supplied_share < 1e-6);
    }
}

namespace {
void check_series_limits(const SeriesProblem& p) {
    History h;
    const Result r = p.simulate_rule(SeriesRule{}, h);
    const auto& l = p.car().battery.layout();
    for (double soc : h.soc) {
        REQUIRE(soc >= l.soc_min);
        REQUIRE(soc <= l.soc_max);
    }
    CHECK(r.totals.not_supplied_j <= r.totals.required_energy_j);
    CHECK(r.totals.energy_not_supplied_pct <= 100.0);
    CHECK(r.audit.closure_rel() < 1e-9);
    const Result quiet = p.result_rule(SeriesRule{});
    CHECK(quiet.totals.fuel_kg == r.totals.fuel_kg);
    CHECK(quiet.totals.final_soc == r.totals.final_soc);
    CHECK(quiet.audit.residual() == r.audit.residual());
}
}  // namespace

TEST_CASE("series: started on the SOC floor the SOC stays in its window and ENS stays <= 100 %") {
    for (const char* name : {"series-ci", "series-si-plugin"}) {
        const auto& c = test::series_car(name);
        HybridOptions o;
        o.soc_start = c.battery.layout().soc_min;
        for (const char* cycle : {"nedc.csv", "wltc-3b.csv"})
            check_series_limits(SeriesProblem(c, Cycle::load(test::source(std::string("cycles/") + cycle)), o, test::fuel_cube(c)));
        o.soc_start = c.battery.layout().soc_max;
        check_series_limits(SeriesProblem(c, test::nedc(), o, test::fuel_cube(c)));
    }
}

TEST_CASE("series: a [1e-6, 1] window, steps of 1e6 s and huge accessories keep the SOC in its window") {
    auto c = test::series_car();
    PackLayout l = c.battery.layout();
    l.soc_min = 1e-6;
    l.soc_max = 1.0;
    c.battery = Battery(c.battery.cell(), l);
    HybridOptions o;
    o.soc_start = 0.01;
    check_series_limits(SeriesProblem(c, Cycle::load(test::source("cycles/wltc-3b.csv")), o, test::fuel_cube(c)));
    Cycle huge;
    huge.name = "huge-steps";
    huge.dt = 1e6;
    huge.speed = {0.0, 10.0, 20.0, 5.0, 0.0};
    huge.grade.assign(huge.speed.size(), 0.0);
    check_series_limits(SeriesProblem(test::series_car(), huge, {}, test::fuel_cube(test::series_car())));
    auto a = test::series_car();
    a.auxiliary_power = 1e7;
    check_series_limits(SeriesProblem(a, test::nedc(), {}, test::fuel_cube(a)));
}

TEST_CASE("problems over one car and cube share the speed maps; other maps, or equal maps built apart, are their own") {
    const auto& c = car("series-ci");
    const Cycle cycle = nedc();
    const auto rule = [&](const SeriesCar& sc) { return SeriesProblem(sc, cycle, {}, cube(c)).evaluate_rule(); };
    const Evaluation first = rule(c), again = rule(c);
    CHECK(again.fuel_kg == first.fuel_kg);
    CHECK(again.final_soc == first.final_soc);
    // The same values in storage of their own: the same results.
    SeriesCar rebuilt = c;
    rebuilt.engine.fuel = Table2D(c.engine.fuel.x(), c.engine.fuel.y(), c.engine.fuel.values());
    CHECK(rebuilt.engine.fuel.values().data() != c.engine.fuel.values().data());
    CHECK(rule(rebuilt).fuel_kg == first.fuel_kg);
    // A richer fuel map over the same cube must not be read from the first car's speed maps.
    SeriesCar richer = c;
    std::vector<double> fuel = c.engine.fuel.values();
    for (double& f : fuel) f *= 1.1;
    richer.engine.fuel = Table2D(c.engine.fuel.x(), c.engine.fuel.y(), fuel);
    richer.engine.fuel_nox = Table2DSet<2>({&richer.engine.fuel, &richer.engine.nox});
    const Evaluation rich = rule(richer);
    CHECK(rich.fuel_kg == Approx(1.1 * first.fuel_kg).epsilon(0.02));
    CHECK(rich.fuel_kg > first.fuel_kg);
}
