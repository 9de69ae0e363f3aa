#pragma once
// Per-cycle demand computations that every powertrain with the manual gearbox shares.
// Internal to the powertrain implementations.
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "hev/components/machine.hpp"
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
/// torque T_in = |p_mesh(ε) + extra|/ω_in, six sweeps from ε = 0.95.
double gear_efficiency(const Table2D& map, double w_in, double p_gear, double extra_power);

/// A conventional car's engine in gear with fuel cut-off allowed: where the engine torque the
/// mesh asks for, (T_in·ω_in·slip + P_fixed)/ω_e, falls below the motoring torque, the engine
/// drags at it and sets the input torque instead, (T_mot·ω_e − P_fixed)/(slip·ω_in).
struct OverrunDrag {
    double slip = 1;            ///< ω_e/ω_in
    double p_engine_fixed = 0;  ///< power the engine gives besides its shaft's [W]
    double w_e = 1;             ///< engine speed [rad/s]
    double t_mot = 0;           ///< motoring torque [N·m]
};
/// gear_efficiency with the input torque of each sweep under `drag`.
double gear_efficiency(const Table2D& map, double w_in, double p_gear, double extra_power, const OverrunDrag& drag);

/// Many gear_efficiency fixed points at once, each bit for bit the value gear_efficiency gives
/// (the same operations in the same order): the sweeps of a chain are a string of dependent
/// divisions and lookups, so chains are queued and swept side by side in blocks, where the
/// processor overlaps them and the arithmetic runs on vectors (as wide as the processor has).
/// Blocks hold one direction of power flow each, so that a sweep divides or multiplies by ε,
/// not both. Under a drag, a chain whose drag cannot matter is an ordinary one and one the drag
/// holds throughout needs a single lookup (its input torque does not depend on ε): the engine
/// torque the mesh asks for falls as ε rises, so the maps' value range settles which, for most steps.
class GearEfficiencies {
public:
    /// Queues gear_efficiency(map_1, ...) into *out_1 and gear_efficiency(map_2, ...) into
    /// *out_2 (written by flush() at the latest): a gear's maps at the two reference
    /// temperatures. The maps and the outputs must outlive the flush.
    void add(const Table2D& map_1, const Table2D& map_2, double w_in, double p_gear, double extra_power, double* out_1,
             double* out_2);
    /// The same under the engine's overrun drag.
    void add(const Table2D& map_1, const Table2D& map_2, double w_in, double p_gear, double extra_power,
             const OverrunDrag& drag, double* out_1, double* out_2);
    /// Solves every queued chain.
    void flush();

    /// Doubles per vector operation: 4 where the processor has AVX2, else 2 (SSE2).
    static int vector_width();
    /// Tests run the narrower path too: 2 forces SSE2, 0 returns to the widest.
    static void force_vector_width(int width);

    static constexpr int block = 32;  ///< chains swept side by side

    /// One block of chains as structure of arrays, so that the sweeps vectorise.
    struct Chains {
        alignas(64) double eps[block], p_gear[block], extra[block], w_in[block];
        alignas(64) double x0[block], inv_step[block], last_cell[block], speed_w[block];
        // Under a drag only: its constants and the input torque it sets.
        alignas(64) double slip[block], p_engine_fixed[block], w_e[block], t_mot[block], t_drag[block];
        const double* row[block];  ///< the map's row at the speed position's cell
        int ny[block];
        double* out[block];
        int pending = 0;
    };

private:
    /// Queues one chain; false where the blocks' arithmetic does not apply.
    bool queue(Chains& c, const Table2D& map, AxisPos speed, double w_in, double p_gear, double extra_power, double* out);
    // [dragged][forward]: forward where p_gear >= 0 (the mesh power divided by ε).
    Chains chains_[2][2];
};

/// The engine's curves at one speed, each as its own table gives it (clamped), bit for bit:
/// one location on the fuel map's speed axis serves the full-load, motoring and cold-friction
/// curves where their axes locate alike (those of the shipped engines).
class EngineCurves {
public:
    explicit EngineCurves(const Engine& engine);
    /// At speed w: its position on the fuel map's speed axis, full load, motoring and cold
    /// friction torques [N·m] (written in place: a returned aggregate would cost a trip
    /// through memory per step).
    void at(double w, AxisPos& speed_pos, double& t_max, double& t_mot, double& t_fr_extra) const noexcept {
        const Engine& e = *engine_;
        speed_pos = e.fuel.x().locate(w, OutOfRange::clamp);
        if (shared_) [[likely]] {
            t_max = e.full_load.at(speed_pos);
            t_mot = e.motoring.at(speed_pos);
            t_fr_extra = e.warmup.cold_friction_torque.at(speed_pos);
        } else {
            t_max = e.max_torque(w);
            t_mot = e.motoring_torque(w);
            t_fr_extra = e.warmup.cold_friction_torque(w);
        }
    }

private:
    const Engine* engine_;
    bool shared_;
};

/// A machine at speed w (within its map): the position on its efficiency map's speed axis and
/// its motoring and generating torque limits [N·m], each as its own table gives it, bit for bit:
/// one location serves all three where the limits share the map's speed axis (a machine file's
/// tables all do).
struct MachineAt {
    AxisPos speed_pos;
    double t_motor, t_generator;
};
inline MachineAt machine_at(const Machine& m, double w) noexcept {
    const Axis& speed = m.efficiency.x();
    const AxisPos p = speed.locate(w, OutOfRange::clamp);
    if (m.max_motoring_torque.axis().same_as(speed) && m.max_generating_torque.axis().same_as(speed)) [[likely]]
        return {p, m.max_motoring_torque.at(p), m.max_generating_torque.at(p)};
    return {p, m.max_motor_torque(w), m.max_generator_torque(w)};
}

/// Whether two axes locate every point alike (Axis::locate reads only these constants on a
/// uniform axis, the points on any other).
bool locate_alike(const Axis& a, const Axis& b);

/// Eq. 3.10's exact one-step update of the gearbox oil at each step's speed; consecutive steps
/// at one speed (standstill, cruising) share the exponential.
class GearboxThermalSteps {
public:
    GearboxThermalSteps(const Gearbox& gearbox, double ambient_k, double dt);
    ThermalStep at(double v) noexcept {
        if (std::bit_cast<std::uint64_t>(v) != last_bits_) [[likely]] {
            last_bits_ = std::bit_cast<std::uint64_t>(v);
            last_ = ThermalStep::exact(gearbox_->conductance(v), gearbox_->thermal.thermal_capacity_j_per_k, ambient_, dt_);
        }
        return last_;
    }

private:
    const Gearbox* gearbox_;
    double ambient_, dt_;
    std::uint64_t last_bits_;  // of the last speed (a NaN's at first: no step has it)
    ThermalStep last_;
};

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
