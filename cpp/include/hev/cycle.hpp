#pragma once
// Driving cycle [3.1.6], SPEC §2.6: CSV `time_s,speed_kmh[,grade_pct][,gear]`, uniform step.
//
// A step k runs from sample k to k + 1; its speed is the mean of the two samples and its
// acceleration their difference over dt (SPEC §1).
#include <filesystem>
#include <string>
#include <vector>

namespace hev {

struct Cycle {
    /// Reads and validates a cycle CSV; errors name the file, the line and the rule.
    static Cycle load(const std::filesystem::path& path);
    /// Builds a cycle from arrays [m/s]; grade [rad] and gear (0 = free) may be empty.
    static Cycle from_speeds(std::string name, double dt, std::vector<double> speed_m_s,
                             std::vector<double> grade_rad = {}, std::vector<int> gear = {});

    std::string name;
    double dt = 1.0;                 ///< [s]
    std::vector<double> speed;       ///< per sample [m/s]
    std::vector<double> grade;       ///< per sample, road angle [rad] (all zero when absent)
    std::vector<int> gear;           ///< per sample, prescribed gear from 1, 0 = free; empty when absent

    int samples() const { return static_cast<int>(speed.size()); }
    int steps() const { return samples() - 1; }
    double duration() const { return dt * steps(); }
    double distance() const;         ///< trapezoidal [m]
    double step_speed(int k) const { return 0.5 * (speed[k] + speed[k + 1]); }
    double step_acceleration(int k) const { return (speed[k + 1] - speed[k]) / dt; }
    double step_grade(int k) const { return 0.5 * (grade[k] + grade[k + 1]); }
};

/// Largest acceleration magnitude a car can follow [m/s²]; steeper steps are input errors.
inline constexpr double max_cycle_acceleration = 10.0;

}  // namespace hev
