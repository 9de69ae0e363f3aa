#pragma once
// A lumped thermal mass over one step: the engine (Eq. 3.1), the gearbox (Eq. 3.10) and the
// battery (Eq. 3.5/3.6) all follow
//   C·dθ/dt = heat − H·(θ − θ_amb)
// with the heat held over the step. Its exact solution over dt,
//   θ' = θ_eq + (θ − θ_eq)·exp(−H·dt/C),   θ_eq = θ_amb + heat/H   (θ' = θ + heat·dt/C for H = 0),
// is kept as θ' = decay·θ + offset + gain·heat. In the kernels a state's step-to-step chain
// (θ → efficiency or circuit → losses → heat → θ) sets the speed, and in this form the heat,
// which a step knows last, enters through one multiply-add.
#include <cmath>

namespace hev {

struct ThermalStep {
    double decay = 1, offset = 0, gain = 0;

    /// H [W/K] ≥ 0, C [J/K] > 0, θ_amb [K], dt [s].
    static ThermalStep exact(double conductance, double capacity, double ambient, double dt) {
        ThermalStep t;
        if (conductance > 0) {
            t.decay = std::exp(-conductance * dt / capacity);
            t.offset = (1.0 - t.decay) * ambient;
            t.gain = (1.0 - t.decay) / conductance;
        } else {
            t.gain = dt / capacity;
        }
        return t;
    }
    double next(double theta, double heat) const { return (decay * theta + offset) + gain * heat; }
};

}  // namespace hev
