#pragma once
// Permanent-magnet synchronous machine [2.2.2, 3.1.2], SPEC §2.2.
//
//   motoring   (T > 0): P_elec = P_mech / ε_EM(ω, T)    Eq. 3.1
//   generating (T < 0): P_elec = P_mech · ε_EM(ω, T)    Eq. 3.2   (both negative)
//
// Torque limits: constant torque to base speed, constant power above (as the file gives them).
#include <filesystem>
#include <string>

#include "hev/table.hpp"

namespace hev {

class Machine {
public:
    /// Reads an `hevcpp-machine` file (docs/file-formats.md); throws InputError.
    static Machine load(const std::filesystem::path& path);

    std::string name;
    double inertia = 0;               ///< [kg·m²]
    Table2D efficiency;               ///< ε over speed [rad/s] × torque [N·m]
    Table1D max_motoring_torque;      ///< [N·m] ≥ 0
    Table1D max_generating_torque;    ///< magnitude [N·m] ≥ 0

    double max_speed() const { return efficiency.x().back(); }
    double max_motor_torque(double w) const { return max_motoring_torque(w); }
    double max_generator_torque(double w) const { return max_generating_torque(w); }
    /// Electrical power [W] at the terminals for mechanical torque T at speed ω (Eq. 3.1/3.2).
    double electric_power(double w, double torque) const;
    /// Largest mechanical power of the motoring curve [W].
    double rated_power() const;
    bool feasible(double w, double torque) const;
};

}  // namespace hev
