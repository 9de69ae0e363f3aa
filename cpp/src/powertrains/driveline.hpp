#pragma once
// Per-cycle demand computations that every powertrain with the manual gearbox shares.
// Internal to the powertrain implementations.
#include <cmath>
#include <vector>

#include "hev/powertrains/conventional.hpp"

namespace hev::detail {

/// The gear schedule of docs/models.md: highest gear keeping the engine above the shift speed
/// with torque within the load fraction; first gear at launch speeds; the gear with most power
/// when none meets the load. Gears count from 0. `v_top` is the step's highest speed: no gear
/// may turn the engine beyond its limit anywhere in the step.
int schedule_gear(const ConventionalCar& car, double v, double p_wheel, double v_top);

/// Gearbox input-shaft speed [rad/s] in gear g (from 0) at vehicle speed v [m/s]: through the
/// ratios, or the fixed speed of a gearless box.
inline double input_speed(const ConventionalCar& car, int g, double v) {
    return car.gearbox.gearless() ? car.gearbox.fixed_input_speed : v / car.wheel.dynamic_radius * car.overall_ratio(g);
}

/// Gearbox efficiency at one reference map for mesh power flowing out at p_gear (reverse when
/// negative), with `extra_power` on the input shaft: the fixed point of the map over input
/// torque T_in = |p_mesh(ε) + extra|/ω_in.
double gear_efficiency(const Table2D& map, double w_in, double p_gear, double extra_power);

/// Throws InputError unless `cycle` is one a kernel can run: at least one step, per-sample
/// grade (and gear, when given) as long as the speeds, finite values, dt > 0. Cycle::load and
/// from_speeds check more; this guards Cycle objects assembled by hand.
void check_cycle(const Cycle& cycle);

/// A function of temperature tabulated on a uniform 0.05 K grid (O(1) lookups in kernels).
/// At least 2 and at most 200,001 points (a range beyond 10,000 K gets a coarser grid, which
/// only validated inputs never reach); `from` < `to`, both finite.
template <class F>
Table1D tabulate(double from, double to, F f) {
    const double cells = std::ceil((to - from) / 0.05);
    const int n = static_cast<int>(cells > 1.0 ? (cells < 200000.0 ? cells : 200000.0) : 1.0) + 1;
    std::vector<double> x(static_cast<std::size_t>(n)), y(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
        x[static_cast<std::size_t>(i)] = from + (to - from) * i / (n - 1);
        y[static_cast<std::size_t>(i)] = f(x[static_cast<std::size_t>(i)]);
    }
    return Table1D(Axis(std::move(x)), std::move(y));
}

/// Engine::cold_friction_factor tabulated (as `tabulate`) from `from` to the engine's θ_warm. The
/// table is a pure function of `from` and the warm-up constants the factor reads, so problems of
/// engines with equal constants share one computation (thread-safe; a few dozen kept).
Table1D cold_friction_table(const Engine& engine, double from);
/// Gearbox::temperature_weight tabulated over 150..500 K, shared likewise by θ_1 and θ_2.
Table1D gearbox_weight_table(const Gearbox& gearbox);

}  // namespace hev::detail
