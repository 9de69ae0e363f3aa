#include "hev/components/gearbox.hpp"

#include <algorithm>
#include <cmath>

#include "../json_reader.hpp"
#include "hev/units.hpp"

namespace hev {

namespace {
// More than any truck's range-and-splitter box (18 forward gears); the cycle files' gear column
// has the same bound.
constexpr std::size_t max_gears = 30;

void read_thermal(const io::JsonReader& r, Gearbox& g) {
    using io::Range;
    const auto th = r.object("thermal");
    g.thermal.thermal_capacity_j_per_k = th.in_range("thermal_capacity_j_per_k", Range::closed(100, 1e7));
    g.thermal.engine_conductance_w_per_k = th.in_range("engine_conductance_w_per_k", Range::closed(0, 10000));
    g.thermal.body_conductance_w_per_k = th.in_range("body_conductance_w_per_k", Range::closed(0, 10000));
    g.thermal.air_conductance_w_per_k = th.in_range("air_conductance_w_per_k", Range::left_open(0, 10000));
    g.thermal.air_conductance_per_speed =
        th.in_range("air_conductance_per_speed_w_s_per_m_k", Range::closed(0, 1000));
    th.finish();
}

void read_geared(const io::JsonReader& r, Gearbox& g) {
    using io::Range;
    g.ratios = r.vector_in("ratios", Range::closed(0.2, 50));
    if (g.ratios.empty()) r.fail("ratios", "needs at least one gear");
    if (g.ratios.size() > max_gears) r.fail("ratios", "holds at most " + std::to_string(max_gears) + " gears");
    for (std::size_t i = 1; i < g.ratios.size(); ++i)
        if (!(g.ratios[i] < g.ratios[i - 1]))
            r.fail("ratios[" + std::to_string(i) + "]", "must be below the previous gear's ratio");
    g.input_inertia = r.in_range("input_inertia_kg_m2", Range::closed(0, 50));
    g.output_inertia = r.in_range("output_inertia_kg_m2", Range::closed(0, 50));
    const auto temps = r.vector_in("efficiency_temperatures_k", 2, Range::kelvin_closed(200, 450));
    if (!(temps[0] < temps[1])) r.fail("efficiency_temperatures_k", "must be two temperatures, θ_1 < θ_2");
    g.theta_1 = temps[0];
    g.theta_2 = temps[1];
    const Axis speed = r.axis_in("input_speed_rpm", Range::closed(0, 30000), units::rpm_to_rad_s(1.0));
    const Axis torque = r.axis_in("input_torque_nm", Range::closed(0, 10000));
    const auto ns = static_cast<std::size_t>(speed.size()), nt = static_cast<std::size_t>(torque.size());

    const auto& eff = r.node("efficiency");
    if (!eff.is_array() || eff.size() != g.ratios.size())
        r.fail("efficiency", "must hold one entry per gear (" + std::to_string(g.ratios.size()) + ")");
    for (std::size_t k = 0; k < g.ratios.size(); ++k) {
        const std::string key = "efficiency[" + std::to_string(k) + "]";
        if (!eff[k].is_array() || eff[k].size() != 2) r.fail(key, "must hold two maps, at θ_1 and θ_2");
        for (std::size_t t = 0; t < 2; ++t) {
            // Re-wrap the sub-array so that the matrix reader names the exact position
            // efficiency[gear][temperature][speed][torque].
            const std::string slot = "[" + std::to_string(t) + "]";
            nlohmann::json holder = {{slot, eff[k][t]}};
            io::JsonReader sub(r.file(), r.field(key), &holder, nullptr);
            auto v = sub.matrix_in(slot, ns, nt, Range::closed(0.01, 1));
            (t == 0 ? g.efficiency_1 : g.efficiency_2).emplace_back(speed, torque, std::move(v), r.file() + ": " + key);
        }
    }
    read_thermal(r, g);
}

// The gearless form (docs/file-formats.md): one "gear" whose input shaft turns at a fixed speed
// while the car moves, with an efficiency that is constant or a curve over input torque and does
// not depend on temperature. Both reference maps are the same, so Eq. 3.9 leaves it unchanged and
// the kernels read it as they read a one-gear box.
void read_gearless(const io::JsonReader& r, Gearbox& g) {
    using io::Range;
    const double w_fixed = units::rpm_to_rad_s(r.in_range("fixed_input_speed_rpm", Range::left_open(0, 30000)));
    g.fixed_input_speed = w_fixed;
    g.ratios = {1.0};
    g.input_inertia = r.in_range("input_inertia_kg_m2", Range::closed(0, 50));
    g.output_inertia = r.in_range("output_inertia_kg_m2", Range::closed(0, 50));
    // The speed axis only spans the fixed speed: the map is read there and nowhere else.
    const Axis speed(std::vector<double>{0.0, 2.0 * w_fixed});
    Axis torque;
    std::vector<double> eps;
    if (r.node("efficiency").is_number()) {
        if (r.has("input_torque_nm")) r.fail("input_torque_nm", "goes with an efficiency curve, not a constant efficiency");
        torque = Axis(std::vector<double>{0.0, 10000.0});
        eps.assign(2, r.in_range("efficiency", Range::closed(0.01, 1)));
    } else {
        torque = r.axis_in("input_torque_nm", Range::closed(0, 10000));
        eps = r.vector_in("efficiency", static_cast<std::size_t>(torque.size()), Range::closed(0.01, 1));
    }
    std::vector<double> map(eps);
    map.insert(map.end(), eps.begin(), eps.end());
    g.efficiency_1 = {Table2D(speed, torque, std::move(map), r.file() + ": efficiency")};
    g.efficiency_2 = g.efficiency_1;
    if (r.has("thermal")) {
        read_thermal(r, g);
    } else {
        // No thermal data: the oil temperature is only reported (the efficiency ignores it); it
        // follows the air with a time constant of 10 s.
        g.thermal = GearboxThermal{1000.0, 0.0, 0.0, 100.0, 0.0};
    }
}

}  // namespace

Gearbox Gearbox::load(const std::filesystem::path& path) {
    // Physical ranges: docs/file-formats.md lists the same numbers.
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-gearbox", 1);
    Gearbox g;
    g.name = r.has("name") ? r.text("name") : path.stem().string();
    const std::string form = r.has("form") ? r.choice("form", {"geared", "gearless"}) : "geared";
    if (form == "geared") read_geared(r, g);
    else read_gearless(r, g);
    r.finish();
    return g;
}

double Gearbox::temperature_weight(double theta) const {
    return std::log(theta / theta_1) / std::log(theta_2 / theta_1);
}

double Gearbox::efficiency(int gear, double torque_in, double w_in, double theta) const {
    const auto k = static_cast<std::size_t>(gear);
    const double t = std::abs(torque_in);
    return blend(efficiency_1[k](w_in, t), efficiency_2[k](w_in, t), temperature_weight(theta));
}

double Gearbox::next_temperature(double theta, double theta_engine, double loss_power, double v, double ambient,
                                 double dt) const {
    const double k1 = thermal.engine_conductance_w_per_k;
    const double g = conductance(v);
    const double c = thermal.thermal_capacity_j_per_k;
    const double eq = (k1 * theta_engine + (g - k1) * ambient + loss_power) / g;
    return eq + (theta - eq) * std::exp(-g * dt / c);
}

double Gearbox::temperature_rate(double theta, double theta_engine, double loss_power, double v,
                                 double ambient) const {
    const double k1 = thermal.engine_conductance_w_per_k;
    const double g = conductance(v);
    return (k1 * (theta_engine - theta) + loss_power - (g - k1) * (theta - ambient)) / thermal.thermal_capacity_j_per_k;
}

}  // namespace hev
