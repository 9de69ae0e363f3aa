#include "hev/components/machine.hpp"

#include <algorithm>

#include "../json_reader.hpp"
#include "hev/units.hpp"

namespace hev {

Machine Machine::load(const std::filesystem::path& path) {
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-machine", 1);
    Machine m;
    m.name = r.has("name") ? r.text("name") : path.stem().string();
    m.inertia = r.non_negative("inertia_kg_m2");
    const Axis speed = r.axis("speed_rpm", units::rpm_to_rad_s(1.0));
    if (speed.front() != 0.0) r.fail("speed_rpm", "must start at 0");
    const Axis torque = r.axis("torque_nm");
    if (!(torque.front() < 0 && torque.back() > 0)) r.fail("torque_nm", "must span negative to positive torque");
    const auto ns = static_cast<std::size_t>(speed.size());
    auto eff = r.matrix("efficiency", ns, static_cast<std::size_t>(torque.size()));
    r.check_each("efficiency", eff, [](double v) { return v > 0 && v <= 1; }, "must be in (0, 1] (flattened index)");
    m.efficiency = Table2D(speed, torque, std::move(eff), r.file() + ": efficiency");
    auto tm = r.vector("max_motoring_torque_nm", ns);
    r.check_each("max_motoring_torque_nm", tm, [&](double v) { return v > 0 && v <= torque.back(); },
                 "must be > 0 and inside torque_nm");
    auto tg = r.vector("max_generating_torque_nm", ns);
    r.check_each("max_generating_torque_nm", tg, [&](double v) { return v > 0 && -v >= torque.front(); },
                 "must be > 0 (a magnitude) and inside torque_nm");
    m.max_motoring_torque = Table1D(speed, std::move(tm), r.file() + ": max_motoring_torque_nm");
    m.max_generating_torque = Table1D(speed, std::move(tg), r.file() + ": max_generating_torque_nm");
    r.finish();
    return m;
}

double Machine::electric_power(double w, double torque) const {
    const double p_mech = w * torque;
    const double eps = efficiency(w, torque);
    return p_mech >= 0 ? p_mech / eps : p_mech * eps;
}

double Machine::rated_power() const {
    double best = 0;
    const auto& x = max_motoring_torque.axis();
    for (int i = 0; i < x.size(); ++i) best = std::max(best, x[i] * max_motoring_torque.values()[static_cast<std::size_t>(i)]);
    return best;
}

bool Machine::feasible(double w, double torque) const {
    if (w < 0 || w > max_speed()) return false;
    return torque >= 0 ? torque <= max_motor_torque(w) : -torque <= max_generator_torque(w);
}

}  // namespace hev
