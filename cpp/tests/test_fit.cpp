// Fitting measured data: an engine map rebuilt from noisy points sampled off a shipped map, the
// gearbox thermal coefficients recovered from the kernel's own temperature history, bad data.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include "hev/components/engine.hpp"
#include "hev/cycle.hpp"
#include "hev/errors.hpp"
#include "hev/io/fit.hpp"
#include "hev/io/vehicle.hpp"
#include "hev/simulation.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;

namespace {

const auto shipped_engine = test::source("maps/engine_ci_1p7l.json");

/// `count` points at random speed and torque in [0, full load], fuel and NOx off the engine's
/// maps times (1 + noise·N(0, 1)).
fit::BenchPoints sample_points(const Engine& e, int count, double noise, unsigned seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0, 1);
    std::normal_distribution<double> g(0, 1);
    fit::BenchPoints p;
    p.file = "sampled";
    for (int i = 0; i < count; ++i) {
        const double w = e.min_speed() + u(rng) * (e.max_speed() - e.min_speed());
        const double t = u(rng) * e.max_torque(w);
        p.speed_rpm.push_back(units::rad_s_to_rpm(w));
        p.torque_nm.push_back(t);
        p.fuel_g_per_s.push_back(std::max(0.0, e.fuel(w, t)) * 1e3 * (1 + noise * g(rng)));
        p.nox_mg_per_s.push_back(std::max(0.0, e.nox(w, t)) * 1e6 * (1 + noise * g(rng)));
    }
    return p;
}

fit::TorqueCurves curves_of(const Engine& e) {
    fit::TorqueCurves c;
    c.file = "curves";
    for (int i = 0; i < e.fuel.x().size(); ++i) {
        const double w = e.fuel.x()[i];
        c.speed_rpm.push_back(units::rad_s_to_rpm(w));
        c.full_load_nm.push_back(e.max_torque(w));
        c.motoring_nm.push_back(e.motoring_torque(w));
    }
    return c;
}

double nedc_fuel(const ConventionalCar& car) {
    return simulate_default(car, Cycle::load(test::source("cycles/nedc.csv")), SimOptions{}, false).result.totals.fuel_kg;
}

template <class F>
std::string error_of(F&& f) {
    try {
        f();
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}

}  // namespace

TEST_CASE("an engine map fitted to 300 noisy points off the shipped CI map gives its NEDC fuel within 1 %") {
    const Engine shipped = Engine::load(shipped_engine);
    const auto points = sample_points(shipped, 300, 0.01, 7);
    const auto fitted = fit::fit_engine(points, curves_of(shipped));
    CHECK(fitted.nox_mg_per_s.has_value());
    // Cross-validation: about the 1 % noise (relative misfit), and it chose an inner lambda.
    CHECK(fitted.fuel_g_per_s.cv_rms < 0.05);
    CHECK(fitted.fuel_g_per_s.smoothing > fitted.smoothing_candidates.front());
    CHECK(fitted.fuel_g_per_s.smoothing < fitted.smoothing_candidates.back());
    const auto out = test::temp_dir() / "fitted_engine.json";
    fit::write_engine(fitted, shipped_engine, out, "fitted CI", "points.csv");
    const Engine loaded = Engine::load(out);  // the shipped loader reads it
    CHECK(loaded.name == "fitted CI");
    CHECK(loaded.idle_speed == doctest::Approx(shipped.idle_speed));

    auto car = io::load_conventional_car(test::source("maps/vehicles/conventional-ci.json"));
    const double reference = nedc_fuel(car);
    car.engine = loaded;
    const double rebuilt = nedc_fuel(car);
    MESSAGE("NEDC fuel: shipped map " << reference * 1e3 << " g, fitted " << rebuilt * 1e3 << " g ("
                                      << 100 * (rebuilt / reference - 1) << " %), CV RMS "
                                      << fitted.fuel_g_per_s.cv_rms << " at lambda " << fitted.fuel_g_per_s.smoothing);
    CHECK(std::abs(rebuilt / reference - 1) < 0.01);
}

TEST_CASE("bench points: missing columns, non-finite values, too few points, points beyond full load") {
    const auto c = test::write_file("curves.csv", "speed_rpm,full_load_torque_nm,motoring_torque_nm\n1000,200,-20\n4000,250,-40\n");
    const auto curves = fit::load_torque_curves(c);
    CHECK(curves.full_load_at(2500) == doctest::Approx(225));
    std::string rows;
    for (int i = 0; i < 25; ++i) rows += std::to_string(1000 + 100 * i) + "," + std::to_string(5 * i) + ",1.0\n";

    const auto missing = test::write_file("p_missing.csv", "speed_rpm,torque_nm\n1000,10\n");
    CHECK(error_of([&] { fit::load_bench_points(missing); }).find("p_missing.csv: line 1: missing column fuel_g_per_s") !=
          std::string::npos);
    const auto nan = test::write_file("p_nan.csv", "speed_rpm,torque_nm,fuel_g_per_s\n" + rows + "1000,nan,1\n");
    CHECK(error_of([&] { fit::load_bench_points(nan); }).find("p_nan.csv: line 27, torque_nm: must be finite") !=
          std::string::npos);
    const auto few = test::write_file("p_few.csv", "speed_rpm,torque_nm,fuel_g_per_s\n1000,10,1\n");
    CHECK(error_of([&] { fit::load_bench_points(few); }).find("p_few.csv: rows: needs at least 20 points") !=
          std::string::npos);
    const auto high = test::write_file("p_high.csv", "speed_rpm,torque_nm,fuel_g_per_s\n" + rows + "2000,300,2\n");
    const auto high_msg = error_of([&] { fit::fit_engine(fit::load_bench_points(high), curves); });
    CHECK(high_msg.find("p_high.csv: point 26, torque_nm: lies above the full-load torque") != std::string::npos);
    const auto slow = test::write_file("p_slow.csv", "speed_rpm,torque_nm,fuel_g_per_s\n" + rows + "500,10,1\n");
    CHECK(error_of([&] { fit::fit_engine(fit::load_bench_points(slow), curves); })
              .find("p_slow.csv: point 26, speed_rpm: must lie in the full-load curve's speed range") != std::string::npos);
    const auto unsorted = test::write_file("c_bad.csv", "speed_rpm,full_load_torque_nm,motoring_torque_nm\n2000,200,-20\n1000,250,-40\n");
    CHECK(error_of([&] { fit::load_torque_curves(unsorted); }).find("c_bad.csv: line 3, speed_rpm: must increase strictly") !=
          std::string::npos);
    // A semicolon CSV with decimal commas (spreadsheets) reads the same numbers.
    const auto semi = test::write_file("c_semi.csv", "\xEF\xBB\xBFspeed_rpm;full_load_torque_nm;motoring_torque_nm\n1000;200,5;-20\n4000;250;-40\n");
    CHECK(fit::load_torque_curves(semi).full_load_nm[0] == doctest::Approx(200.5));
}

namespace {

/// The kernel's gearbox losses per step, from its history: the wheel power through the final
/// drive and the gearbox at the step's efficiency (the kernel's own power flow).
std::vector<double> gearbox_losses(const History& h, double eps_fd) {
    std::vector<double> loss;
    for (std::size_t k = 0; k < h.time_s.size(); ++k) {
        const double p_wd = h.wheel_power_w[k] + h.brake_power_w[k];
        const double eps = h.gearbox_efficiency[k];
        const double p_gear = p_wd >= 0 ? p_wd / eps_fd : p_wd * eps_fd;
        const double p_mesh = p_gear >= 0 ? p_gear / eps : p_gear * eps;
        const bool running = h.engine_mode[k] != static_cast<int>(EngineMode::off) &&
                             h.engine_mode[k] != static_cast<int>(EngineMode::idle);
        loss.push_back(running ? std::abs(p_mesh - p_gear) : 0.0);
    }
    return loss;
}

fit::ThermalTrace kernel_trace(const ConventionalCar& car, const std::string& cycle) {
    const auto run = simulate_default(car, Cycle::load(test::source("cycles/" + cycle + ".csv")), SimOptions{}, true);
    const auto& h = run.history;
    fit::ThermalTrace tr;
    tr.file = cycle;
    tr.time_s = h.time_s;
    for (double v : h.speed_m_s) tr.speed_kmh.push_back(units::m_s_to_kmh(v));
    tr.gearbox_loss_w = gearbox_losses(h, car.final_drive_efficiency);
    tr.engine_k = h.engine_temperature_k;
    tr.gearbox_k = h.gearbox_temperature_k;
    tr.ambient_k.assign(h.time_s.size(), SimOptions{}.ambient_k);
    return tr;
}

}  // namespace

TEST_CASE("the gearbox thermal fit recovers k1, k3 + k4 and k4' within 5 % from the kernel's history with noise") {
    const auto car = io::load_conventional_car(test::source("maps/vehicles/conventional-ci.json"));
    const auto& known = car.gearbox.thermal;
    auto tr = kernel_trace(car, "wltc-3b");
    fit::GearboxThermalFit truth;
    truth.capacity_j_per_k = known.thermal_capacity_j_per_k;
    truth.engine_conductance = known.engine_conductance_w_per_k;
    truth.still_air_and_body_conductance = known.body_conductance_w_per_k + known.air_conductance_w_per_k;
    truth.conductance_per_speed = known.air_conductance_per_speed;
    // The losses read back from the history reproduce the kernel's gearbox temperature.
    const auto replay = fit::gearbox_temperature(tr, truth, tr.gearbox_k.front());
    double worst = 0;
    for (std::size_t k = 0; k < replay.size(); ++k) worst = std::max(worst, std::abs(replay[k] - tr.gearbox_k[k]));
    CHECK(worst < 1e-6);
    CHECK(tr.gearbox_k.back() - tr.gearbox_k.front() > 5);

    std::mt19937_64 rng(3);
    std::normal_distribution<double> noise(0, 0.05);  // a thermocouple's 0.05 K
    for (double& t : tr.gearbox_k) t += noise(rng);
    for (const bool hold_capacity : {true, false}) {
        CAPTURE(hold_capacity);
        const auto f = hold_capacity ? fit::fit_gearbox_thermal(tr, known.thermal_capacity_j_per_k) : fit::fit_gearbox_thermal(tr);
        MESSAGE("C " << f.capacity_j_per_k << " k1 " << f.engine_conductance << " k3+k4 " << f.still_air_and_body_conductance
                     << " k4' " << f.conductance_per_speed << " RMS " << f.rms_k << " K");
        CHECK(f.capacity_j_per_k == doctest::Approx(truth.capacity_j_per_k).epsilon(0.05));
        CHECK(f.engine_conductance == doctest::Approx(truth.engine_conductance).epsilon(0.05));
        CHECK(f.still_air_and_body_conductance == doctest::Approx(truth.still_air_and_body_conductance).epsilon(0.05));
        CHECK(f.conductance_per_speed == doctest::Approx(truth.conductance_per_speed).epsilon(0.05));
        CHECK(f.rms_k < 0.07);  // the noise, not a misfit
    }
}

TEST_CASE("gearbox traces: missing columns, temperatures not in kelvin, time running backwards") {
    const std::string head = "time_s,speed_kmh,gearbox_loss_w,engine_temperature_k,gearbox_temperature_k,ambient_temperature_k\n";
    std::string rows;
    for (int i = 0; i < 30; ++i) rows += std::to_string(i) + ",50,300,350," + std::to_string(300 + i) + ",298\n";
    const auto missing = test::write_file("t_missing.csv", "time_s,speed_kmh\n0,1\n");
    CHECK(error_of([&] { fit::load_thermal_trace(missing); }).find("t_missing.csv: line 1: missing column gearbox_loss_w") !=
          std::string::npos);
    const auto celsius = test::write_file("t_celsius.csv", head + rows + "30,50,300,90,330,298\n");
    CHECK(error_of([&] { fit::load_thermal_trace(celsius); })
              .find("t_celsius.csv: line 32, engine_temperature_k: must be in [200, 450] K") != std::string::npos);
    const auto back = test::write_file("t_back.csv", head + rows + "3,50,300,350,330,298\n");
    CHECK(error_of([&] { fit::load_thermal_trace(back); }).find("t_back.csv: line 32, time_s: must increase strictly") !=
          std::string::npos);
    CHECK_NOTHROW(fit::load_thermal_trace(test::write_file("t_ok.csv", head + rows)));
}
