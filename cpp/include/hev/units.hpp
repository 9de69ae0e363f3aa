#pragma once
// Unit conversions applied once, at load (SPEC §1: SI inside the core).
#include <numbers>

namespace hev::units {

inline constexpr double pi = std::numbers::pi;
inline constexpr double g = 9.80665;  ///< standard gravity [m/s²]

constexpr double rpm_to_rad_s(double rpm) { return rpm * pi / 30.0; }
constexpr double rad_s_to_rpm(double w) { return w * 30.0 / pi; }
constexpr double kmh_to_m_s(double v) { return v / 3.6; }
constexpr double m_s_to_kmh(double v) { return v * 3.6; }
constexpr double kw_to_w(double p) { return p * 1e3; }
constexpr double mj_to_j(double e) { return e * 1e6; }
constexpr double g_to_kg(double m) { return m * 1e-3; }
constexpr double mg_to_kg(double m) { return m * 1e-6; }
constexpr double litre_to_m3(double v) { return v * 1e-3; }
constexpr double bar_to_pa(double p) { return p * 1e5; }
constexpr double ah_to_coulomb(double q) { return q * 3600.0; }
constexpr double j_to_kwh(double e) { return e / 3.6e6; }

/// Four-stroke engine: T = BMEP·V_d/(4π).
constexpr double bmep_to_torque(double bmep_pa, double displacement_m3) {
    return bmep_pa * displacement_m3 / (4.0 * pi);
}

}  // namespace hev::units
