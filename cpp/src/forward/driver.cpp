#include "hev/forward/driver.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hev {

VirtualDriver::VirtualDriver(DriverGains gains) : gains_(gains) {
    auto gain_ok = [](double g) { return std::isfinite(g) && g >= 0; };
    if (!gain_ok(gains_.proportional) || !gain_ok(gains_.integral))
        throw std::invalid_argument("VirtualDriver: the gains c_1 and c_2 must be finite and >= 0");
    if (!(std::isfinite(gains_.tracking_time_s) && gains_.tracking_time_s > 0))
        throw std::invalid_argument("VirtualDriver: the anti-windup tracking time must be > 0");
}

double VirtualDriver::command(double speed_error, double error_integral, double feed_forward) const {
    return feed_forward + gains_.proportional * speed_error + gains_.integral * error_integral;
}

double VirtualDriver::saturate(double u, double accelerator_max) { return std::clamp(u, -1.0, accelerator_max); }

Pedals VirtualDriver::pedals(double u_saturated) {
    return Pedals{std::max(u_saturated, 0.0), std::max(-u_saturated, 0.0)};
}

double VirtualDriver::integral_rate(double speed_error, double u, double u_saturated) const {
    if (gains_.integral == 0.0) return speed_error;
    return speed_error + (u_saturated - u) / (gains_.integral * gains_.tracking_time_s);
}

double VirtualDriver::hold_force(double v, double free_accel, double mass, double standstill_speed,
                                 double available) {
    if (!(free_accel < 0) || !(v < standstill_speed)) return 0.0;
    const double share = std::clamp(v / standstill_speed, -1.0, 1.0);
    return std::min(mass * -free_accel * (1.0 - share), std::max(available, 0.0));
}

}  // namespace hev
