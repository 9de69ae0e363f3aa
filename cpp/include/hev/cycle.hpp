#pragma once
// Driving cycle [3.1.6], SPEC §2.6: CSV `time_s,speed_kmh[,grade_pct][,gear]`, uniform step.
// Separated by `,` or (spreadsheet exports) `;`, where a decimal comma is accepted too; UTF-8,
// with or without a byte-order mark.
//
// A step k runs from sample k to k + 1; its speed is the mean of the two samples and its
// acceleration their difference over dt (SPEC §1).
#include <cstdint>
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
    std::string file;                ///< the CSV it was read from (named in errors); empty when built
    std::vector<int> line;           ///< per sample, its line in `file`; empty when built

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
/// Range of the time step [s]: 1 kHz bench data up to one sample every 10 s.
inline constexpr double min_cycle_dt = 0.001, max_cycle_dt = 10.0;
/// Latest time a cycle file may name [s] (about 116 days).
inline constexpr double max_cycle_time_s = 1e7;
/// Highest cycle speed [km/h].
inline constexpr double max_cycle_speed_kmh = 500.0;
/// Highest gear a cycle's gear column may name before the gearbox is known.
inline constexpr int max_cycle_gear = 30;

/// Throws InputError when the cycle's gear column names a gear above `gear_count`, naming the
/// cycle file, the line and the gearbox's gear count (a prescribed gear is never clamped).
void check_gears(const Cycle& cycle, int gear_count);

/// How an achieved cycle departs from its reference (SPEC §6.5); all ≥ 0, periods > 0.
struct AchievedCycleOptions {
    std::uint64_t seed = 1;
    double time_warp = 0.08;        ///< largest relative stretch or compression of time, < 0.5
    double warp_period_s = 120;     ///< typical period of the (smooth) warp [s]
    double speed_noise_kmh = 1.5;   ///< standard deviation of the speed noise while moving [km/h]
    double noise_period_s = 5;      ///< correlation time of the speed noise [s]
};

/// \brief A driven version of `reference` (the prediction the strategy was tuned on): the same
/// speed profile run at a smoothly varying pace, plus correlated speed noise while moving.
/// Standstills stay exactly zero and the noise adds none; the first and last samples and the
/// step are the reference's; the acceleration stays within max_cycle_acceleration (steeper
/// steps are lowered); grade follows the same warp; the gear column is dropped. Named
/// `<reference>-achieved-<seed>`, deterministic from the seed (std::mt19937_64 with its own
/// uniform and normal transforms); docs/models.md gives the exact recipe. Bad options throw
/// InputError.
Cycle achieved_cycle(const Cycle& reference, const AchievedCycleOptions& options = {});

}  // namespace hev
