#include "hev/simulation.hpp"

#include <type_traits>

#include <utility>
#include <variant>

#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"
#include "json_reader.hpp"

namespace hev {

std::string to_string(Architecture a) {
    switch (a) {
        case Architecture::conventional: return "conventional";
        case Architecture::parallel: return "parallel";
        case Architecture::series: return "series";
        case Architecture::bas: return "bas";
    }
    return "?";
}

Architecture architecture_of(const std::filesystem::path& vehicle_file) {
    const auto r = io::JsonReader::open(vehicle_file);
    const auto a = r.choice("architecture", {"conventional", "parallel", "series", "bas"});
    return a == "conventional" ? Architecture::conventional
           : a == "parallel"   ? Architecture::parallel
           : a == "series"     ? Architecture::series
                               : Architecture::bas;
}

namespace {

HybridOptions hybrid_options(const SimOptions& options) {
    HybridOptions o;
    o.sim = options;
    return o;
}

/// A problem's default strategy: a conventional car's driving rules, a hybrid's rule.
template <class Problem>
Run run_problem(Architecture architecture, const Problem& p, bool with_history) {
    Run run;
    run.architecture = architecture;
    run.vehicle = name_of(p.car());
    if constexpr (std::is_same_v<Problem, ConventionalProblem>)
        run.result = with_history ? p.simulate(run.history) : p.evaluate();
    else
        run.result = with_history ? p.simulate_rule({}, run.history) : p.result_rule({});
    return run;
}

// The cars arrive by value: a file's car is moved into its problem, a caller's is copied once.
Run run_default(ConventionalCar car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_problem(Architecture::conventional, ConventionalProblem(std::move(car), cycle, options), with_history);
}
Run run_default(ParallelCar car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_problem(Architecture::parallel, ParallelProblem(std::move(car), cycle, hybrid_options(options)), with_history);
}
Run run_default(SeriesCar car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_problem(Architecture::series, SeriesProblem(std::move(car), cycle, hybrid_options(options)), with_history);
}

Run run_default(BasCar car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_problem(Architecture::bas, BasProblem(std::move(car), cycle, hybrid_options(options)), with_history);
}

}  // namespace

Run simulate_default(const ConventionalCar& car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_default(car, cycle, options, with_history);
}

Run simulate_default(const ParallelCar& car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_default(car, cycle, options, with_history);
}

Run simulate_default(const SeriesCar& car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_default(car, cycle, options, with_history);
}

Run simulate_default(const BasCar& car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return run_default(car, cycle, options, with_history);
}

Run simulate_default(const AnyCar& car, const Cycle& cycle, const SimOptions& options, bool with_history) {
    return std::visit([&](const auto& c) { return run_default(c, cycle, options, with_history); }, car);
}

Run simulate_default(const std::filesystem::path& vehicle_file, const Cycle& cycle, const SimOptions& options,
                     bool with_history) {
    AnyCar car = io::load_vehicle(vehicle_file);
    return std::visit([&](auto& c) { return run_default(std::move(c), cycle, options, with_history); }, car);
}

}  // namespace hev
