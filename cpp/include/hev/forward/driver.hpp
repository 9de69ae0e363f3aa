#pragma once
// Virtual driver of the reference forward mode (SPEC §4, thesis §3.2, Fig. 3.10).
//
// A PI controller on the speed error Δv = v_target − v gives one pedal command u:
//
//   u = u_ff + c_1·Δv + c_2·∫Δv dt                                          Eq. 3.11
//   u > 0: accelerator pedal APP = u,  u < 0: brake pedal BPP = −u,  both within [0, 1]
//
// The feed-forward u_ff is not in the thesis: it is the pedal that would hold the imposed
// trace exactly, from the trace's road load (Eq. 3.10 at the target speed and acceleration)
// inverted through the driveline. The forward model computes it (it knows the driveline); the PI
// part then only corrects the model's mismatch, which keeps the tracking error small with
// moderate gains. `DriverGains::feed_forward` switches it off (pure Eq. 3.11).
//
// Anti-windup by back-calculation: while the command saturates, the integral is pulled back
// at the rate (u_sat − u)/(c_2·T_t). Unlike a clamp or conditional integration it keeps the
// right-hand side of the ODE continuous, which the implicit integrator prefers.
// With the clutch open the accelerator moves nothing: the upper bound of u is then 0.
//
// Brake hold: the driver never lets the car roll backwards (the traces only go forward). Where
// the car, at its pedals, would decelerate (a_free < 0) below the standstill speed v_ε, the
// brakes add the force that makes the acceleration a_free·clamp(v/v_ε, −1, 1): a car stopping
// comes to rest at v = 0 instead of rolling back down a grade its engine cannot climb, and one
// pushed below 0 is brought back to rest. The rule is continuous in v (as the friction's
// regularization), and the car launches as soon as its pedals accelerate it.

namespace hev {

struct DriverGains {
    double proportional = 1.0;     ///< c_1 [1/(m/s)]
    double integral = 0.5;         ///< c_2 [1/m]
    double tracking_time_s = 1.0;  ///< T_t, the back-calculation time constant [s]
    bool feed_forward = true;      ///< add u_ff from the trace's road load
};

struct Pedals {
    double accelerator = 0;  ///< APP in [0, 1]
    double brake = 0;        ///< BPP in [0, 1]
};

class VirtualDriver {
public:
    /// Throws std::invalid_argument for negative or non-finite gains or T_t ≤ 0.
    explicit VirtualDriver(DriverGains gains = {});

    const DriverGains& gains() const { return gains_; }

    /// u = u_ff + c_1·Δv + c_2·∫Δv dt                                       // Eq. 3.11
    /// Δv = `speed_error` [m/s], ∫Δv dt = `error_integral` [m], u_ff = `feed_forward` [-].
    double command(double speed_error, double error_integral, double feed_forward) const;

    /// u_sat = clamp(u, −1, u_max): u_max = 1 with the clutch engaged, 0 with it open.
    static double saturate(double u, double accelerator_max);

    /// APP = max(u_sat, 0), BPP = max(−u_sat, 0).
    static Pedals pedals(double u_saturated);

    /// d/dt ∫Δv dt = Δv + (u_sat − u)/(c_2·T_t)   (back-calculation; plain Δv when c_2 = 0).
    double integral_rate(double speed_error, double u, double u_saturated) const;

    /// The brake-hold force [N], ≥ 0, forward: m·(a_free·clamp(v/v_ε, −1, 1) − a_free) where
    /// a_free < 0 and v < v_ε, else 0; at most `available` [N] (the brake force left over).
    /// `mass` [kg] is the effective mass the force accelerates (a = a_free + force/mass).
    static double hold_force(double v, double free_accel, double mass, double standstill_speed, double available);

private:
    DriverGains gains_;
};

}  // namespace hev
