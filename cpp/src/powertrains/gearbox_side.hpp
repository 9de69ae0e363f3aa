#pragma once
// What the hybrids with one machine on the engine's side of the manual gearbox share: the P2
// (machine on the gearbox input shaft) and the BAS (machine on the crank through the belt). Their
// steps differ in where the machine turns and how the engine couples; the machine's electric
// power and the battery's limits (GearboxSideCore, hev/powertrains/parallel.hpp), the engine's
// best points, the gearbox oil and the recorded columns are the same physics, written once.
// Internal to the powertrain implementations.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <mutex>
#include <vector>

#include "hev/errors.hpp"
#include "hev/powertrains/parallel.hpp"

namespace hev::detail {

/// The engine's best hot points at speed w (SPEC §6.2–6.3): the highest fuel efficiency and the
/// highest power per NOx rate, searched on the fuel map's torque nodes refined 4× up to full load.
inline void search_best_points(const Engine& e, double w, EngineBestPoints& s) {
    const Axis& torque = e.fuel.y();
    const double t_max = e.max_torque(w);
    for (int j = 0; j + 1 < torque.size(); ++j)
        for (int q = 0; q < 4; ++q) {
            const double t = std::min(torque[j] + 0.25 * q * (torque[j + 1] - torque[j]), t_max);
            if (t <= 0) continue;
            const double p = t * w, fuel = e.fuel(w, t), nox = e.nox(w, t);
            if (fuel > 0 && p / (fuel * e.lhv_j_per_kg) > s.best_efficiency) {
                s.best_efficiency = p / (fuel * e.lhv_j_per_kg);
                s.best_power = p;
            }
            if (nox > 0 && p / nox > s.best_power_per_nox) {
                s.best_power_per_nox = p / nox;
                s.best_nox_power = p;
            }
        }
}

/// Every step's best points, searched at the first request (thread-safe) and shared by copies of
/// a problem: only strategies read them and they cost most of a demand's build.
struct BestPointsTable {
    std::once_flag once;
    std::vector<EngineBestPoints> points;

    /// Step k's points; `runs(step)` says where the engine can turn (elsewhere all zero).
    template <class Step, class Runs>
    const EngineBestPoints& at(const Engine& engine, const std::vector<Step>& steps, int k, Runs runs) {
        if (k < 0 || k >= static_cast<int>(steps.size())) throw InputError("best_points", "k", "must be a step of the cycle");
        std::call_once(once, [&] {
            points.resize(steps.size());
            for (std::size_t i = 0; i < steps.size(); ++i)
                if (runs(steps[i])) search_best_points(engine, steps[i].w_e, points[i]);
        });
        return points[static_cast<std::size_t>(k)];
    }
};

/// The state at the start of a cycle: engine and gearbox oil warm or at ambient, the engine at rest.
inline GearboxSideState initial_gearbox_side_state(const ConventionalCar& d, const HybridOptions& o, double soc) {
    const bool hot = o.sim.hot_start || o.quasi_static;
    const double amb = o.sim.ambient_k;
    GearboxSideState st{hot ? d.engine.warmup.warm_temperature_k : amb, hot ? d.gearbox.theta_2 : amb, {}, false, 0.0};
    st.battery.soc = soc;
    st.battery.temperature = amb;
    return st;
}

/// The gearbox oil over a step (Eq. 3.10): its loss plus k_1·(θ_ICE − θ_amb), from the engine's
/// temperature at the step's start.
template <class Step>
[[gnu::always_inline]] inline void heat_gearbox(const Step& s, GearboxSideState& st, double p_gb_loss, double k_engine_gb,
                                                double ambient) {
    st.gearbox_temperature = s.gearbox_thermal.next(st.gearbox_temperature, p_gb_loss + k_engine_gb * (st.engine_temperature - ambient));
}

/// The History columns both layouts fill alike (the engine mode and what is their own, they add).
template <class Step>
[[gnu::always_inline]] inline void record_gearbox_side(History& h, std::size_t i, const Step& s, const GearboxSideFlows& f,
                                                       const GearboxSideState& st) {
    h.brake_power_w[i] = f.p_brake;
    h.engine_speed_rad_s[i] = f.on ? s.w_e : 0.0;
    h.engine_torque_nm[i] = f.torque;
    h.gearbox_temperature_k[i] = st.gearbox_temperature;
    h.gearbox_efficiency[i] = f.eps;
    h.gear[i] = s.gear;
    h.machine_power_w[i] = f.p_em;
    h.machine_electric_power_w[i] = f.p_el;
}

}  // namespace hev::detail
