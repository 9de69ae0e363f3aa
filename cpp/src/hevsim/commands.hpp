#pragma once
// The commands of hevsim, each given the parsed command line; main.cpp defines the flags.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace hevsim {

/// The command line, parsed. One struct for every command: a flag a command does not take is
/// never set.
struct Options {
    std::string vehicle;
    std::vector<std::string> cycles;
    std::string history;
    bool hot_start = false;
    bool json = false;
    std::string method;           ///< optimize: "bo" or "dp"
    std::string target = "fuel";  ///< fuel | nox
    int population = 200, generations = 500, hold = 1;
    std::uint64_t seed = 0;
    std::string checkpoint, controls;
    bool resume = false;
    bool quasi_static = false;
    /// dp: the grid; unset, the method's default (dp 1001 × 101, dp --cold 61 × 16 × 11)
    std::optional<int> soc_points, control_points, temperature_points;
    bool cold = false;                  ///< dp --cold: the full model, θ_ICE a state beside SOC
    std::string strategy, params, out;  ///< run --strategy/--params; calibrate NAME --out
    bool forward = false;               ///< run --forward: the virtual driver and CVODE beside the kernel
};

/// Exit status of a run stopped by Ctrl-C (128 + SIGINT, as a shell reports a killed program).
constexpr int kInterruptedStatus = 130;

int cmd_run(const Options& o);
int cmd_table(const Options& o);
int cmd_list();
int cmd_optimize(const Options& o);
int cmd_calibrate(const Options& o);

/// `hevsim fit engine|gearbox-thermal`: what a fit reads and writes.
struct FitOptions {
    std::string what;                     ///< "engine" or "gearbox-thermal"
    std::string input;                    ///< POINTS.csv or TRACE.csv
    std::string full_load, template_file, gearbox, out, name;
    int speed_nodes = 41, torque_nodes = 41, folds = 5;
    bool fit_capacity = false;            ///< gearbox-thermal: fit C_gb even when --gearbox gives it
    bool json = false;
};
int cmd_fit(const FitOptions& o);

}  // namespace hevsim
