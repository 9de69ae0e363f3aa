#pragma once
// Vehicle body, wheels and final drive [3.1.5], SPEC §2.5.
//
//   F = k_R·M·g·cos α + ½·ρ_air·c_W·A·v² + M·g·sin α + M_eq·dv/dt,   P_req = F·v   (Eq. 3.10, standard form)
// M_eq = M + wheel inertias/r²; the inertias of engine, machines and gearbox shafts act on
// their own shafts (Eq. 3.7, 3.12), so they are not lumped here. Rolling resistance acts only
// while the car moves.
#include <filesystem>
#include <string>

namespace hev {

struct Wheel {
    /// Reads an `hevcpp-wheel` file; throws InputError.
    static Wheel load(const std::filesystem::path& path);
    std::string tyre;
    double dynamic_radius = 0.3;  ///< [m]
    double inertia = 0;           ///< one wheel [kg·m²]
};

struct RoadLoad {
    double rolling = 0, aero = 0, grade = 0, inertia = 0;  ///< force terms [N]
    double total() const { return rolling + aero + grade + inertia; }
};

struct Body {
    double mass_kg = 0;                 ///< M, driver included
    double cw_a_m2 = 0;                 ///< c_W·A
    double rolling_resistance = 0;      ///< k_R
    double air_density = 1.2;           ///< ρ_air [kg/m³]
    double wheel_inertia_mass = 0;      ///< Σ I_wheel / r² [kg]
    double gravity = 9.80665;           ///< g [m/s²]: standard gravity unless a file follows another convention

    double equivalent_mass() const { return mass_kg + wheel_inertia_mass; }
    /// Eq. 3.10 at mean speed v [m/s], acceleration a [m/s²], grade angle α [rad].
    RoadLoad road_load(double v, double a, double alpha) const;
};

}  // namespace hev
