#include "hev/components/gearbox.hpp"

#include <algorithm>
#include <cmath>

#include "../json_reader.hpp"
#include "hev/units.hpp"

namespace hev {

Gearbox Gearbox::load(const std::filesystem::path& path) {
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-gearbox", 1);
    Gearbox g;
    g.name = r.has("name") ? r.text("name") : path.stem().string();
    g.ratios = r.vector("ratios");
    if (g.ratios.empty()) r.fail("ratios", "needs at least one gear");
    r.check_each("ratios", g.ratios, [](double v) { return v > 0; }, "must be > 0");
    for (std::size_t i = 1; i < g.ratios.size(); ++i)
        if (!(g.ratios[i] < g.ratios[i - 1]))
            r.fail("ratios[" + std::to_string(i) + "]", "must be below the previous gear's ratio");
    g.input_inertia = r.non_negative("input_inertia_kg_m2");
    g.output_inertia = r.non_negative("output_inertia_kg_m2");
    const auto temps = r.vector("efficiency_temperatures_k", 2);
    if (!(temps[0] > 0 && temps[0] < temps[1]))
        r.fail("efficiency_temperatures_k", "must be two temperatures, 0 < θ_1 < θ_2");
    g.theta_1 = temps[0];
    g.theta_2 = temps[1];
    const Axis speed = r.axis("input_speed_rpm", units::rpm_to_rad_s(1.0));
    const Axis torque = r.axis("input_torque_nm");
    if (torque.front() < 0) r.fail("input_torque_nm", "must be >= 0 (negative torque uses |T|)");
    const auto ns = static_cast<std::size_t>(speed.size()), nt = static_cast<std::size_t>(torque.size());

    const auto& eff = r.node("efficiency");
    if (!eff.is_array() || eff.size() != g.ratios.size())
        r.fail("efficiency", "must hold one entry per gear (" + std::to_string(g.ratios.size()) + ")");
    for (std::size_t k = 0; k < g.ratios.size(); ++k) {
        const std::string key = "efficiency[" + std::to_string(k) + "]";
        if (!eff[k].is_array() || eff[k].size() != 2) r.fail(key, "must hold two maps, at θ_1 and θ_2");
        for (std::size_t t = 0; t < 2; ++t) {
            // Re-wrap the sub-array so that the matrix reader names the exact position.
            const std::string slot = "[" + std::to_string(t) + "]";
            nlohmann::json holder = {{slot, eff[k][t]}};
            io::JsonReader sub(r.file(), r.field(key), &holder, nullptr);
            auto v = sub.matrix(slot, ns, nt);
            sub.check_each(slot, v, [](double x) { return x > 0 && x <= 1; }, "must be in (0, 1] (flattened index)");
            (t == 0 ? g.efficiency_1 : g.efficiency_2).emplace_back(speed, torque, std::move(v), r.file() + ": " + key);
        }
    }
    const auto th = r.object("thermal");
    g.thermal.thermal_capacity_j_per_k = th.positive("thermal_capacity_j_per_k");
    g.thermal.engine_conductance_w_per_k = th.non_negative("engine_conductance_w_per_k");
    g.thermal.body_conductance_w_per_k = th.non_negative("body_conductance_w_per_k");
    g.thermal.air_conductance_w_per_k = th.positive("air_conductance_w_per_k");
    g.thermal.air_conductance_per_speed = th.non_negative("air_conductance_per_speed_w_s_per_m_k");
    th.finish();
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

double Gearbox::conductance(double v) const {
    return thermal.engine_conductance_w_per_k + thermal.body_conductance_w_per_k + thermal.air_conductance_w_per_k +
           thermal.air_conductance_per_speed * v;
}

double Gearbox::next_temperature(double theta, double theta_engine, double loss_power, double v, double ambient,
                                 double dt) const {
    const double k1 = thermal.engine_conductance_w_per_k;
    const double g = conductance(v);
    const double c = thermal.thermal_capacity_j_per_k;
    const double eq = (k1 * theta_engine + (g - k1) * ambient + loss_power) / g;
    return eq + (theta - eq) * std::exp(-g * dt / c);
}

}  // namespace hev
