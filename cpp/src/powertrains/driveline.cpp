#include "driveline.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>

#include "hev/errors.hpp"

namespace hev::detail {

void check_cycle(const Cycle& c) {
    if (c.steps() < 1) throw InputError(c.name, "speed", "a cycle needs at least one step");
    if (!(std::isfinite(c.dt) && c.dt > 0)) throw InputError(c.name, "dt", "must be finite and > 0");
    if (c.grade.size() != c.speed.size()) throw InputError(c.name, "grade", "needs one value per speed sample");
    if (!c.gear.empty() && c.gear.size() != c.speed.size()) throw InputError(c.name, "gear", "needs one value per speed sample");
    for (std::size_t i = 0; i < c.speed.size(); ++i)
        if (!(std::isfinite(c.speed[i]) && c.speed[i] >= 0 && std::isfinite(c.grade[i])))
            throw InputError(c.name, "sample " + std::to_string(i), "speed must be finite and >= 0, grade finite");
}

int schedule_gear(const ConventionalCar& car, double v, double p_wheel, double v_top) {
    const auto& e = car.engine;
    const auto& gb = car.gearbox;
    if (gb.gearless()) return 0;  // one "gear"
    const double radius = car.wheel.dynamic_radius;
    auto w_in = [&](int g) { return v / radius * car.overall_ratio(g); };
    auto overspeeds = [&](int g) { return v_top / radius * car.overall_ratio(g) > e.max_speed(); };
    auto load_ok = [&](int g) {
        const double w = w_in(g);
        const double p = std::max(p_wheel, 0.0) / (car.final_drive_efficiency * 0.95) + car.auxiliary_power;
        return p / w <= car.shift.max_load_fraction * e.max_torque(w);
    };
    for (int g = gb.gears() - 1; g >= 0; --g) {
        const double w = w_in(g);
        if (!overspeeds(g) && w >= car.shift.min_engine_speed && load_ok(g)) return g;
    }
    if (w_in(0) < car.shift.min_engine_speed) return 0;  // launch speeds
    int best = 0;
    double best_p = -1;
    for (int g = 0; g < gb.gears(); ++g) {
        const double w = w_in(g);
        if (w < e.idle_speed || overspeeds(g)) continue;
        const double p = e.max_torque(w) * w;
        if (p > best_p) best_p = p, best = g;
    }
    return best;
}

double gear_efficiency(const Table2D& map, double w_in, double p_gear, double extra_power) {
    double eps = 0.95;
    for (int it = 0; it < 6; ++it) {
        const double p_mesh = p_gear >= 0 ? p_gear / eps : p_gear * eps;
        eps = map(w_in, std::abs(p_mesh + extra_power) / w_in);
    }
    return eps;
}

namespace {

/// Tables by the exact bits of the values they are made of, the most recently used first.
class TableCache {
public:
    template <class Make>
    Table1D get(const std::vector<double>& inputs, Make make) {
        std::vector<std::uint64_t> key(inputs.size());
        std::transform(inputs.begin(), inputs.end(), key.begin(), [](double x) { return std::bit_cast<std::uint64_t>(x); });
        {
            const std::lock_guard lock(mutex_);
            for (auto it = entries_.begin(); it != entries_.end(); ++it)
                if (it->first == key) {
                    entries_.splice(entries_.begin(), entries_, it);
                    return *it->second;
                }
        }
        auto table = std::make_shared<const Table1D>(make());
        const std::lock_guard lock(mutex_);
        entries_.emplace_front(std::move(key), table);
        if (entries_.size() > capacity) entries_.pop_back();
        return *table;
    }

private:
    static constexpr std::size_t capacity = 32;
    std::mutex mutex_;
    std::list<std::pair<std::vector<std::uint64_t>, std::shared_ptr<const Table1D>>> entries_;
};

}  // namespace

Table1D cold_friction_table(const Engine& engine, double from) {
    static TableCache cache;
    const auto& wu = engine.warmup;
    return cache.get({from, wu.warm_temperature_k, wu.cold_temperature_k, wu.cold_friction_exponent}, [&] {
        return tabulate(from, wu.warm_temperature_k, [&](double th) { return engine.cold_friction_factor(th); });
    });
}

Table1D gearbox_weight_table(const Gearbox& gearbox) {
    static TableCache cache;
    return cache.get({gearbox.theta_1, gearbox.theta_2}, [&] {
        return tabulate(150.0, 500.0, [&](double th) { return gearbox.temperature_weight(th); });
    });
}

}  // namespace hev::detail
