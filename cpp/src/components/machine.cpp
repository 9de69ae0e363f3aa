#include "hev/components/machine.hpp"

#include <algorithm>

#include "../json_reader.hpp"
#include "hev/units.hpp"

namespace hev {

Machine Machine::load(const std::filesystem::path& path) {
    // Physical ranges: docs/file-formats.md lists the same numbers.
    using io::Range;
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-machine", 1);
    Machine m;
    m.name = r.has("name") ? r.text("name") : path.stem().string();
    m.inertia = r.in_range("inertia_kg_m2", Range::closed(0, 50));
    const Axis speed = r.axis_in("speed_rpm", Range::closed(0, 30000), units::rpm_to_rad_s(1.0));
    if (speed.front() != 0.0) r.fail("speed_rpm", "must start at 0");
    const Axis torque = r.axis_in("torque_nm", Range::closed(-10000, 10000));
    if (!(torque.front() < 0 && torque.back() > 0)) r.fail("torque_nm", "must span negative to positive torque");
    // Without a 0 node the map blends motoring and generating efficiency across T = 0, where
    // P_elec switches between P/ε and P·ε.
    if (std::find(torque.points().begin(), torque.points().end(), 0.0) == torque.points().end())
        r.fail("torque_nm", "must contain 0 (motoring and generating efficiency meet there)");
    const auto ns = static_cast<std::size_t>(speed.size());
    auto eff = r.matrix_in("efficiency", ns, static_cast<std::size_t>(torque.size()), Range::closed(0.01, 1));
    m.efficiency = Table2D(speed, torque, std::move(eff), r.file() + ": efficiency");
    auto tm = r.vector_in("max_motoring_torque_nm", ns, Range::left_open(0, 10000));
    r.check_each("max_motoring_torque_nm", tm, [&](double v) { return v <= torque.back(); }, "must lie inside torque_nm");
    auto tg = r.vector_in("max_generating_torque_nm", ns, Range::left_open(0, 10000));
    r.check_each("max_generating_torque_nm", tg, [&](double v) { return -v >= torque.front(); },
                 "must lie inside torque_nm (a magnitude)");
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
