// The commands of hevsim: each loads what its flags name, runs the core, and reports on stdout
// (text, or JSON from json_out.hpp with --json); progress goes to stderr.
#include "hev/io/vehicle.hpp"
#include "commands.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <type_traits>
#include <utility>
#include <variant>

#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/forward/hybrid.hpp"
#include "hev/io/fit.hpp"
#include "hev/optim/benchmark.hpp"
#include "hev/optim/dp.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/simulation.hpp"
#include "hev/units.hpp"
#include "hev/workflows.hpp"
#include "json_out.hpp"

namespace hevsim {

namespace {

template <class Vehicle>
hev::Run simulate(const Vehicle& vehicle, const hev::Cycle& cycle, bool hot, bool history) {
    hev::SimOptions opt;
    opt.hot_start = hot;
    return hev::simulate_default(vehicle, cycle, opt, history);
}
hev::Run simulate(const std::string& vehicle, const hev::Cycle& cycle, bool hot, bool history) {
    return simulate(hev::data::vehicle_path(vehicle), cycle, hot, history);
}

void write_history(const std::string& path, const hev::History& h) {
    std::ofstream out(path);
    if (!out) throw hev::InputError(path, "(file)", "cannot be written");
    out << "time_s,speed_kmh,wheel_power_kw,brake_power_kw,gear,engine_mode,engine_speed_rpm,engine_torque_nm,"
           "fuel_g_per_s,nox_mg_per_s,engine_temperature_k,gearbox_temperature_k,gearbox_efficiency,"
           "machine_power_kw,machine_electric_power_kw,battery_power_kw,soc,battery_temperature_k\n";
    for (std::size_t i = 0; i < h.time_s.size(); ++i) {
        out << h.time_s[i] << ',' << hev::units::m_s_to_kmh(h.speed_m_s[i]) << ',' << h.wheel_power_w[i] / 1e3 << ','
            << h.brake_power_w[i] / 1e3 << ',' << h.gear[i] << ',' << h.engine_mode[i] << ','
            << hev::units::rad_s_to_rpm(h.engine_speed_rad_s[i]) << ',' << h.engine_torque_nm[i] << ','
            << h.fuel_rate_kg_s[i] * 1e3 << ',' << h.nox_rate_kg_s[i] * 1e6 << ',' << h.engine_temperature_k[i]
            << ',' << h.gearbox_temperature_k[i] << ',' << h.gearbox_efficiency[i] << ','
            << h.machine_power_w[i] / 1e3 << ',' << h.machine_electric_power_w[i] / 1e3 << ','
            << h.battery_power_w[i] / 1e3 << ',' << h.soc[i] << ',' << h.battery_temperature_k[i] << '\n';
    }
}

void write_controls(const std::string& path, const hev::History& h) {
    std::ofstream out(path);
    if (!out) throw hev::InputError(path, "(file)", "cannot be written");
    out << "time_s,machine_power_w,engine_speed_rpm,soc\n";
    for (std::size_t k = 0; k < h.time_s.size(); ++k)
        out << h.time_s[k] << ',' << h.machine_power_w[k] << ',' << hev::units::rad_s_to_rpm(h.engine_speed_rad_s[k])
            << ',' << h.soc[k] << '\n';
}

/// The hybrid options the flags ask for: start, model and target.
hev::HybridOptions hybrid_options(const Options& o) {
    hev::HybridOptions opt;
    opt.sim.hot_start = o.hot_start;
    opt.hold_steps = o.hold;
    opt.quasi_static = o.quasi_static || (o.method == "dp" && !o.cold);
    if (o.target == "nox") {
        opt.objective.fuel_weight = 0.0;
        opt.objective.nox_weight = 1.0;
    }
    return opt;
}

/// The hybrid problem of the flags' vehicle and cycle; `what` names the feature that needs a
/// hybrid in the error a conventional car gets.
hev::AnyHybridProblem hybrid_problem(const Options& o, const std::string& what) {
    const auto cycle = hev::Cycle::load(hev::data::cycle_path(o.cycles.front()));
    return hev::load_hybrid_problem(hev::data::vehicle_path(o.vehicle), cycle, hybrid_options(o), what);
}

// ---- run ------------------------------------------------------------------------------------

bool wants_strategy(const Options& o) { return !o.strategy.empty() || !o.params.empty(); }

/// The parameters `--strategy NAME` (its defaults) or `--params FILE` name, for the problem.
template <class Problem>
hev::StrategyParams strategy_params(const Options& o, const Problem& problem) {
    const hev::StrategyParams params = o.params.empty()
        ? hev::StrategyParams::defaults(hev::strategy_kind(o.strategy, "--strategy"), problem)
        : hev::StrategyParams::load(o.params);
    if (!o.strategy.empty() && hev::strategy_kind(o.strategy, "--strategy") != params.kind)
        throw hev::InputError(o.params, "strategy", "is " + hev::to_string(params.kind) + ", not " + o.strategy);
    return params;
}

/// `hevsim run --strategy/--params`: a real-time strategy instead of the default rule.
hev::Run run_strategy(const Options& o) {
    return std::visit([&](const auto& problem) {
        const hev::StrategyParams params = strategy_params(o, problem);
        hev::Run run;
        run.vehicle = hev::vehicle_name(problem);
        run.architecture = hev::architecture_of(problem);
        run.result = hev::simulate_strategy(problem, params, run.history);
        return run;
    }, hybrid_problem(o, "--strategy"));
}

// ---- run --forward ----------------------------------------------------------------------------

/// The controls of a hybrid's forward run, as the problem's genes: those the strategy of
/// --strategy/--params applies, else those of the vehicle's rule-based strategy.
template <class Problem>
std::vector<double> forward_controls(const Options& o, const Problem& problem) {
    hev::History h;
    if (wants_strategy(o)) hev::simulate_strategy(problem, strategy_params(o, problem), h);
    else problem.simulate_rule({}, h);
    return hev::control_genes(problem, h);
}

/// Any vehicle file in the forward mode beside the kernel: a conventional car with its driving
/// rules, a hybrid with the controls of forward_controls.
ForwardReport run_forward(const Options& o, const hev::Cycle& cycle) {
    const auto path = hev::data::vehicle_path(o.vehicle);
    auto car = hev::io::load_vehicle(path);
    ForwardReport report{{}, hev::architecture_of(car), cycle.name, o.hot_start, {}, {}};
    report.vehicle = std::visit([](const auto& c) { return hev::name_of(c); }, car);
    if (auto* conventional = std::get_if<hev::ConventionalCar>(&car)) {
        if (wants_strategy(o))
            throw hev::InputError(path.string(), "architecture", "--strategy needs a hybrid (parallel, series or bas)");
        hev::SimOptions sim;
        sim.hot_start = o.hot_start;
        report.run = hev::compare_forward(hev::ConventionalProblem(std::move(*conventional), cycle, sim));
        return report;
    }
    report.controls = wants_strategy(o) ? (o.params.empty() ? o.strategy : o.params) : "rule";
    const auto forward = [&](const auto& problem) { return hev::compare_forward(problem, forward_controls(o, problem)); };
    if (auto* parallel = std::get_if<hev::ParallelCar>(&car))
        report.run = forward(hev::ParallelProblem(std::move(*parallel), cycle, hybrid_options(o)));
    else if (auto* bas = std::get_if<hev::BasCar>(&car))
        report.run = forward(hev::BasProblem(std::move(*bas), cycle, hybrid_options(o)));
    else
        report.run = forward(hev::SeriesProblem(std::get<hev::SeriesCar>(std::move(car)), cycle, hybrid_options(o)));
    return report;
}

void write_forward_history(const std::string& path, const hev::ForwardComparison& c) {
    std::ofstream out(path);
    if (!out) throw hev::InputError(path, "(file)", "cannot be written");
    out << "time_s,target_speed_kmh,speed_kmh,accelerator,brake,gear,engine_mode,engine_speed_rpm,engine_torque_nm,"
           "fuel_g_per_s,nox_mg_per_s,engine_temperature_k,gearbox_temperature_k,soc,battery_power_kw,"
           "battery_temperature_k\n";
    const auto& h = c.forward.history;
    const auto& b = c.detail.history;
    const bool battery = !b.soc.empty();
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (std::size_t i = 0; i < h.time_s.size(); ++i) {
        out << h.time_s[i] << ',' << hev::units::m_s_to_kmh(h.target_speed_m_s[i]) << ','
            << hev::units::m_s_to_kmh(h.speed_m_s[i]) << ',' << h.accelerator[i] << ',' << h.brake[i] << ','
            << h.gear[i] << ',' << h.engine_mode[i] << ',' << hev::units::rad_s_to_rpm(h.engine_speed_rad_s[i]) << ','
            << h.engine_torque_nm[i] << ',' << h.fuel_rate_kg_s[i] * 1e3 << ',' << h.nox_rate_kg_s[i] * 1e6 << ','
            << h.engine_temperature_k[i] << ',' << h.gearbox_temperature_k[i] << ',' << (battery ? b.soc[i] : nan)
            << ',' << (battery ? b.battery_power_w[i] / 1e3 : nan) << ','
            << (battery ? b.battery_temperature_k[i] : nan) << '\n';
    }
}

int cmd_run_forward(const Options& o, const hev::Cycle& cycle) {
    const ForwardReport r = run_forward(o, cycle);
    if (!o.history.empty()) write_forward_history(o.history, r.run);
    if (o.json) {
        std::cout << to_json(r).dump(2) << '\n';
        return 0;
    }
    const auto& t = r.run.forward.totals;
    const auto& k = r.run.kernel.totals;
    std::printf("%s on %s (%s start, forward mode%s%s)\n", r.vehicle.c_str(), r.cycle.c_str(),
                o.hot_start ? "hot" : "cold", r.controls.empty() ? "" : ", controls of ", r.controls.c_str());
    std::printf("                            forward       kernel\n");
    std::printf("  distance              %10.3f   %10.3f km\n", t.distance_km, k.distance_km);
    std::printf("  fuel                  %10.1f   %10.1f g\n", t.fuel_g, k.fuel_g);
    std::printf("  CO2 well-to-wheel     %10.1f   %10.1f g/km\n", t.co2_wtw_g_per_km, k.co2_wtw_g_per_km);
    std::printf("  NOx                   %10.1f   %10.1f mg/km\n", t.nox_mg_per_km, k.nox_mg_per_km);
    if (!std::isnan(t.final_soc)) std::printf("  final SOC             %10.4f   %10.4f\n", t.final_soc, k.final_soc);
    std::printf("  driver: max |v* - v|  %10.3f km/h, rms %.3f km/h; %ld CVODE steps\n",
                hev::units::m_s_to_kmh(r.run.forward.max_speed_error_m_s),
                hev::units::m_s_to_kmh(r.run.forward.rms_speed_error_m_s), r.run.forward.internal_steps);
    return 0;
}

}  // namespace

int cmd_run(const Options& o) {
    const auto cycle = hev::Cycle::load(hev::data::cycle_path(o.cycles.front()));
    if (o.forward) return cmd_run_forward(o, cycle);
    const bool strategy = wants_strategy(o);
    const auto run = strategy ? run_strategy(o) : simulate(o.vehicle, cycle, o.hot_start, !o.history.empty());
    if (!o.history.empty()) write_history(o.history, run.history);
    if (o.json) {
        std::cout << to_json(run, cycle.name, o.hot_start).dump(2) << '\n';
        return 0;
    }
    const auto& t = run.result.totals;
    std::printf("%s on %s (%s start%s%s)\n", run.vehicle.c_str(), cycle.name.c_str(), o.hot_start ? "hot" : "cold",
                strategy ? ", strategy " : "", strategy ? (o.params.empty() ? o.strategy : o.params).c_str() : "");
    std::printf("  distance              %10.3f km\n", t.distance_km);
    std::printf("  fuel                  %10.1f g   %6.2f l/100 km\n", t.fuel_g, t.fuel_l_per_100km);
    std::printf("  CO2 well-to-wheel     %10.1f g/km\n", t.co2_wtw_g_per_km);
    std::printf("  NOx                   %10.1f mg/km\n", t.nox_mg_per_km);
    if (!std::isnan(t.final_soc)) std::printf("  final SOC             %10.4f\n", t.final_soc);
    std::printf("  energy not supplied   %10.3f %%\n", t.energy_not_supplied_pct);
    std::printf("  energy audit closure  %10.2e (relative)\n", run.result.audit.closure_rel());
    return 0;
}

// ---- table ----------------------------------------------------------------------------------

namespace {

/// The engine of any car.
const hev::Engine& engine_of(const hev::AnyCar& car) {
    return std::visit([](const auto& c) -> const hev::Engine& { return hev::engine_of(c); }, car);
}

/// False when the engine file has no NOx table (the loader keeps zeros there): the car's NOx is
/// then unknown, not zero.
bool has_nox_map(const hev::Engine& e) {
    const auto& v = e.nox.values();
    return std::any_of(v.begin(), v.end(), [](double x) { return x != 0.0; });
}

/// Below this share of a conventional car's fuel on the same cycle a cold-start penalty is a
/// ratio of a few grams (a plug-in's engine starting once): shown, but marked.
constexpr double kTinyFuelShare = 0.05;

struct TableRow {
    std::string vehicle;
    hev::Architecture architecture = hev::Architecture::conventional;
    bool nox_map = true;
    hev::Totals cold, hot;
    double soc_start = 0;        ///< a charge-sustaining car's target
    double soc_floor = 0;        ///< a plug-in's target
    bool plug_in = false;
};

/// A charge-sustaining hybrid ending further than this from its start SOC is marked.
constexpr double kSocTolerance = 0.005;
/// A plug-in ending further than this above its SOC floor did not deplete its battery.
constexpr double kPlugInDepletedWithin = 0.02;

/// The marker of a run's final SOC: '+' a charge-sustaining hybrid not charge-balanced, '~' a
/// plug-in ending well above its SOC floor, ' ' otherwise.
char soc_mark(const TableRow& r, double final_soc) {
    if (r.architecture == hev::Architecture::conventional || std::isnan(final_soc)) return ' ';
    if (r.plug_in) return final_soc > r.soc_floor + kPlugInDepletedWithin ? '~' : ' ';
    return std::abs(final_soc - r.soc_start) > kSocTolerance ? '+' : ' ';
}

}  // namespace

int cmd_table(const Options& o) {
    const std::vector<std::string> cycles = o.cycles.empty() ? std::vector<std::string>{"nedc"} : o.cycles;
    // The vehicle column as wide as the longest preset name.
    int name_width = 20;
    for (const auto& v : hev::data::vehicle_presets()) name_width = std::max(name_width, static_cast<int>(v.size()));
    std::printf("%-*s %-14s %8s %8s %12s %10s %8s %7s %8s\n", name_width, "vehicle", "cycle", "fuel g", "l/100km",
                "CO2 WTW g/km", "NOx mg/km", "SOC end", "ENS %", "cold +%");
    bool any_tiny = false, any_unburnt = false, any_no_map = false, any_unbalanced = false, any_undepleted = false;
    for (const auto& c : cycles) {
        const auto cycle = hev::Cycle::load(hev::data::cycle_path(c));
        std::vector<TableRow> rows;
        double conventional_fuel = std::numeric_limits<double>::infinity();  // the least on this cycle
        for (const auto& v : hev::data::vehicle_presets()) {
            const auto car = hev::io::load_vehicle(hev::data::vehicle_path(v));  // once per vehicle and cycle
            TableRow row{v, hev::architecture_of(car), has_nox_map(engine_of(car)),
                         simulate(car, cycle, false, false).result.totals, simulate(car, cycle, true, false).result.totals};
            std::visit([&](const auto& c) {
                if constexpr (!std::is_same_v<std::decay_t<decltype(c)>, hev::ConventionalCar>) {
                    row.soc_start = c.soc_start;
                    row.soc_floor = c.battery.layout().soc_min;
                    row.plug_in = c.plug_in;
                }
            }, car);
            if (row.architecture == hev::Architecture::conventional)
                conventional_fuel = std::min(conventional_fuel, row.cold.fuel_kg);
            rows.push_back(std::move(row));
        }
        for (const auto& r : rows) {
            const auto& t = o.hot_start ? r.hot : r.cold;
            char soc[16] = "      - ", nox[16] = "    no map", cold[16] = "       -";
            const char mark = soc_mark(r, t.final_soc);
            any_unbalanced |= mark == '+';
            any_undepleted |= mark == '~';
            if (!std::isnan(t.final_soc)) std::snprintf(soc, sizeof soc, "%7.3f%c", t.final_soc, mark);
            if (r.nox_map) std::snprintf(nox, sizeof nox, "%10.1f", t.nox_mg_per_km);
            any_no_map |= !r.nox_map;
            if (r.hot.fuel_kg > 0) {
                const bool tiny = std::min(r.cold.fuel_kg, r.hot.fuel_kg) < kTinyFuelShare * conventional_fuel;
                std::snprintf(cold, sizeof cold, "%7.1f%s", 100.0 * (r.cold.fuel_kg / r.hot.fuel_kg - 1.0), tiny ? "*" : " ");
                any_tiny |= tiny;
            } else {
                any_unburnt = true;
            }
            std::printf("%-*s %-14s %8.1f %8.2f %12.1f %10s %8s %7.3f %8s\n", name_width, r.vehicle.c_str(), cycle.name.c_str(),
                        t.fuel_g, t.fuel_l_per_100km, t.co2_wtw_g_per_km, nox, soc, t.energy_not_supplied_pct, cold);
        }
    }
    std::printf("\nCO2 WTW: well-to-wheel CO2, the fuel's plus that of the electricity taken from the battery\n"
                "(Eq. 4.2-4.4). cold +%%: the extra fuel of a cold start over a hot one.\n");
    if (any_no_map) std::printf("no map: the engine file has no NOx table.\n");
    if (any_unbalanced)
        std::printf("+: the default rule ends more than %.3f from the start SOC: the run is not charge-balanced\n"
                    "   and its fuel is not comparable.\n",
                    kSocTolerance);
    if (any_undepleted)
        std::printf("~: a plug-in ending more than %.2f above its SOC floor: the cycle did not use up the battery.\n",
                    kPlugInDepletedWithin);
    if (any_unburnt) std::printf("cold +%% -: no fuel burnt from a hot start, so no ratio.\n");
    if (any_tiny)
        std::printf("*: fuel under %.0f %% of a conventional car's on the cycle; the ratio is of a few grams and says\n"
                    "   little.\n",
                    100.0 * kTinyFuelShare);
    return 0;
}

int cmd_list() {
    std::cout << "vehicles:\n";
    for (const auto& v : hev::data::vehicle_presets()) std::cout << "  " << v << '\n';
    std::cout << "cycles:\n";
    for (const auto& c : hev::data::cycle_presets()) std::cout << "  " << c << '\n';
    return 0;
}

// ---- optimize and calibrate -----------------------------------------------------------------

namespace {

std::atomic<bool> interrupted{false};
extern "C" void on_interrupt(int) { interrupted = true; }

/// From here on Ctrl-C only sets `interrupted`: the search stops after its generation, saves
/// its checkpoint and reports. Armed before the problem is built, so that a Ctrl-C while loading
/// is not lost.
void catch_interrupts() { std::signal(SIGINT, on_interrupt); }
/// Once the search has returned, a (second) Ctrl-C ends the program at once.
void release_interrupts() { std::signal(SIGINT, SIG_DFL); }

/// The hooks of a search run from the command line: Ctrl-C stops it, a progress line on stderr.
hev::WorkflowHooks cli_hooks(std::function<void(const hev::optim::GaGeneration&)> progress) {
    hev::WorkflowHooks hooks;
    hooks.stop = &interrupted;
    hooks.progress = std::move(progress);
    hooks.search_finished = [] {
        release_interrupts();
        std::fprintf(stderr, "\n");
    };
    return hooks;
}

/// Says that Ctrl-C came before the first generation: nothing was computed, and a checkpoint
/// being resumed is left as it was.
int report_interrupted_before_start() {
    std::fprintf(stderr, "hevsim: interrupted before the first generation; nothing written\n");
    return kInterruptedStatus;
}

/// The digests of the vehicle file and of every component file it names (a string value that
/// names an existing file beside it), keyed "vehicle.file", "vehicle.engine", "vehicle.battery.cell".
std::vector<std::pair<std::string, std::string>> vehicle_digests(const std::filesystem::path& vehicle) {
    std::vector<std::pair<std::string, std::string>> out{{"vehicle.file", hev::optim::file_digest(vehicle)}};
    std::ifstream in(vehicle, std::ios::binary);
    const auto j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
    const auto dir = vehicle.parent_path();
    const auto walk = [&](const auto& self, const nlohmann::json& node, const std::string& key) -> void {
        if (node.is_object()) {
            for (const auto& [k, v] : node.items()) self(self, v, key + "." + k);
        } else if (node.is_array()) {
            for (std::size_t i = 0; i < node.size(); ++i) self(self, node[i], key + "[" + std::to_string(i) + "]");
        } else if (node.is_string()) {
            std::error_code ec;
            const auto file = dir / node.get<std::string>();
            if (std::filesystem::is_regular_file(file, ec)) out.emplace_back(key, hev::optim::file_digest(file));
        }
    };
    walk(walk, j, "vehicle");
    return out;
}

/// What a checkpoint of `hevsim optimize bo` records beside the problem's own fingerprint: the
/// digests of the files it was read from and the target's name.
hev::optim::FingerprintExtras file_fingerprint(const Options& o) {
    hev::optim::FingerprintExtras extras;
    extras.vehicle = vehicle_digests(hev::data::vehicle_path(o.vehicle));
    extras.cycle = {{"cycle.file", hev::optim::file_digest(hev::data::cycle_path(o.cycles.front()))}};
    extras.options = {{"target", o.target}};
    return extras;
}

/// The benchmark optimizer over either hybrid: progress on stderr, result on stdout.
template <class Problem>
int optimize_bo(const Options& o, const Problem& problem) {
    hev::BenchmarkSettings s;
    s.ga = hev::benchmark_settings(problem.dimension());
    s.ga.population = o.population;
    s.ga.generations = o.generations;
    s.ga.seed = o.seed;
    if (!o.checkpoint.empty()) {
        s.ga.checkpoint_path = o.checkpoint;
        s.ga.checkpoint_every = 25;
        s.extras = file_fingerprint(o);
        if (o.resume) s.resume = o.checkpoint;
    }
    const auto r = hev::benchmark_optimize(problem, s, cli_hooks([&](const hev::optim::GaGeneration& g) {
        std::fprintf(stderr, "\rgeneration %6d/%d  best J %12.4f  mean %12.4f  %7.1f s", g.generation, o.generations,
                     g.best_so_far, g.mean, g.seconds);
        std::fflush(stderr);
    }));
    if (!r.started) return report_interrupted_before_start();
    if (!r.stopped_in.empty()) {
        if (r.checkpoint_written)
            std::fprintf(stderr, "hevsim: interrupted in the %s; %s written, continue with --resume\n",
                         r.stopped_in.c_str(), o.checkpoint.c_str());
        else
            std::fprintf(stderr, "hevsim: interrupted in the %s; nothing saved (no --checkpoint)\n", r.stopped_in.c_str());
    }
    if (!o.controls.empty()) write_controls(o.controls, r.history);
    if (o.json) {
        std::cout << to_json(r, problem.soc_start()).dump(2) << '\n';
    } else {
        std::printf("%s: GA stopped on %s after %d generations (%lld evaluations); seeds and refinement %lld "
                    "evaluations; %.1f s in all\n",
                    problem.cycle().name.c_str(), hev::optim::to_string(r.ga.status).c_str(), r.ga.generations,
                    static_cast<long long>(r.ga.evaluations), r.refine_evaluations, r.wall_seconds);
        std::printf("  J %.4f  fuel %.1f g  NOx %.1f mg  SOC %.4f -> %.4f\n", r.ga.best_fitness,
                    r.evaluation.fuel_kg * 1e3, r.evaluation.nox_kg * 1e6, problem.soc_start(),
                    r.evaluation.final_soc);
    }
    return r.ga.status == hev::optim::GaStatus::interrupted ? kInterruptedStatus : 0;
}

/// The kernel's run of a DP path, reported: the controls file, JSON or a summary.
template <class Problem, class Dp, class Grid>
int report_dp(const Options& o, const Problem& problem, const Dp& r, const Grid& grid, const std::string& what) {
    hev::History h;
    hev::Evaluation ev;
    const auto result = problem.simulate(r.genes, h, &ev);
    if (!o.controls.empty()) write_controls(o.controls, h);
    if (o.json) {
        std::cout << to_json(r, ev, result, problem.soc_start(), grid).dump(2) << '\n';
    } else {
        std::printf("%s: %s in %.1f s\n", problem.cycle().name.c_str(), what.c_str(), r.wall_seconds);
        std::printf("  J %.4f (DP value %.4f)  fuel %.1f g  NOx %.1f mg  SOC %.4f -> %.4f\n", ev.objective, r.value,
                    ev.fuel_kg * 1e3, ev.nox_kg * 1e6, problem.soc_start(), ev.final_soc);
    }
    return 0;
}

/// Dynamic programming on either hybrid, the kernel re-simulating its path: over SOC in the
/// quasi-static model, or (--cold) over SOC × engine temperature in the full model.
template <class Problem>
int optimize_dp(const Options& o, const Problem& problem) {
    if (o.cold) {
        hev::optim::DpColdSettings s;
        s.soc_points = o.soc_points.value_or(s.soc_points);
        s.temperature_points = o.temperature_points.value_or(s.temperature_points);
        s.control_points = o.control_points.value_or(s.control_points);
        const auto r = hev::optim::solve_dp_cold(problem, s);
        return report_dp(o, problem, r, s,
                         "cold DP on " + std::to_string(s.soc_points) + " SOC x " + std::to_string(s.temperature_points) +
                             " temperatures x " + std::to_string(s.control_points) + " controls");
    }
    if (o.temperature_points) throw hev::InputError("optimize dp", "--temperature-points", "is for --cold only");
    hev::optim::DpSettings s;
    s.soc_points = o.soc_points.value_or(s.soc_points);
    s.control_points = o.control_points.value_or(s.control_points);
    const auto r = hev::optim::solve_dp(problem, s);
    return report_dp(o, problem, r, s,
                     "DP on " + std::to_string(s.soc_points) + " SOC x " + std::to_string(s.control_points) + " controls");
}

/// `hevsim calibrate`: the shared workflow, its parameter file written, the result reported.
template <class Problem>
int calibrate(const Options& o, const Problem& problem) {
    const auto kind = hev::strategy_kind(o.strategy, "calibrate");
    hev::CalibrationSettings s;
    s.population = o.population;
    s.generations = o.generations;
    s.seed = o.seed;
    const auto r = hev::calibrate(problem, kind, s, cli_hooks([&](const hev::optim::GaGeneration& g) {
        std::fprintf(stderr, "\rcalibrating %s: generation %d/%d  best J %.3f", o.strategy.c_str(), g.generation,
                     o.generations, g.best_so_far);
    }));
    if (!r.started) return report_interrupted_before_start();
    release_interrupts();  // ECMS: no search ran to release them; the shot is short
    const int exit_status = r.status == hev::optim::GaStatus::interrupted ? kInterruptedStatus : 0;
    r.params.save(o.out);
    const auto& name = hev::vehicle_name(problem);
    if (o.json) {
        std::cout << to_json(r, {o.strategy, name, problem.cycle().name, o.target, o.out, problem.soc_start()}).dump(2)
                  << '\n';
        return exit_status;
    }
    if (exit_status != 0) std::printf("interrupted: the best parameters so far\n");
    std::printf("%s calibrated on %s / %s (%s target): %lld runs, %.1f s\n", o.strategy.c_str(), name.c_str(),
                problem.cycle().name.c_str(), o.target.c_str(), r.evaluations, r.search_seconds);
    for (const auto& n : r.params.names()) std::printf("  %-16s %14.6g\n", n.c_str(), r.params.get(n));
    std::printf("  fuel %.2f g, NOx %.1f mg, SOC %.4f -> %.4f; written to %s\n", r.evaluation.fuel_kg * 1e3,
                r.evaluation.nox_kg * 1e6, problem.soc_start(), r.evaluation.final_soc, o.out.c_str());
    return exit_status;
}

}  // namespace

int cmd_optimize(const Options& o) {
    if (o.method == "dp")
        return std::visit([&](const auto& problem) { return optimize_dp(o, problem); },
                          hybrid_problem(o, "dynamic programming"));
    catch_interrupts();
    return std::visit([&](const auto& problem) { return optimize_bo(o, problem); },
                      hybrid_problem(o, "the benchmark optimizer"));
}

int cmd_calibrate(const Options& o) {
    catch_interrupts();
    return std::visit([&](const auto& problem) { return calibrate(o, problem); }, hybrid_problem(o, "calibrate"));
}

namespace {

void print_map(const char* what, const hev::fit::FittedMap& m) {
    std::printf("  %-5s lambda %-8.3g cross-validated RMS %.3g %% (relative), fit RMS %.3g %%\n", what, m.smoothing,
                100 * m.cv_rms, 100 * m.fit_rms);
}

int fit_engine(const FitOptions& o) {
    const auto points = hev::fit::load_bench_points(o.input);
    const auto curves = hev::fit::load_torque_curves(o.full_load);
    hev::fit::SurfaceSettings s;
    s.speed_nodes = o.speed_nodes;
    s.torque_nodes = o.torque_nodes;
    s.folds = o.folds;
    const auto f = hev::fit::fit_engine(points, curves, s);
    hev::fit::write_engine(f, o.template_file, o.out, o.name, o.input);
    hev::Engine::load(o.out);  // the file must read back with the shipped loader
    if (o.json) {
        std::cout << to_json(f, o.out).dump(2) << '\n';
        return 0;
    }
    std::printf("engine map fitted to %d points on %zu x %zu nodes (%g-%g rpm, %g-%g N.m), %d-fold cross-validation:\n",
                f.points, f.speed_rpm.size(), f.torque_nm.size(), f.speed_rpm.front(), f.speed_rpm.back(),
                f.torque_nm.front(), f.torque_nm.back(), o.folds);
    print_map("fuel", f.fuel_g_per_s);
    if (f.nox_mg_per_s) print_map("NOx", *f.nox_mg_per_s);
    std::printf("written to %s\n", o.out.c_str());
    return 0;
}

int fit_gearbox_thermal(const FitOptions& o) {
    const auto trace = hev::fit::load_thermal_trace(o.input);
    std::optional<double> capacity;
    if (!o.gearbox.empty() && !o.fit_capacity)
        capacity = hev::Gearbox::load(o.gearbox).thermal.thermal_capacity_j_per_k;
    const auto f = hev::fit::fit_gearbox_thermal(trace, capacity);
    if (!o.out.empty()) {
        hev::fit::write_gearbox(f, o.gearbox, o.out, o.input);
        hev::Gearbox::load(o.out);
    }
    if (o.json) {
        std::cout << to_json(f, o.out).dump(2) << '\n';
        return 0;
    }
    std::printf("gearbox thermal model fitted to %zu samples of %s:\n", trace.time_s.size(), o.input.c_str());
    std::printf("  C_gb       %12.6g J/K%s\n", f.capacity_j_per_k, f.capacity_fitted ? "" : " (held, from --gearbox)");
    std::printf("  k1         %12.6g W/K      engine to gearbox\n", f.engine_conductance);
    std::printf("  k3 + k4(0) %12.6g W/K      body and still air (one term: the trace cannot split them)\n",
                f.still_air_and_body_conductance);
    std::printf("  k4'        %12.6g W.s/(m.K) air, per m/s of speed\n", f.conductance_per_speed);
    std::printf("  residual: RMS %.4g K, max %.4g K (the model re-run from %.2f K)\n", f.rms_k, f.max_abs_k,
                f.start_temperature_k);
    if (!o.out.empty()) std::printf("written to %s\n", o.out.c_str());
    return 0;
}

}  // namespace

int cmd_fit(const FitOptions& o) { return o.what == "engine" ? fit_engine(o) : fit_gearbox_thermal(o); }

}  // namespace hevsim
