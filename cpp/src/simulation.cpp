#include "hev/simulation.hpp"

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
    }
    return "?";
}

Architecture architecture_of(const std::filesystem::path& vehicle_file) {
    const auto r = io::JsonReader::open(vehicle_file);
    const auto a = r.choice("architecture", {"conventional", "parallel", "series"});
    return a == "conventional" ? Architecture::conventional : a == "parallel" ? Architecture::parallel
                                                                               : Architecture::series;
}

Run simulate_default(const std::filesystem::path& vehicle_file, const Cycle& cycle, const SimOptions& options,
                     bool with_history) {
    Run run;
    run.architecture = architecture_of(vehicle_file);
    switch (run.architecture) {
        case Architecture::conventional: {
            const ConventionalProblem p(io::load_conventional_car(vehicle_file), cycle, options);
            run.vehicle = p.car().name;
            run.result = with_history ? p.simulate(run.history) : p.evaluate();
            break;
        }
        case Architecture::parallel: {
            HybridOptions o;
            o.sim = options;
            const ParallelProblem p(io::load_parallel_car(vehicle_file), cycle, o);
            run.vehicle = p.car().drivetrain.name;
            run.result = with_history ? p.simulate_rule(ParallelRule{}, run.history) : p.result_rule(ParallelRule{});
            break;
        }
        case Architecture::series: {
            HybridOptions o;
            o.sim = options;
            const SeriesProblem p(io::load_series_car(vehicle_file), cycle, o);
            run.vehicle = p.car().name;
            run.result = with_history ? p.simulate_rule(SeriesRule{}, run.history) : p.result_rule(SeriesRule{});
            break;
        }
    }
    return run;
}

}  // namespace hev
