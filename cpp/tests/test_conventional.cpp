// Conventional car: hand-computed steps, physical checks, and the energy audit on every
// shipped cycle and vehicle preset.
#include <doctest/doctest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "hev/io/vehicle.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/simulation.hpp"
#include "hev/units.hpp"
#include "../src/powertrains/driveline.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
const ConventionalCar& test_car() {
    static const ConventionalCar c = io::load_conventional_car(test::data("car_test.json"));
    return c;
}
Cycle constant(double kmh, int samples, double grade_pct = 0) {
    return Cycle::from_speeds("constant", 1.0, std::vector<double>(static_cast<std::size_t>(samples), kmh / 3.6),
                              std::vector<double>(static_cast<std::size_t>(samples), std::atan(grade_pct / 100)));
}
double hand_fuel(double w, double t) { return (t + 20) * w / (0.4 * 42.5e6); }
SimOptions hot() { return SimOptions{true, 298.15}; }
}  // namespace

TEST_CASE("standing still: idle fuel by hand, Stop&Start burns none") {
    const Cycle still = Cycle::from_speeds("still", 1.0, std::vector<double>(101, 0.0));
    const ConventionalProblem p(test_car(), still, hot());
    const double w_idle = units::rpm_to_rad_s(800);
    const double t_aux = 300.0 / w_idle;
    const auto r = p.evaluate();
    CHECK(r.totals.fuel_kg == Approx(hand_fuel(w_idle, t_aux) * 100).epsilon(1e-9));
    CHECK(r.audit.closure_rel() < 1e-12);
    ConventionalCar ss = test_car();
    ss.stop_start = true;
    CHECK(ConventionalProblem(ss, still, hot()).evaluate().totals.fuel_kg == 0.0);
}

TEST_CASE("constant cruise: the first step by hand") {
    const ConventionalProblem p(test_car(), constant(50, 201), hot());
    History h;
    const auto r = p.simulate(h);
    const double v = 50 / 3.6;
    const double p_wheel = (0.009 * 1500 * units::g + 0.5 * 1.2 * 0.65 * v * v) * v;
    // 2nd gear (ratio 1.0 × 3.0) keeps the engine above 1200 rpm: ω = v/r·3.
    const double w = v / 0.3 * 3.0;
    CHECK(h.gear[0] == 2);
    CHECK(h.engine_speed_rad_s[0] == Approx(w));
    const double t_engine = (p_wheel / 0.98 / 0.95 + 300.0) / w;  // hot gearbox: ε = 0.95 at θ_2
    CHECK(h.engine_torque_nm[0] == Approx(t_engine).epsilon(1e-12));
    CHECK(h.fuel_rate_kg_s[0] == Approx(hand_fuel(w, t_engine)).epsilon(1e-12));
    // Rolling and aero energy by hand: k_R·M·g·distance and ½ρc_WA·v³·t.
    CHECK(r.audit.rolling == Approx(0.009 * 1500 * units::g * v * 200));
    CHECK(r.audit.aero == Approx(0.5 * 1.2 * 0.65 * v * v * v * 200));
    CHECK(r.audit.friction_brakes == Approx(0.0));
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("a cold engine burns more than a hot one, and warms up") {
    const Cycle c = constant(50, 601);
    const auto cold = ConventionalProblem(test_car(), c, SimOptions{false, 298.15}).evaluate();
    const auto warm = ConventionalProblem(test_car(), c, hot()).evaluate();
    CHECK(cold.totals.fuel_kg > warm.totals.fuel_kg * 1.01);
    CHECK(cold.totals.final_engine_temperature_k > 298.15 + 10);
    CHECK(cold.audit.closure_rel() < 1e-12);
}

TEST_CASE("a car that cannot follow the cycle reports energy not supplied") {
    // 100 km/h up 30 %: far beyond 150 N·m.
    const auto r = ConventionalProblem(test_car(), constant(100, 61, 30), hot()).evaluate();
    CHECK(r.totals.energy_not_supplied_pct > 10);
    CHECK(std::isfinite(r.totals.fuel_kg));
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("overrun: fuel cut off in gear, brakes take the rest") {
    std::vector<double> v;
    for (int k = 0; k <= 20; ++k) v.push_back((100.0 - 4.0 * k) / 3.6);  // −1.11 m/s²
    const ConventionalProblem p(test_car(), Cycle::from_speeds("brake", 1.0, v), hot());
    History h;
    const auto r = p.simulate(h);
    int cut = 0;
    for (int k = 0; k < p.steps(); ++k) {
        CHECK(h.brake_power_w[static_cast<std::size_t>(k)] >= -1e-9);
        const auto i = static_cast<std::size_t>(k);
        if (h.engine_mode[i] != static_cast<int>(EngineMode::drive)) continue;
        if (h.brake_power_w[i] > 1e-9) {  // braking harder than the engine drags: fuel cut, motoring torque
            CHECK(h.fuel_rate_kg_s[i] == 0.0);
            CHECK(h.engine_torque_nm[i] == Approx(-20.0));
            ++cut;
        } else {  // gentle deceleration: the engine alone holds the trace
            CHECK(h.engine_torque_nm[i] > -20.0);
        }
    }
    CHECK(cut > 10);
    CHECK(r.audit.friction_brakes > 0);
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("launch: the clutch slips below its engage speed and the slip is a loss") {
    std::vector<double> v;
    for (int k = 0; k <= 10; ++k) v.push_back(k * 1.0 / 3.6 * 3.0);
    const ConventionalProblem p(test_car(), Cycle::from_speeds("launch", 1.0, v), hot());
    History h;
    const auto r = p.simulate(h);
    CHECK(h.engine_mode[0] == static_cast<int>(EngineMode::slip));
    CHECK(h.engine_speed_rad_s[0] == Approx(units::rpm_to_rad_s(1000)));
    CHECK(r.audit.clutch_slip > 0);
    CHECK(r.audit.closure_rel() < 1e-12);
}

TEST_CASE("evaluate and simulate agree, repeated evaluations are identical") {
    const ConventionalProblem p(test_car(), Cycle::load(test::source("cycles/nedc.csv")));
    History h;
    const auto a = p.evaluate(), b = p.simulate(h), c = p.evaluate();
    CHECK(a.totals.fuel_kg == b.totals.fuel_kg);
    CHECK(a.totals.fuel_kg == c.totals.fuel_kg);
    double sum = 0;
    for (double f : h.fuel_rate_kg_s) sum += f;
    CHECK(sum == Approx(a.totals.fuel_kg));
}

TEST_CASE("energy audit closes on every shipped cycle for every preset, cold and hot") {
    data::set_root(test::source(""));
    for (const auto& v : data::vehicle_presets()) {
        if (architecture_of(data::vehicle_path(v)) != Architecture::conventional) continue;
        const auto car = io::load_conventional_car(data::vehicle_path(v));
        for (const auto& c : data::cycle_presets()) {
            const auto cycle = Cycle::load(data::cycle_path(c));
            for (bool warm : {false, true}) {
                const auto r = ConventionalProblem(car, cycle, SimOptions{warm, 298.15}).evaluate();
                INFO(v << " / " << c << (warm ? " hot" : " cold"));
                CHECK(r.audit.closure_rel() < 1e-9);
                CHECK(r.audit.friction_brakes >= 0);
                CHECK(r.audit.gearbox_losses > 0);
                // A cycle from rest to rest stores no kinetic energy.
                CHECK(std::abs(r.audit.kinetic) < 1e-6 * r.audit.fuel_chemical);
                CHECK(r.audit.rolling == Approx(car.body.rolling_resistance * car.body.mass_kg * units::g *
                                                cycle.distance()));
            }
        }
    }
}

TEST_CASE("Stop&Start saves fuel on NEDC") {
    data::set_root(test::source(""));
    const auto cycle = Cycle::load(data::cycle_path("nedc"));
    for (std::string v : {"conventional-ci", "conventional-si"}) {
        const double base = ConventionalProblem(io::load_conventional_car(data::vehicle_path(v)), cycle).evaluate().totals.fuel_kg;
        const double ss =
            ConventionalProblem(io::load_conventional_car(data::vehicle_path(v + "-ss")), cycle).evaluate().totals.fuel_kg;
        CHECK(ss < base * 0.99);
    }
}

TEST_CASE("the gear schedule never turns the engine beyond its limit within a step") {
    // A hard acceleration can cross the limit between a step's ends in a gear whose mean speed
    // is still below it (US06 at 139 s in first gear): the schedule takes the next gear up.
    data::set_root(test::source(""));
    for (const char* v : {"conventional-ci", "conventional-si"}) {
        const auto car = io::load_conventional_car(data::vehicle_path(v));
        for (const auto& c : data::cycle_presets()) {
            const Cycle cycle = Cycle::load(data::cycle_path(c));
            const ConventionalProblem p(car, cycle, SimOptions{});
            for (int k = 0; k < p.steps(); ++k) {
                const auto& s = p.demand()[static_cast<std::size_t>(k)];
                if (s.mode != EngineMode::drive && s.mode != EngineMode::slip) continue;
                const double top = std::max(cycle.speed[static_cast<std::size_t>(k)], cycle.speed[static_cast<std::size_t>(k) + 1]);
                CHECK(top / car.wheel.dynamic_radius * car.overall_ratio(s.gear - 1) <= car.engine.max_speed());
            }
        }
    }
    const auto ci = io::load_conventional_car(data::vehicle_path("conventional-ci"));
    const ConventionalProblem us06(ci, Cycle::load(data::cycle_path("us06")), SimOptions{});
    CHECK(us06.demand()[139].mode == EngineMode::drive);
    CHECK(us06.demand()[139].gear == 2);
}

TEST_CASE("ambient temperature outside [223.15, 333.15] K is an InputError, with a hint for °C") {
    for (double bad : {std::nan(""), -20.0, 0.0, 5000.0, std::numeric_limits<double>::infinity()}) {
        SimOptions o;
        o.ambient_k = bad;
        CHECK_THROWS_WITH_AS(ConventionalProblem(test_car(), constant(50, 10), o),
                             doctest::Contains("options: ambient_k: must be in [223.15, 333.15] K"), InputError);
    }
    SimOptions o;
    o.ambient_k = -20;
    CHECK_THROWS_WITH_AS(o.validate(), doctest::Contains("(got -20; a temperature in °C?)"), InputError);
    o.ambient_k = 223.15;
    CHECK_NOTHROW(o.validate());
}

TEST_CASE("accessories beyond the engine's power: the traction shortfall stays within the demand") {
    auto c = test_car();
    c.auxiliary_power = 1e7;
    const ConventionalProblem p(c, Cycle::load(test::source("cycles/nedc.csv")));
    const Result r = p.evaluate();
    CHECK(r.totals.not_supplied_j <= r.totals.required_energy_j);
    CHECK(r.totals.energy_not_supplied_pct <= 100.0);
    CHECK(r.audit.not_supplied > r.totals.not_supplied_j);  // the accessories' shortfall is in the balance
    CHECK(r.audit.closure_rel() < 1e-9);
}

TEST_CASE("the thermal tables are shared by equal constants, equal to a fresh tabulation, and follow a change") {
    const Engine& e = test_car().engine;
    const Gearbox& gb = test_car().gearbox;
    const auto fresh = detail::tabulate(150.0, e.warmup.warm_temperature_k, [&](double th) { return e.cold_friction_factor(th); });
    for (int i = 0; i < 2; ++i) {  // the first call fills the cache, the second reads it
        CHECK(detail::cold_friction_table(e, 150.0).values() == fresh.values());
        CHECK(detail::cold_friction_table(e, 150.0).axis().points() == fresh.axis().points());
    }
    Engine steeper = e;
    steeper.warmup.cold_friction_exponent += 1;
    CHECK(detail::cold_friction_table(steeper, 150.0).values() != fresh.values());
    CHECK(detail::cold_friction_table(e, 223.15).axis().front() == 223.15);
    const auto weight = detail::tabulate(150.0, 500.0, [&](double th) { return gb.temperature_weight(th); });
    CHECK(detail::gearbox_weight_table(gb).values() == weight.values());
    Gearbox warmer = gb;
    warmer.theta_2 += 10;
    CHECK(detail::gearbox_weight_table(warmer).values() != weight.values());
}

namespace {
bool same_bits(double a, double b) { return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b); }

/// The fixed point as the conventional car's build wrote it before the batches: six sweeps
/// from 0.95, the drag's input torque where the engine would fall below its motoring torque.
double six_sweeps(const Table2D& map, double w_in, double p_gear, double extra, const detail::OverrunDrag* drag) {
    double eps = 0.95;
    for (int it = 0; it < 6; ++it) {
        const double p_mesh = p_gear >= 0 ? p_gear / eps : p_gear * eps;
        double t_in = (p_mesh + extra) / w_in;
        if (drag && (t_in * w_in * drag->slip + drag->p_engine_fixed) / drag->w_e < drag->t_mot)
            t_in = (drag->t_mot * drag->w_e - drag->p_engine_fixed) / (drag->slip * w_in);
        eps = map.at(map.x().locate(w_in, OutOfRange::clamp), map.y().locate(std::abs(t_in), OutOfRange::clamp));
    }
    return eps;
}
}  // namespace

TEST_CASE("batched gear efficiencies are the six sweeps bit for bit, with and without the drag, on every path") {
    data::set_root(test::source(""));
    const Gearbox gb = io::load_conventional_car(data::vehicle_path("conventional-si")).gearbox;
    // A map on a non-uniform torque axis takes the reference path.
    const Table2D& m = gb.efficiency_1[1];
    std::vector<double> torque = m.y().points();
    torque[1] *= 0.7;
    const Table2D uneven(m.x(), Axis(torque), m.values());
    struct Case {
        double w_in, p_gear, extra;
        detail::OverrunDrag drag;
    };
    std::vector<Case> cases;
    std::uint64_t seed = 12345;
    auto uniform = [&](double lo, double hi) {
        seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
        return lo + (hi - lo) * static_cast<double>(seed >> 11) / 9007199254740992.0;
    };
    for (int i = 0; i < 500; ++i) {
        // Traction and overrun, shaft spin-up and run-down, speeds across and beyond the map,
        // drags that never, sometimes and always hold.
        const double w_in = i == 0 ? 0.0 : uniform(5, 800);
        cases.push_back({w_in, uniform(-40000, 60000), uniform(-3000, 3000),
                         {uniform(1.0, 1.5), uniform(-2000, 3000), uniform(80, 600), uniform(-40, 5)}});
    }
    for (const int width : {0, 2}) {
        detail::GearEfficiencies::force_vector_width(width);
        for (const bool dragged : {false, true}) {
            const std::size_t n = cases.size();
            std::vector<double> e1(n), e2(n), e3(n), e4(n);
            detail::GearEfficiencies batch;
            for (std::size_t i = 0; i < n; ++i) {
                const Case& c = cases[i];
                const std::size_t g = i % gb.efficiency_1.size();
                const Table2D& a = gb.efficiency_1[g];
                const Table2D& b = i % 7 == 3 ? uneven : gb.efficiency_2[g];
                if (dragged) batch.add(a, b, c.w_in, c.p_gear, c.extra, c.drag, &e1[i], &e2[i]);
                else batch.add(a, b, c.w_in, c.p_gear, c.extra, &e1[i], &e2[i]);
                e3[i] = six_sweeps(a, c.w_in, c.p_gear, c.extra, dragged ? &c.drag : nullptr);
                e4[i] = six_sweeps(b, c.w_in, c.p_gear, c.extra, dragged ? &c.drag : nullptr);
            }
            batch.flush();
            int differ = 0;
            for (std::size_t i = 0; i < n; ++i) differ += !same_bits(e1[i], e3[i]) + !same_bits(e2[i], e4[i]);
            CAPTURE(width);
            CAPTURE(dragged);
            CHECK(differ == 0);
            if (!dragged)  // the scalar reference too, where it is defined (ω_in > 0)
                for (std::size_t i = 1; i < n; ++i)
                    CHECK(same_bits(e1[i], detail::gear_efficiency(gb.efficiency_1[i % gb.efficiency_1.size()], cases[i].w_in,
                                                                   cases[i].p_gear, cases[i].extra)));
        }
    }
    detail::GearEfficiencies::force_vector_width(0);
}

TEST_CASE("the build's shortcuts give the components' own values: engine curves, gearbox thermal steps") {
    const Engine& e = test_car().engine;
    const Gearbox& gb = test_car().gearbox;
    Engine other = e;  // a full-load curve on its own axis: looked up on its own
    std::vector<double> speeds = e.full_load.axis().points();
    for (double& w : speeds) w *= 1.01;
    other.full_load = Table1D(Axis(speeds), e.full_load.values());
    for (const Engine* engine : {&e, static_cast<const Engine*>(&other)}) {
        const detail::EngineCurves curves(*engine);
        for (double w = 0; w < 1.2 * engine->max_speed(); w += 3.7) {
            AxisPos p;
            double t_max, t_mot, t_fr;
            curves.at(w, p, t_max, t_mot, t_fr);
            const AxisPos q = engine->fuel.x().locate(w, OutOfRange::clamp);
            CHECK((p.i == q.i && same_bits(p.w, q.w)));
            CHECK(same_bits(t_max, engine->max_torque(w)));
            CHECK(same_bits(t_mot, engine->motoring_torque(w)));
            CHECK(same_bits(t_fr, engine->warmup.cold_friction_torque(w)));
        }
    }
    detail::GearboxThermalSteps steps(gb, 298.15, 1.0);
    for (const double v : {0.0, 0.0, 3.5, 3.5, 12.25, 0.0, 12.25, 30.0}) {
        const ThermalStep a = steps.at(v);
        const ThermalStep b = ThermalStep::exact(gb.conductance(v), gb.thermal.thermal_capacity_j_per_k, 298.15, 1.0);
        CHECK((same_bits(a.decay, b.decay) && same_bits(a.offset, b.offset) && same_bits(a.gain, b.gain)));
    }
}
