#pragma once
// The cars, as plain data: what a vehicle file describes, validated by the loader
// (hev/io/vehicle.hpp) and read by the problems (hev/powertrains/). No file reading here and
// no kernel: a car can be built in code, copied, compared and handed to any problem.
#include <optional>
#include <string>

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

/// The parts every car has, whatever its layout.
inline const std::string& name_of(const ConventionalCar& c) { return c.name; }
inline const std::string& name_of(const ParallelCar& c) { return c.drivetrain.name; }
inline const std::string& name_of(const SeriesCar& c) { return c.name; }
inline const Engine& engine_of(const ConventionalCar& c) { return c.engine; }
inline const Engine& engine_of(const ParallelCar& c) { return c.drivetrain.engine; }
inline const Engine& engine_of(const SeriesCar& c) { return c.engine; }
inline const Body& body_of(const ConventionalCar& c) { return c.body; }
inline const Body& body_of(const ParallelCar& c) { return c.drivetrain.body; }
inline const Body& body_of(const SeriesCar& c) { return c.body; }
/// [W]: a conventional car's on the running engine, a hybrid's electric, on the battery.
inline double auxiliary_power_of(const ConventionalCar& c) { return c.auxiliary_power; }
inline double auxiliary_power_of(const ParallelCar& c) { return c.drivetrain.auxiliary_power; }
inline double auxiliary_power_of(const SeriesCar& c) { return c.auxiliary_power; }

}  // namespace hev
