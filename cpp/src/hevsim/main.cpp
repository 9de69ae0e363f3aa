// hevsim — command-line front end of the hevcpp core.
//
//   hevsim run --vehicle NAME|FILE --cycle NAME|FILE [--hot-start] [--json] [--history FILE.csv]
//   hevsim table [--cycle NAME|FILE]... [--hot-start]
//   hevsim list
//   hevsim optimize bo|dp …
//   hevsim calibrate tlm-tot|tlm-rec|tlst|ecms|aecms --vehicle … --cycle … --out FILE
#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <limits>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/optim/benchmark.hpp"
#include "hev/optim/dp.hpp"
#include "hev/optim/ga.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"
#include "hev/simulation.hpp"
#include "hev/strategies/calibration.hpp"
#include "hev/units.hpp"

namespace {

struct Options {
    std::string command;
    std::string vehicle;
    std::vector<std::string> cycles;
    std::string history;
    bool hot_start = false;
    bool json = false;
    bool help = false;
    // optimize
    std::string method;              ///< "bo"
    std::string target = "fuel";     ///< fuel | nox
    int population = 200, generations = 500, hold = 1;
    std::uint64_t seed = 0;
    std::string checkpoint, controls;
    bool resume = false;
    bool quasi_static = false;
    int soc_points = 1001, control_points = 101;
    // strategies
    std::string strategy, params, out;  ///< run --strategy/--params; calibrate NAME --out
};

const char* usage_main =
    "usage: hevsim COMMAND [options]\n"
    "\n"
    "Simulates cars over driving cycles (hevcpp " HEV_VERSION ").\n"
    "\n"
    "commands:\n"
    "  run     simulate one vehicle over one cycle\n"
    "  table   simulate every vehicle preset over cycles and print a table\n"
    "  list    list the vehicle and cycle presets\n"
    "  optimize bo   find the best operating strategy of a hybrid with the benchmark optimizer\n"
    "  optimize dp   the global optimum of a hybrid by dynamic programming\n"
    "  calibrate     calibrate a real-time strategy for a hybrid on a cycle\n"
    "\n"
    "  hevsim COMMAND --help   options of a command\n"
    "  hevsim --version        print the version\n";

const char* usage_run =
    "usage: hevsim run --vehicle NAME|FILE --cycle NAME|FILE [options]\n"
    "\n"
    "  --vehicle NAME|FILE   vehicle preset (see `hevsim list`) or vehicle JSON file\n"
    "  --cycle NAME|FILE     cycle preset or cycle CSV (time_s,speed_kmh[,grade_pct][,gear])\n"
    "  --hot-start           start with a warm engine and gearbox (default: cold, at 298.15 K)\n"
    "  --json                print the result as one JSON object\n"
    "  --history FILE.csv    write the per-step time history to FILE.csv\n"
    "  --strategy NAME       a hybrid's real-time strategy with its defaults: tlm-tot, tlm-rec, tlst,\n"
    "                        ecms, aecms (default: the vehicle's rule-based strategy)\n"
    "  --params FILE         a strategy parameter file (from `hevsim calibrate`)\n"
    "  --target fuel|nox     the objective the strategy weighs (default fuel)\n";

const char* usage_table =
    "usage: hevsim table [--cycle NAME|FILE]... [--hot-start]\n"
    "\n"
    "  --cycle NAME|FILE     cycle to run (repeatable; default: nedc)\n"
    "  --hot-start           start warm (default: cold) -- the table always shows the cold-start penalty too\n";

const char* usage_optimize =
    "usage: hevsim optimize bo|dp --vehicle NAME|FILE --cycle NAME|FILE [options]\n"
    "\n"
    "bo: the benchmark optimizer, a genetic algorithm over the hybrid's whole control vector.\n"
    "dp: dynamic programming over SOC on the quasi-static model (hot engine and gearbox held, the\n"
    "    battery's RC pair at rest, no engine inertia), a parallel or series hybrid's global\n"
    "    optimum; --soc-points (1001) and --control-points (101) set the grid. bo on the same\n"
    "    model: add --quasi-static.\n"
    "\n"
    "  --vehicle NAME|FILE   a parallel or series hybrid (see `hevsim list`)\n"
    "  --cycle NAME|FILE     cycle preset or cycle CSV\n"
    "  --target fuel|nox     what to minimize (default fuel; final SOC held at its start)\n"
    "  --hot-start           start with a warm engine and gearbox\n"
    "  --population N        individuals per generation (default 200)\n"
    "  --generations N       generations (default 500)\n"
    "  --hold K              one gene per K steps (default 1)\n"
    "  --seed S              random seed (default 0)\n"
    "  --checkpoint FILE     write the optimizer's state every 25 generations and at the end\n"
    "  --resume              continue from --checkpoint\n"
    "  --controls FILE.csv   write the best control per step\n"
    "  --json                print the result as one JSON object\n"
    "  --quasi-static        the model DP solves (always on for dp)\n"
    "  --soc-points N        dp: SOC grid nodes (default 1001)\n"
    "  --control-points N    dp: control candidates per step (default 101)\n"
    "Ctrl-C stops bo after the current generation, writes the checkpoint, reports the best so far\n"
    "(\"status\": \"interrupted\") and exits with status 130. --resume refuses a checkpoint written\n"
    "for another vehicle, component file, cycle, option, target or GA setting, naming what differs.\n";

const char* usage_calibrate =
    "usage: hevsim calibrate tlm-tot|tlm-rec|tlst|ecms|aecms --vehicle NAME|FILE --cycle NAME|FILE --out FILE [options]\n"
    "\n"
    "Calibrates a real-time strategy's parameters for one mission with the genetic algorithm, then\n"
    "steers the final SOC onto its target (not plug-in: the start SOC) by shooting the strategy's\n"
    "SOC parameter (TLM and TLST c1, series TLM-REC soc_low, ECMS s; ECMS has only that one).\n"
    "Writes a parameter file for\n"
    "`hevsim run --params FILE`.\n"
    "\n"
    "  --vehicle NAME|FILE   a parallel or series hybrid (see `hevsim list`)\n"
    "  --cycle NAME|FILE     cycle preset or cycle CSV\n"
    "  --out FILE            the parameter file to write (JSON)\n"
    "  --target fuel|nox     what to minimize (default fuel)\n"
    "  --hot-start           start with a warm engine and gearbox\n"
    "  --quasi-static        DP's model (hot, battery RC and temperature held)\n"
    "  --population N        individuals per generation (default 40)\n"
    "  --generations N       generations (default 60)\n"
    "  --seed S              random seed (default 0)\n"
    "  --json                print the result as one JSON object\n"
    "Ctrl-C stops after the current generation, keeps the best so far (\"status\": \"interrupted\")\n"
    "and exits with status 130.\n";

const char* usage_list = "usage: hevsim list\n\nLists the vehicle and cycle presets.\n";

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

Options parse(int argc, char** argv) {
    Options o;
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty()) throw UsageError("a command is required");
    std::size_t i = 0;
    auto value = [&](const std::string& flag) {
        if (i + 1 >= args.size()) throw UsageError(flag + " needs a value");
        return args[++i];
    };
    if (args[0] == "--help" || args[0] == "-h") {
        o.help = true;
        return o;
    }
    if (args[0] == "--version") {
        o.command = "version";
        return o;
    }
    o.command = args[0];
    if (o.command != "run" && o.command != "table" && o.command != "list" && o.command != "optimize" &&
        o.command != "calibrate")
        throw UsageError("unknown command '" + o.command + "' (valid: run, table, list, optimize, calibrate)");
    i = 1;
    if (o.command == "calibrate") {
        o.population = 40;
        o.generations = 60;
        if (args.size() > 1 && args[1].rfind("--", 0) != 0) {
            o.strategy = args[1];
            i = 2;
        }
    }
    if (o.command == "optimize" && args.size() > 1 && args[1].rfind("--", 0) != 0) {
        o.method = args[1];
        if (o.method != "bo" && o.method != "dp") throw UsageError("unknown optimizer '" + o.method + "' (valid: bo, dp)");
        i = 2;
    }
    auto number = [&](const std::string& flag, auto& out) {
        const std::string v = value(flag);
        auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
        if (ec != std::errc() || p != v.data() + v.size()) throw UsageError(flag + " needs a whole number (got '" + v + "')");
    };
    const bool cal = o.command == "calibrate", run = o.command == "run";
    const bool opt = o.command == "optimize";
    for (; i < args.size(); ++i) {
        const auto& a = args[i];
        if (a == "--help" || a == "-h") o.help = true;
        else if (a == "--vehicle" && (run || opt || cal)) o.vehicle = value(a);
        else if (a == "--target" && (run || opt || cal)) o.target = value(a);
        else if (a == "--population" && (opt || cal)) number(a, o.population);
        else if (a == "--generations" && (opt || cal)) number(a, o.generations);
        else if (a == "--hold" && opt) number(a, o.hold);
        else if (a == "--seed" && (opt || cal)) number(a, o.seed);
        else if (a == "--strategy" && run) o.strategy = value(a);
        else if (a == "--params" && run) o.params = value(a);
        else if (a == "--out" && cal) o.out = value(a);
        else if (a == "--checkpoint" && opt) o.checkpoint = value(a);
        else if (a == "--resume" && opt) o.resume = true;
        else if (a == "--controls" && opt) o.controls = value(a);
        else if (a == "--quasi-static" && (opt || cal)) o.quasi_static = true;
        else if (a == "--soc-points" && opt) number(a, o.soc_points);
        else if (a == "--control-points" && opt) number(a, o.control_points);
        else if (a == "--cycle" && o.command != "list") o.cycles.push_back(value(a));
        else if (a == "--hot-start" && o.command != "list") o.hot_start = true;
        else if (a == "--json" && (run || opt || cal)) o.json = true;
        else if (a == "--history" && o.command == "run") o.history = value(a);
        else throw UsageError("unknown option '" + a + "' for `hevsim " + o.command + "`");
    }
    if (o.help) return o;
    if (run || opt || cal) {
        if (opt && o.method.empty()) throw UsageError("optimize needs a method (valid: bo, dp)");
        if (cal && o.strategy.empty()) throw UsageError("calibrate needs a strategy (tlm-tot, tlm-rec, tlst, ecms, aecms)");
        if (cal && o.out.empty()) throw UsageError("calibrate needs --out FILE");
        if (o.vehicle.empty()) throw UsageError(o.command + " needs --vehicle");
        if (o.cycles.size() != 1) throw UsageError(o.command + " needs exactly one --cycle");
    }
    if (o.target != "fuel" && o.target != "nox")
        throw UsageError("--target must be fuel or nox (got '" + o.target + "')");
    if (o.resume && o.checkpoint.empty()) throw UsageError("--resume needs --checkpoint FILE");
    return o;
}

hev::Run simulate(const std::string& vehicle, const hev::Cycle& cycle, bool hot, bool history) {
    hev::SimOptions opt;
    opt.hot_start = hot;
    return hev::simulate_default(hev::data::vehicle_path(vehicle), cycle, opt, history);
}

nlohmann::json to_json(const hev::Run& run, const hev::Cycle& cycle, bool hot) {
    const auto& t = run.result.totals;
    const auto& a = run.result.audit;
    nlohmann::json j;
    j["vehicle"] = run.vehicle;
    j["architecture"] = hev::to_string(run.architecture);
    j["cycle"] = cycle.name;
    j["hot_start"] = hot;
    j["fuel_g"] = t.fuel_g;
    j["fuel_l"] = t.fuel_l;
    j["fuel_l_per_100km"] = t.fuel_l_per_100km;
    j["nox_mg"] = t.nox_mg;
    j["nox_mg_per_km"] = t.nox_mg_per_km;
    j["co2_wtw_g_per_km"] = t.co2_wtw_g_per_km;
    j["distance_km"] = t.distance_km;
    j["duration_s"] = t.duration_s;
    j["energy_not_supplied_pct"] = t.energy_not_supplied_pct;
    j["final_soc"] = std::isnan(t.final_soc) ? nlohmann::json(nullptr) : nlohmann::json(t.final_soc);
    j["final_engine_temperature_k"] = t.final_engine_temperature_k;
    j["final_gearbox_temperature_k"] = t.final_gearbox_temperature_k;
    j["energy_audit"] = {
        {"unit", "J"},
        {"sources", {{"fuel_chemical", a.fuel_chemical}, {"battery_chemical", a.battery_chemical},
                     {"not_supplied", a.not_supplied}}},
        {"sinks", {{"engine_losses", a.engine_losses}, {"auxiliaries", a.auxiliaries},
                   {"speed_changes", a.speed_changes}, {"clutch_slip", a.clutch_slip},
                   {"gearbox_losses", a.gearbox_losses}, {"final_drive_losses", a.final_drive_losses},
                   {"machine_losses", a.machine_losses}, {"battery_losses", a.battery_losses},
                   {"friction_brakes", a.friction_brakes}, {"rolling", a.rolling}, {"aero", a.aero}}},
        {"stored", {{"potential", a.potential}, {"kinetic", a.kinetic}, {"rotational", a.rotational}}},
        {"residual", a.residual()},
        {"closure_rel", a.closure_rel()}};
    return j;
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

/// The hybrid options the flags ask for: start, model and target.
hev::HybridOptions hybrid_options(const Options& o) {
    hev::HybridOptions opt;
    opt.sim.hot_start = o.hot_start;
    opt.hold_steps = o.hold;
    opt.quasi_static = o.quasi_static || o.method == "dp";
    if (o.target == "nox") {
        opt.objective.fuel_weight = 0.0;
        opt.objective.nox_weight = 1.0;
    }
    return opt;
}

/// Calls f with the hybrid problem of the flags' vehicle and cycle (parallel or series), or
/// throws an InputError naming the vehicle file.
template <class F>
auto with_hybrid(const Options& o, const char* what, F&& f) {
    const auto path = hev::data::vehicle_path(o.vehicle);
    const auto cycle = hev::Cycle::load(hev::data::cycle_path(o.cycles.front()));
    switch (hev::architecture_of(path)) {
        case hev::Architecture::parallel: return f(hev::ParallelProblem(hev::ParallelCar::load(path), cycle, hybrid_options(o)));
        case hev::Architecture::series: return f(hev::SeriesProblem(hev::SeriesCar::load(path), cycle, hybrid_options(o)));
        case hev::Architecture::conventional: break;
    }
    throw hev::InputError(path.string(), "architecture", std::string(what) + " needs a hybrid (parallel or series)");
}

const std::string& name_of(const hev::ParallelProblem& p) { return p.car().drivetrain.name; }
const std::string& name_of(const hev::SeriesProblem& p) { return p.car().name; }
hev::Architecture architecture_of(const hev::ParallelProblem&) { return hev::Architecture::parallel; }
hev::Architecture architecture_of(const hev::SeriesProblem&) { return hev::Architecture::series; }

/// `hevsim run --strategy/--params`: a real-time strategy instead of the default rule.
hev::Run run_strategy(const Options& o) {
    return with_hybrid(o, "--strategy", [&](const auto& problem) {
        const hev::StrategyParams params = o.params.empty()
            ? hev::StrategyParams::defaults(hev::strategy_kind(o.strategy, "--strategy"), problem)
            : hev::StrategyParams::load(o.params);
        if (!o.strategy.empty() && hev::strategy_kind(o.strategy, "--strategy") != params.kind)
            throw hev::InputError(o.params, "strategy", "is " + hev::to_string(params.kind) + ", not " + o.strategy);
        hev::Run run;
        run.vehicle = name_of(problem);
        run.architecture = architecture_of(problem);
        run.result = hev::simulate_strategy(problem, params, run.history);
        return run;
    });
}

int cmd_run(const Options& o) {
    const auto cycle = hev::Cycle::load(hev::data::cycle_path(o.cycles.front()));
    const bool strategy = !o.strategy.empty() || !o.params.empty();
    const auto run = strategy ? run_strategy(o) : simulate(o.vehicle, cycle, o.hot_start, !o.history.empty());
    if (!o.history.empty()) write_history(o.history, run.history);
    if (o.json) {
        std::cout << to_json(run, cycle, o.hot_start).dump(2) << '\n';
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

/// The engine of any vehicle file.
hev::Engine engine_of(const std::filesystem::path& vehicle) {
    switch (hev::architecture_of(vehicle)) {
        case hev::Architecture::parallel: return hev::ParallelCar::load(vehicle).drivetrain.engine;
        case hev::Architecture::series: return hev::SeriesCar::load(vehicle).engine;
        case hev::Architecture::conventional: break;
    }
    return hev::ConventionalCar::load(vehicle).engine;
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
};

int cmd_table(const Options& o) {
    const std::vector<std::string> cycles = o.cycles.empty() ? std::vector<std::string>{"nedc"} : o.cycles;
    std::printf("%-20s %-14s %8s %8s %12s %10s %7s %7s %8s\n", "vehicle", "cycle", "fuel g", "l/100km",
                "CO2 WTW g/km", "NOx mg/km", "SOC end", "ENS %", "cold +%");
    bool any_tiny = false, any_unburnt = false, any_no_map = false;
    for (const auto& c : cycles) {
        const auto cycle = hev::Cycle::load(hev::data::cycle_path(c));
        std::vector<TableRow> rows;
        double conventional_fuel = std::numeric_limits<double>::infinity();  // the least on this cycle
        for (const auto& v : hev::data::vehicle_presets()) {
            const auto path = hev::data::vehicle_path(v);
            TableRow row{v, hev::architecture_of(path), has_nox_map(engine_of(path)),
                         simulate(v, cycle, false, false).result.totals, simulate(v, cycle, true, false).result.totals};
            if (row.architecture == hev::Architecture::conventional)
                conventional_fuel = std::min(conventional_fuel, row.cold.fuel_kg);
            rows.push_back(std::move(row));
        }
        for (const auto& r : rows) {
            const auto& t = o.hot_start ? r.hot : r.cold;
            char soc[16] = "      -", nox[16] = "    no map", cold[16] = "       -";
            if (!std::isnan(t.final_soc)) std::snprintf(soc, sizeof soc, "%7.3f", t.final_soc);
            if (r.nox_map) std::snprintf(nox, sizeof nox, "%10.1f", t.nox_mg_per_km);
            any_no_map |= !r.nox_map;
            if (r.hot.fuel_kg > 0) {
                const bool tiny = std::min(r.cold.fuel_kg, r.hot.fuel_kg) < kTinyFuelShare * conventional_fuel;
                std::snprintf(cold, sizeof cold, "%7.1f%s", 100.0 * (r.cold.fuel_kg / r.hot.fuel_kg - 1.0), tiny ? "*" : " ");
                any_tiny |= tiny;
            } else {
                any_unburnt = true;
            }
            std::printf("%-20s %-14s %8.1f %8.2f %12.1f %10s %7s %7.3f %8s\n", r.vehicle.c_str(), cycle.name.c_str(),
                        t.fuel_g, t.fuel_l_per_100km, t.co2_wtw_g_per_km, nox, soc, t.energy_not_supplied_pct, cold);
        }
    }
    std::printf("\nCO2 WTW: well-to-wheel CO2, the fuel's plus that of the electricity taken from the battery\n"
                "(Eq. 4.2-4.4). cold +%%: the extra fuel of a cold start over a hot one.\n");
    if (any_no_map) std::printf("no map: the engine file has no NOx table.\n");
    if (any_unburnt) std::printf("cold +%% -: no fuel burnt from a hot start, so no ratio.\n");
    if (any_tiny)
        std::printf("*: fuel under %.0f %% of a conventional car's on the cycle; the ratio is of a few grams and says\n"
                    "   little.\n",
                    100.0 * kTinyFuelShare);
    return 0;
}

std::atomic<bool> interrupted{false};
extern "C" void on_interrupt(int) { interrupted = true; }

/// Exit status of a run stopped by Ctrl-C (128 + SIGINT, as a shell reports a killed program).
constexpr int kInterruptedStatus = 130;

/// From here on Ctrl-C only sets `interrupted`: the optimizer stops after its generation, saves
/// its checkpoint and reports. Armed before the problem is built, so that a Ctrl-C while loading
/// is not lost.
void catch_interrupts() { std::signal(SIGINT, on_interrupt); }
/// Once the optimizer has returned, a (second) Ctrl-C ends the program at once.
void release_interrupts() { std::signal(SIGINT, SIG_DFL); }

/// True (and says so) when Ctrl-C came before the first generation: nothing was computed, and a
/// checkpoint being resumed is left as it was.
bool interrupted_before_start() {
    if (!interrupted) return false;
    std::fprintf(stderr, "hevsim: interrupted before the first generation; nothing written\n");
    return true;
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

/// What the checkpoint of `hevsim optimize bo` must match to resume: the problem's fingerprint
/// with the digests of the files it was read from and the target's name.
template <class Problem>
hev::optim::Fingerprint cli_fingerprint(const Options& o, const Problem& problem) {
    hev::optim::FingerprintExtras extras;
    extras.vehicle = vehicle_digests(hev::data::vehicle_path(o.vehicle));
    extras.cycle = {{"cycle.file", hev::optim::file_digest(hev::data::cycle_path(o.cycles.front()))}};
    extras.options = {{"target", o.target}};
    return hev::optim::fingerprint_of(problem, extras);
}

void write_controls(const std::string& path, const hev::History& h) {
    std::ofstream out(path);
    if (!out) throw hev::InputError(path, "(file)", "cannot be written");
    out << "time_s,machine_power_w,engine_speed_rpm,soc\n";
    for (std::size_t k = 0; k < h.time_s.size(); ++k)
        out << h.time_s[k] << ',' << h.machine_power_w[k] << ',' << hev::units::rad_s_to_rpm(h.engine_speed_rad_s[k])
            << ',' << h.soc[k] << '\n';
}

/// The benchmark optimizer over any hybrid problem: progress on stderr, result on stdout.
template <class Problem>
int optimize_bo(const Options& o, const Problem& problem) {
    hev::optim::GaSettings s;
    s.population = o.population;
    s.generations = o.generations;
    s.seed = o.seed;
    // About two mutated genes per child with a wide first step: children explore single time
    // steps rather than blur the whole control sequence (as hevcpp.benchmark_settings).
    s.mutation_rate = std::min(1.0, 2.0 / std::max(problem.dimension(), 1));
    s.mutation_scale_start = 0.3;
    s.stall_generations = 0;
    if (!o.checkpoint.empty()) {
        s.checkpoint_path = o.checkpoint;
        s.checkpoint_every = 25;
        s.fingerprint = cli_fingerprint(o, problem);
    }
    const hev::optim::GeneticAlgorithm ga(s, problem.lower_bounds(), problem.upper_bounds());
    hev::History seed_history;
    problem.simulate_rule({}, seed_history);
    const auto seed = hev::optim::genes_from_steps(
        problem.genome(), std::is_same_v<Problem, hev::ParallelProblem> ? seed_history.machine_power_w
                                                                       : seed_history.engine_speed_rad_s);
    hev::optim::GaHooks hooks;
    hooks.stop = &interrupted;
    hooks.progress = [&](const hev::optim::GaGeneration& g) {
        std::fprintf(stderr, "\rgeneration %6d/%d  best J %12.4f  mean %12.4f  %7.1f s", g.generation, s.generations,
                     g.best_so_far, g.mean, g.seconds);
        std::fflush(stderr);
    };
    const auto fitness = hev::optim::objective_of(problem);
    if (interrupted_before_start()) return kInterruptedStatus;
    const auto r = o.resume ? ga.resume(o.checkpoint, fitness, hooks) : ga.run(fitness, seed, hooks);
    release_interrupts();
    std::fprintf(stderr, "\n");
    hev::History h;
    hev::Evaluation ev;
    const auto result = problem.simulate(r.best, h, &ev);
    if (!o.controls.empty()) write_controls(o.controls, h);
    nlohmann::json j;
    j["status"] = hev::optim::to_string(r.status);
    j["generations"] = r.generations;
    j["evaluations"] = r.evaluations;
    j["objective"] = r.best_fitness;
    j["fuel_g"] = ev.fuel_kg * 1e3;
    j["nox_mg"] = ev.nox_kg * 1e6;
    j["final_soc"] = ev.final_soc;
    j["soc_start"] = problem.soc_start();
    j["energy_not_supplied_pct"] = 100.0 * ev.not_supplied_share;
    j["co2_wtw_g_per_km"] = result.totals.co2_wtw_g_per_km;
    j["wall_s"] = r.wall_seconds;
    j["evals_per_s"] = r.evaluations / std::max(r.wall_seconds, 1e-9);
    j["operator_share"] = r.operator_share();
    if (o.json) {
        std::cout << j.dump(2) << '\n';
    } else {
        std::printf("%s: stopped on %s after %d generations (%lld evaluations, %.1f s)\n", problem.cycle().name.c_str(),
                    j["status"].get<std::string>().c_str(), r.generations, static_cast<long long>(r.evaluations),
                    r.wall_seconds);
        std::printf("  J %.4f  fuel %.1f g  NOx %.1f mg  SOC %.4f -> %.4f\n", r.best_fitness, ev.fuel_kg * 1e3,
                    ev.nox_kg * 1e6, problem.soc_start(), ev.final_soc);
    }
    return r.status == hev::optim::GaStatus::interrupted ? kInterruptedStatus : 0;
}


/// Dynamic programming on any hybrid problem (quasi-static), the kernel re-simulating its path.
template <class Problem>
int optimize_dp(const Options& o, const Problem& problem) {
    hev::optim::DpSettings s;
    s.soc_points = o.soc_points;
    s.control_points = o.control_points;
    const auto r = hev::optim::solve_dp(problem, s);
    hev::History h;
    hev::Evaluation ev;
    const auto result = problem.simulate(r.genes, h, &ev);
    if (!o.controls.empty()) write_controls(o.controls, h);
    nlohmann::json j;
    j["value"] = r.value;
    j["objective"] = ev.objective;
    j["interpolation_error_pct"] = 100.0 * (r.value / ev.objective - 1.0);
    j["fuel_g"] = ev.fuel_kg * 1e3;
    j["nox_mg"] = ev.nox_kg * 1e6;
    j["final_soc"] = ev.final_soc;
    j["soc_start"] = problem.soc_start();
    j["co2_wtw_g_per_km"] = result.totals.co2_wtw_g_per_km;
    j["wall_s"] = r.wall_seconds;
    j["grid"] = {s.soc_points, s.control_points};
    if (o.json) {
        std::cout << j.dump(2) << '\n';
    } else {
        std::printf("%s: DP on %d SOC x %d controls in %.1f s\n", problem.cycle().name.c_str(), s.soc_points,
                    s.control_points, r.wall_seconds);
        std::printf("  J %.4f (DP value %.4f)  fuel %.1f g  NOx %.1f mg  SOC %.4f -> %.4f\n", ev.objective, r.value,
                    ev.fuel_kg * 1e3, ev.nox_kg * 1e6, problem.soc_start(), ev.final_soc);
    }
    return 0;
}

int cmd_optimize(const Options& o) {
    const auto path = hev::data::vehicle_path(o.vehicle);
    const auto cycle = hev::Cycle::load(hev::data::cycle_path(o.cycles.front()));
    const hev::HybridOptions opt = hybrid_options(o);
    if (o.method == "dp") {
        switch (hev::architecture_of(path)) {
            case hev::Architecture::parallel:
                return optimize_dp(o, hev::ParallelProblem(hev::ParallelCar::load(path), cycle, opt));
            case hev::Architecture::series:
                return optimize_dp(o, hev::SeriesProblem(hev::SeriesCar::load(path), cycle, opt));
            case hev::Architecture::conventional: break;
        }
        throw hev::InputError(path.string(), "architecture", "dynamic programming needs a hybrid (parallel or series)");
    }
    catch_interrupts();
    switch (hev::architecture_of(path)) {
        case hev::Architecture::parallel:
            return optimize_bo(o, hev::ParallelProblem(hev::ParallelCar::load(path), cycle, opt));
        case hev::Architecture::series:
            return optimize_bo(o, hev::SeriesProblem(hev::SeriesCar::load(path), cycle, opt));
        case hev::Architecture::conventional: break;
    }
    throw hev::InputError(path.string(), "architecture", "the benchmark optimizer needs a hybrid (parallel or series)");
}

/// `hevsim calibrate`: the GA over the strategy's free parameters, then the SOC shot.
template <class Problem>
int calibrate(const Options& o, const Problem& problem) {
    const auto kind = hev::strategy_kind(o.strategy, "calibrate");
    const auto base = hev::StrategyParams::defaults(kind, problem);
    hev::StrategyParams best = base;
    long long runs = 0;
    double seconds = 0;
    auto status = hev::optim::GaStatus::generations;
    const auto free = hev::Calibration::default_parameters(kind, problem);
    if (kind != hev::StrategyKind::ecms) {  // ECMS has one parameter: the shot alone finds it
        const hev::Calibration cal(problem, base, free);
        hev::optim::GaSettings s;
        s.population = o.population;
        s.generations = o.generations;
        s.seed = o.seed;
        s.stall_generations = 0;
        s.mutation_rate = std::min(1.0, 2.0 / cal.dimension());
        s.mutation_scale_start = 0.2;
        const hev::optim::GeneticAlgorithm ga(s, cal.lower_bounds(), cal.upper_bounds());
        hev::optim::GaHooks hooks;
        hooks.stop = &interrupted;
        hooks.progress = [&](const hev::optim::GaGeneration& g) {
            std::fprintf(stderr, "\rcalibrating %s: generation %d/%d  best J %.3f", o.strategy.c_str(), g.generation,
                         o.generations, g.best_so_far);
        };
        const auto x0 = cal.vector(base);
        if (interrupted_before_start()) return kInterruptedStatus;
        const auto r = ga.run(hev::optim::objective_of(cal), x0, hooks);
        release_interrupts();
        std::fprintf(stderr, "\n");
        status = r.status;
        best = cal.params(r.best);
        runs = r.history.empty() ? 0 : r.history.back().evaluations;
        seconds = r.wall_seconds;
    }
    if (kind == hev::StrategyKind::ecms && interrupted_before_start()) return kInterruptedStatus;
    release_interrupts();  // the shot is short; a Ctrl-C during it ends the program
    const auto shot = hev::steer_soc(problem, best, free);
    const int exit_status = status == hev::optim::GaStatus::interrupted ? kInterruptedStatus : 0;
    shot.params.save(o.out);
    const auto& ev = shot.evaluation;
    if (o.json) {
        nlohmann::json j;
        j["status"] = hev::optim::to_string(status);
        j["strategy"] = o.strategy;
        j["vehicle"] = name_of(problem);
        j["cycle"] = problem.cycle().name;
        j["target"] = o.target;
        j["parameters"] = nlohmann::json::object();
        for (const auto& n : shot.params.names()) j["parameters"][n] = shot.params.get(n);
        j["objective"] = ev.objective;
        j["fuel_g"] = ev.fuel_kg * 1e3;
        j["nox_mg"] = ev.nox_kg * 1e6;
        j["soc_start"] = problem.soc_start();
        j["final_soc"] = ev.final_soc;
        j["soc_converged"] = shot.converged;
        j["runs"] = runs + shot.runs;
        j["ga_seconds"] = seconds;
        j["out"] = o.out;
        std::cout << j.dump(2) << '\n';
        return exit_status;
    }
    if (exit_status != 0) std::printf("interrupted: the best parameters so far\n");
    std::printf("%s calibrated on %s / %s (%s target): %lld runs, %.1f s\n", o.strategy.c_str(),
                name_of(problem).c_str(), problem.cycle().name.c_str(), o.target.c_str(), runs + shot.runs, seconds);
    for (const auto& n : shot.params.names()) std::printf("  %-16s %14.6g\n", n.c_str(), shot.params.get(n));
    std::printf("  fuel %.2f g, NOx %.1f mg, SOC %.4f -> %.4f; written to %s\n", ev.fuel_kg * 1e3, ev.nox_kg * 1e6,
                problem.soc_start(), ev.final_soc, o.out.c_str());
    return exit_status;
}

int cmd_calibrate(const Options& o) {
    catch_interrupts();
    return with_hybrid(o, "calibrate", [&](const auto& problem) { return calibrate(o, problem); });
}

int cmd_list() {
    std::cout << "vehicles:\n";
    for (const auto& v : hev::data::vehicle_presets()) std::cout << "  " << v << '\n';
    std::cout << "cycles:\n";
    for (const auto& c : hev::data::cycle_presets()) std::cout << "  " << c << '\n';
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    try {
        o = parse(argc, argv);
    } catch (const UsageError& e) {
        std::cerr << "hevsim: " << e.what() << "\n\n" << usage_main;
        return 2;
    }
    if (o.command == "version") {
        std::cout << "hevsim " HEV_VERSION "\n";
        return 0;
    }
    if (o.help) {
        std::cout << (o.command == "run" ? usage_run : o.command == "table" ? usage_table
                      : o.command == "list" ? usage_list : o.command == "optimize" ? usage_optimize
                      : o.command == "calibrate" ? usage_calibrate : usage_main);
        return 0;
    }
    try {
        if (o.command == "run") return cmd_run(o);
        if (o.command == "table") return cmd_table(o);
        if (o.command == "optimize") return cmd_optimize(o);
        if (o.command == "calibrate") return cmd_calibrate(o);
        return cmd_list();
    } catch (const hev::InputError& e) {
        std::cerr << "hevsim: error: " << e.what() << '\n';
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "hevsim: internal error: " << e.what() << '\n';
        return 3;
    }
}
