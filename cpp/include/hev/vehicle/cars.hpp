#pragma once
// The cars, as plain data: what a vehicle file describes, validated by the loader
// (hev/io/vehicle.hpp) and read by the problems (hev/powertrains/). No file reading here and
// no kernel: a car can be built in code, copied, compared and handed to any problem.
#include <optional>
#include <string>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/components/machine.hpp"
#include "hev/components/vehicle.hpp"

namespace hev {

struct ShiftSchedule {
    double min_engine_speed = 0;     ///< [rad/s]
    double max_load_fraction = 0.9;
};

/// Conventional car (SPEC §3): engine — launch clutch — manual gearbox — final drive — wheels,
/// with or without Stop&Start.
struct ConventionalCar {
    std::string name;
    Body body;                       ///< M_eq includes the wheels, gearbox output and final drive
    Wheel wheel;
    int wheel_count = 4;
    Engine engine;
    Gearbox gearbox;
    double final_drive_ratio = 1, final_drive_efficiency = 1;
    double auxiliary_power = 0;      ///< [W] on the running engine (a hybrid's: electric, on the battery)
    bool stop_start = false;
    ShiftSchedule shift;
    double clutch_engage_speed = 0;  ///< [rad/s]
    double fuel_cutoff_min_speed = 0;///< [rad/s]

    /// Overall ratio from wheel to engine in gear g (from 0).
    double overall_ratio(int g) const { return gearbox.ratios[static_cast<std::size_t>(g)] * final_drive_ratio; }
};

/// Parallel hybrid, P2 (SPEC §3): the conventional drivetrain with a machine between clutch 1
/// and the gearbox, and a battery.
struct ParallelCar {
    ConventionalCar drivetrain;     ///< body, engine, gearbox, final drive, shift schedule, launch
    Machine machine;
    Battery battery{Cell{}, PackLayout{}};
    double soc_start = 0.6;
    bool plug_in = false;
    double regen_share = 0.9;
};

/// Series hybrid (SPEC §3): engine and generator EM2 on one shaft, DC bus, traction machine EM1,
/// fixed reduction, wheels.
struct SeriesCar {
    std::string name;
    Body body;                       ///< M_eq includes the wheels and EM1 (I_EM1·r_fd²/R²)
    Wheel wheel;
    int wheel_count = 4;
    Engine engine;
    Machine traction;                ///< EM1
    Machine generator;               ///< EM2, on the engine shaft
    double final_drive_ratio = 1, final_drive_efficiency = 1;
    double auxiliary_power = 0;      ///< [W], electric, on the DC bus
    Battery battery{Cell{}, PackLayout{}};
    double soc_start = 0.6;
    bool plug_in = false;
    double regen_share = 0.9;
    std::optional<double> oop_blend_speed;      ///< ω_b for the fuel target [rad/s]; default by fuel type
    std::optional<double> oop_nox_blend_speed;  ///< ω_b for the NOx target [rad/s]; default by fuel type
};

/// BAS mild hybrid (SPEC §3, thesis §4.3): the conventional drivetrain with a high-voltage belt
/// alternator starter on the crankshaft, upstream of the clutch (ω_EM = r_belt·ω_ICE), and a
/// battery. The machine turns with the engine: it starts the engine after a stop, shifts its
/// load both ways, assists it and regenerates while the clutch is engaged; it never drives the
/// car alone (docs/models.md, "BAS mild hybrid").
struct BasCar {
    ConventionalCar drivetrain;     ///< body, engine, gearbox, final drive, shift schedule, launch
    Machine machine;                ///< on the belt
    double belt_ratio = 2.6;        ///< r_belt = ω_EM/ω_ICE
    double belt_efficiency = 0.95;  ///< ε_belt, in the direction the power flows
    Battery battery{Cell{}, PackLayout{}};
    double soc_start = 0.6;
    bool plug_in = false;
    /// The driveability limit (Fig. 4.37 left): the machine's braking torque at the crankshaft
    /// [N·m] on accelerator release, one table over engine speed [rad/s] per gear (from 1).
    std::vector<Table1D> release_braking_torque;
    /// The machine's share of the braking power once the driver brakes (Fig. 4.37 right), over
    /// brake-pedal position (the wheels' braking power over max_braking_deceleration·M_eq·v,
    /// 0..1) × vehicle speed [m/s].
    Table2D brake_share;
    double max_braking_deceleration = 9.0;  ///< [m/s²]: the car's braking power at full pedal is M_eq·a·v
};

/// The parts every car has, whatever its layout.
inline const std::string& name_of(const ConventionalCar& c) { return c.name; }
inline const std::string& name_of(const ParallelCar& c) { return c.drivetrain.name; }
inline const std::string& name_of(const SeriesCar& c) { return c.name; }
inline const std::string& name_of(const BasCar& c) { return c.drivetrain.name; }
inline const Engine& engine_of(const ConventionalCar& c) { return c.engine; }
inline const Engine& engine_of(const ParallelCar& c) { return c.drivetrain.engine; }
inline const Engine& engine_of(const SeriesCar& c) { return c.engine; }
inline const Engine& engine_of(const BasCar& c) { return c.drivetrain.engine; }
inline const Body& body_of(const ConventionalCar& c) { return c.body; }
inline const Body& body_of(const ParallelCar& c) { return c.drivetrain.body; }
inline const Body& body_of(const SeriesCar& c) { return c.body; }
inline const Body& body_of(const BasCar& c) { return c.drivetrain.body; }
/// [W]: a conventional car's on the running engine, a hybrid's electric, on the battery.
inline double auxiliary_power_of(const ConventionalCar& c) { return c.auxiliary_power; }
inline double auxiliary_power_of(const ParallelCar& c) { return c.drivetrain.auxiliary_power; }
inline double auxiliary_power_of(const SeriesCar& c) { return c.auxiliary_power; }
inline double auxiliary_power_of(const BasCar& c) { return c.drivetrain.auxiliary_power; }

}  // namespace hev
