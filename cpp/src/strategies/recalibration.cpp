#include "hev/strategies/recalibration.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "hev/errors.hpp"
#include "hev/strategies/calibration.hpp"

namespace hev {

namespace {
/// Cumulative distance at each sample [m] (trapezoidal, as Cycle::distance).
std::vector<double> distances(const Cycle& c) {
    std::vector<double> d(static_cast<std::size_t>(c.samples()), 0.0);
    for (int k = 0; k < c.steps(); ++k) d[static_cast<std::size_t>(k) + 1] = d[static_cast<std::size_t>(k)] + c.step_speed(k) * c.dt;
    return d;
}
}  // namespace

RecalibrationResult recalibrate_on_road(const ParallelProblem& reference, const ParallelProblem& achieved,
                                        const StrategyParams& params, const RecalibrationSettings& settings) {
    if (!(settings.interval_s > 0)) throw InputError("recalibration", "interval_s", "must be > 0");
    if (!(settings.lower < settings.upper)) throw InputError("recalibration", "lower, upper", "must satisfy lower < upper");
    const auto t0 = std::chrono::steady_clock::now();
    RecalibrationResult r;
    r.without = evaluate_strategy(achieved, params);

    const std::string name = soc_parameter(params.kind);
    const auto ref_distance = distances(reference.cycle());
    const auto ach_distance = distances(achieved.cycle());
    const int every = std::max(1, static_cast<int>(std::lround(settings.interval_s / achieved.cycle().dt)));
    StrategyParams now = params;
    auto state = achieved.initial_state();
    Evaluation total;
    for (int k = 0; k < achieved.steps(); k += every) {
        // Where the car is on the reference: the same distance driven.
        const double d = ach_distance[static_cast<std::size_t>(k)];
        const int k_ref = std::min(reference.steps(), static_cast<int>(std::lower_bound(ref_distance.begin(), ref_distance.end(), d) -
                                                                       ref_distance.begin()));
        if (k_ref < reference.steps()) {
            auto remainder = [&](double c) {
                StrategyParams trial = now;
                trial.set(name, c);
                auto law = make_law(trial, reference);
                auto s = state;
                ++r.strategy_runs;
                return reference.evaluate_law(*law, s, k_ref, reference.steps()).objective;
            };
            const auto g = optim::golden_section(remainder, settings.lower, settings.upper, settings.golden);
            now.set(name, g.x);
            r.time_s.push_back(k * achieved.cycle().dt);
            r.coefficient.push_back(g.x);
        }
        auto law = make_law(now, achieved);
        const auto part = achieved.evaluate_law(*law, state, k, std::min(k + every, achieved.steps()));
        total.fuel_kg += part.fuel_kg;
        total.nox_kg += part.nox_kg;
        total.not_supplied_share += part.not_supplied_share;
        total.saturated_j += part.saturated_j;
    }
    total.final_soc = state.battery.soc;
    total.objective = achieved.options().objective.value(total.fuel_kg, total.nox_kg, total.not_supplied_share,
                                                         achieved.terminal_cost(total.final_soc));
    r.with = total;
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

}  // namespace hev
