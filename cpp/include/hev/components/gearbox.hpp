#pragma once
// Manual gearbox [3.1.4], SPEC §2.4.
//
//   P_out = ω_out·[ε_gb·r_gb·(T_in − I_in·dω_in/dt) − I_out·dω_out/dt]       Eq. 3.7, r = ω_in/ω_out (3.8)
//   ε_gb  = ε_θ1 + (ε_θ2 − ε_θ1)·ln(θ/θ_1)/ln(θ_2/θ_1)                        Eq. 3.9 (corrected)
//   C_gb·dθ/dt = k_1·(θ_ICE − θ) + (1 − ε)·|P_in| − k_3·(θ − θ_air) − k_4(v)·(θ − θ_air)   (Fig. 3.6)
// Power flowing backwards (overrun, braking through the engine) uses the map at |T_in|.
// Log interpolation also extrapolates; the result is held within [0.05, 1].
//
// The gearless form (FASTSim's transmission): one input shaft turning at `fixed_input_speed` while
// the car moves, whatever its speed, with an efficiency independent of temperature; in braking steps
// it passes no power back to the engine (no engine braking: the engine idles with the accessories).
#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "hev/table.hpp"

namespace hev {

struct GearboxThermal {
    double thermal_capacity_j_per_k = 0;       ///< C_gb
    double engine_conductance_w_per_k = 0;     ///< k_1
    double body_conductance_w_per_k = 0;       ///< k_3
    double air_conductance_w_per_k = 0;        ///< k_4 at standstill
    double air_conductance_per_speed = 0;      ///< k_4 rise per m/s of vehicle speed [W·s/(m·K)]
};

class Gearbox {
public:
    /// Reads an `hevcpp-gearbox` file (docs/file-formats.md); throws InputError.
    static Gearbox load(const std::filesystem::path& path);

    std::string name;
    std::vector<double> ratios;              ///< r_gb per gear, 1st gear first
    double input_inertia = 0, output_inertia = 0;
    double theta_1 = 313.15, theta_2 = 353.15;
    std::vector<Table2D> efficiency_1;       ///< per gear, at θ_1, over input speed [rad/s] × |T_in| [N·m]
    std::vector<Table2D> efficiency_2;       ///< per gear, at θ_2
    GearboxThermal thermal;
    double fixed_input_speed = 0;            ///< gearless form: input speed while moving [rad/s]; 0 = geared

    bool gearless() const { return fixed_input_speed > 0; }
    int gears() const { return static_cast<int>(ratios.size()); }
    /// ln(θ/θ_1)/ln(θ_2/θ_1): the weight of the θ_2 map (Eq. 3.9).
    double temperature_weight(double theta) const;
    /// ε_gb(gear, T_in, ω_in, θ); gear counts from 0.
    double efficiency(int gear, double torque_in, double w_in, double theta) const;
    static double blend(double eps_1, double eps_2, double weight) {
        return std::clamp(eps_1 + (eps_2 - eps_1) * weight, 0.05, 1.0);
    }
    /// Sum of conductances k_1 + k_3 + k_4(v) [W/K].
    double conductance(double v) const {
        return thermal.engine_conductance_w_per_k + thermal.body_conductance_w_per_k + thermal.air_conductance_w_per_k +
               thermal.air_conductance_per_speed * v;
    }
    /// Exact one-step update of the 0-D thermal model with constant inputs.
    double next_temperature(double theta, double theta_engine, double loss_power, double v, double ambient,
                            double dt) const;
    /// dθ/dt of the same model (the forward mode integrates it):
    /// C_gb·dθ/dt = k_1·(θ_ICE − θ) + loss − (k_3 + k_4(v))·(θ − θ_air).
    double temperature_rate(double theta, double theta_engine, double loss_power, double v, double ambient) const;
};

}  // namespace hev
