#pragma once
// Series hybrid: Optimal Operating Points of the engine–generator pair [3.2, 4.2], SPEC §3.
//
// The engine drives the generator EM2 directly (one shaft speed ω). Over a step with mean
// acceleration dω/dt the generator delivers to the DC bus                        // Eq. 3.13
//
//   P_EM2,el = ε_EM2 · (P_ICE − (I_ICE + I_EM2)·ω·dω/dt)
//
// evaluated as −Machine::electric_power(ω, −(T − (I_ICE + I_EM2)·dω/dt)): the generating
// torque is −(P_ICE − inertia power)/ω and ε_EM2 comes from the generator's map. P_EM2,el is
// reported positive when delivered to the bus (the sign of Eq. 3.15, P_batt = P_req,el −
// P_EM2,el); it turns negative only when the inertia power exceeds P_ICE (the generator motors).
//
// For each (ω, dω/dt, θ_ICE) the OOP is the engine brake power that maximizes
//
//   fuel target:  P_EM2,el / ṁ_fuel(ω, T, θ)                                       // Eq. 3.14a
//   NOx target:   P_EM2,el / ṁ_NOx(ω, T, θ)                                        // Eq. 3.14b
//
// with ṁ from Engine::fuel_rate / Engine::nox_rate (cold friction included). The brake torque
// is searched between `min_torque` and the smallest of full load T_max(ω), the generator's
// generating limit T_gen,max(ω) + (I_ICE + I_EM2)·dω/dt, and the top of the fuel map less the
// cold friction ΔT_fr(ω, θ): a uniform grid of at most `torque_step`, then a golden-section
// refinement in the two cells around the best grid torque (the better of the two is kept).
// Points with zero fuel (or zero NOx) rate are never chosen.
//
// Linear transition ("big bang" avoidance, [4.2]): between the idle speed ω_idle and the
// blend speed ω_b the engine power is limited to the straight line
//
//   P_ICE(ω, dω/dt, θ) ≤ P_OOP(ω_b, dω/dt, θ) · (ω − ω_idle)/(ω_b − ω_idle)
//
// (P_OOP at ω_b is optimized directly, not read from the grid). Default ω_b: 1500 rpm for a
// diesel (CI) engine with the fuel target, 1100 rpm with the NOx target, 1700 rpm for a
// gasoline (SI) engine.
//
// The five variants of thesis Tab. 4.2 change only how the OOP is *chosen*; the cube always
// reports the consequences at its own (ω, dω/dt, θ), so a simulation sees the true electric
// power (inertia term) and the true cold fuel rate:
//   system = false     choose by P_ICE/ṁ (engine only) instead of P_EM2,el/ṁ;
//   warmup = false     choose on the hot map (θ = θ_warm) at every θ ("hot only");
//   transient = false  choose at dω/dt = 0 at every dω/dt ("stationary"); where the stationary
//                      torque breaks the generator limit at dω/dt < 0 it is cut to the limit.
// With warmup and transient both false the OOP torque is a function of ω alone.
//
// Efficiencies (thesis Fig. 4.24, Eq. 4.7): engine P_ICE/(ṁ_fuel·Q_HV), generator
// P_EM2,el/(P_ICE − inertia power), system P_EM2,el/(ṁ_fuel·Q_HV); for the NOx target the
// NOx-equivalent ones, with ṁ_NOx·Q_NOx (Q_NOx = 220 MJ/kg by default) in place of ṁ_fuel·Q_HV.
//
// Axes are uniform: ω from the idle speed to the lower of the engine's and the generator's
// top speeds in steps of at most `speed_step`; dω/dt symmetric over ±max_acceleration with an
// odd point count (dω/dt = 0 is a node); θ from `cold_temperature` to the engine's θ_warm.
// Generation runs in parallel over the speed axis (OpenMP); every node is a pure function of
// its inputs, so the result does not depend on the thread count.
#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include "hev/components/engine.hpp"
#include "hev/components/machine.hpp"
#include "hev/table.hpp"
#include "hev/units.hpp"

namespace hev {

enum class OopTarget { fuel, nox };

struct OopOptions {
    OopTarget target = OopTarget::fuel;

    // What the choice accounts for (thesis Tab. 4.2; all true = case 5, the adopted method).
    bool system = true;       ///< maximize P_EM2,el/ṁ (engine + generator); false: P_ICE/ṁ
    bool warmup = true;       ///< follow θ_ICE; false: chosen on the hot map
    bool transient = true;    ///< follow dω/dt (inertia term); false: chosen at dω/dt = 0

    // Linear transition between idle and the blend speed.
    bool linear_transition = true;
    std::optional<double> blend_speed;  ///< ω_b [rad/s]; default by fuel type and target

    // Grid (SI).
    std::optional<double> min_speed;    ///< [rad/s]; default and lowest allowed: idle speed
    std::optional<double> max_speed;    ///< [rad/s]; default: min(engine, generator) top speed
    double speed_step = units::rpm_to_rad_s(50);          ///< largest speed step [rad/s]
    double max_acceleration = units::rpm_to_rad_s(300);   ///< dω/dt axis −a..+a [rad/s²]
    int acceleration_points = 7;                          ///< odd, ≥ 3
    double cold_temperature = 298.15;                     ///< θ axis start [K], up to θ_warm
    int temperature_points = 7;                           ///< ≥ 2

    // Torque search.
    double min_torque = 2.0;    ///< smallest brake torque searched [N·m], > 0
    double torque_step = 0.5;   ///< largest step of the torque grid [N·m], in (0, 10]

    double nox_heating_value = 220e6;  ///< Q_NOx [J/kg] for the NOx-equivalent efficiency (Eq. 4.7)
};

/// The five OOP variants of thesis Tab. 4.2, numbered as there.
enum class OopVariant {
    engine_hot_stationary = 1,  ///< 1. ICE only, hot, stationary: OOP(ω)
    engine_stationary = 2,      ///< 2. ICE only, stationary: OOP(ω, θ)
    system_hot_stationary = 3,  ///< 3. system, hot, stationary: OOP(ω)
    system_stationary = 4,      ///< 4. system, stationary: OOP(ω, θ)
    system_transient = 5,       ///< 5. system, transient: OOP(ω, dω/dt, θ)
};

/// `base` with system/warmup/transient set for the variant.
OopOptions oop_variant(OopVariant v, OopOptions base = {});

/// One operating point of the engine–generator pair (powers in W, rates in kg/s).
struct OopPoint {
    double speed = 0;                 ///< ω [rad/s]
    double acceleration = 0;          ///< dω/dt [rad/s²]
    double temperature = 0;           ///< θ_ICE [K]
    double torque = 0;                ///< engine brake torque [N·m]
    double engine_power = 0;          ///< P_ICE
    double electric_power = 0;        ///< P_EM2,el, positive into the DC bus (Eq. 3.13)
    double fuel_rate = 0;             ///< ṁ_fuel
    double nox_rate = 0;              ///< ṁ_NOx
    double engine_efficiency = 0;     ///< P_ICE/(ṁ·Q) of the target (fuel: Q_HV; NOx: Q_NOx)
    double generator_efficiency = 0;  ///< P_EM2,el/(P_ICE − inertia power)
    double system_efficiency = 0;     ///< P_EM2,el/(ṁ·Q) of the target
};

class OopCube {
public:
    OopCube() = default;
    /// Builds the cube; throws InputError ("OopOptions: FIELD: RULE") on bad options.
    static OopCube generate(const Engine& engine, const Machine& generator, const OopOptions& options = {});
    /// generate(), shared: the cube of an engine, generator and options with the same content as
    /// an earlier call's (every value generate reads, compared exactly; not the addresses) is that
    /// call's cube. Thread-safe; concurrent calls for one cube generate it once. Holds at most
    /// `cache_capacity` cubes, the least recently used dropped first; errors are never cached.
    static std::shared_ptr<const OopCube> cached(const Engine& engine, const Machine& generator,
                                                 const OopOptions& options = {});
    static constexpr std::size_t cache_capacity = 16;

    // Lookups over (ω [rad/s], dω/dt [rad/s²], θ [K]), trilinear, clamped at the edges.
    double torque(double w, double dw, double theta) const { return torque_(w, dw, theta, OutOfRange::clamp); }
    double engine_power(double w, double dw, double theta) const { return engine_power_(w, dw, theta, OutOfRange::clamp); }
    double electric_power(double w, double dw, double theta) const { return electric_power_(w, dw, theta, OutOfRange::clamp); }
    double fuel_rate(double w, double dw, double theta) const { return fuel_rate_(w, dw, theta, OutOfRange::clamp); }
    double nox_rate(double w, double dw, double theta) const { return nox_rate_(w, dw, theta, OutOfRange::clamp); }
    /// All quantities at once (one axis search), efficiencies from the interpolated values.
    OopPoint point(double w, double dw, double theta) const;

    const Table3D& torque_table() const { return torque_; }
    const Table3D& engine_power_table() const { return engine_power_; }
    const Table3D& electric_power_table() const { return electric_power_; }
    const Table3D& fuel_rate_table() const { return fuel_rate_; }
    const Table3D& nox_rate_table() const { return nox_rate_; }
    const Axis& speed_axis() const { return engine_power_.x(); }
    const Axis& acceleration_axis() const { return engine_power_.y(); }
    const Axis& temperature_axis() const { return engine_power_.z(); }

    /// The optimal operating line: the grid speeds at dω/dt = 0 and θ = θ_warm (thesis Fig. 3.11).
    const std::vector<OopPoint>& line() const { return line_; }
    /// The point of line() with the highest system efficiency (thesis Fig. 4.24).
    const OopPoint& best_point() const { return line_[best_]; }

    /// The options as used: defaults resolved (blend, min and max speed).
    const OopOptions& options() const { return options_; }
    OopTarget target() const { return options_.target; }
    double idle_speed() const { return idle_speed_; }
    double blend_speed() const { return *options_.blend_speed; }
    double inertia() const { return inertia_; }  ///< I_ICE + I_EM2 [kg·m²]

private:
    OopPoint make_point(double w, double dw, double theta, double torque, double p_e, double p_el,
                        double fuel, double nox) const;

    Table3D torque_, engine_power_, electric_power_, fuel_rate_, nox_rate_;
    std::vector<OopPoint> line_;
    std::size_t best_ = 0;
    OopOptions options_;
    double idle_speed_ = 0, inertia_ = 0, lhv_ = 0;
};

}  // namespace hev
