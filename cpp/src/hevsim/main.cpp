// hevsim — command-line front end of the hevcpp core. This file defines the commands and their
// flags (CLI11: `--help` per command, errors for unknown flags and bad values, exit status 2);
// commands.cpp runs them.
//
//   hevsim run --vehicle NAME|FILE --cycle NAME|FILE [--hot-start] [--json] [--history FILE.csv] [--forward]
//   hevsim table [--cycle NAME|FILE]... [--hot-start]
//   hevsim list
//   hevsim optimize bo|dp …
//   hevsim calibrate tlm-tot|tlm-rec|tlst|ecms|aecms --vehicle … --cycle … --out FILE
//   hevsim fit engine POINTS.csv --full-load CURVES.csv --template ENGINE.json --out FILE
//   hevsim fit gearbox-thermal TRACE.csv [--gearbox GEARBOX.json [--out FILE]]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstring>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "commands.hpp"
#include "hev/errors.hpp"

namespace {

using hevsim::Options;

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// Help that starts with the usage line ("usage: hevsim run [OPTIONS]"), then the description,
/// the options and the footer.
class Help : public CLI::Formatter {
public:
    Help() {
        label("Usage", "usage");
        label("SUBCOMMAND", "COMMAND");
    }
    std::string make_help(const CLI::App* app, std::string name, CLI::AppFormatMode mode) const override {
        if (mode == CLI::AppFormatMode::Sub) return make_expanded(app);
        return make_usage(app, name) + "\n" + make_description(app) + make_positionals(app) +
               make_groups(app, mode) + make_subcommands(app, mode) + "\n" + make_footer(app);
    }
};

bool is_digit(char c) { return c >= '0' && c <= '9'; }

/// A whole number, optionally negative (the core checks the range and names the setting).
const CLI::Validator whole_number(
    [](std::string& v) {
        const std::size_t digits = v.rfind('-', 0) == 0 ? 1 : 0;
        const bool ok = v.size() > digits && std::all_of(v.begin() + digits, v.end(), is_digit);
        return ok ? std::string() : "needs a whole number (got '" + v + "')";
    },
    "");
/// A whole number ≥ 0 (the GA's seed).
const CLI::Validator natural_number(
    [](std::string& v) {
        const bool ok = !v.empty() && std::all_of(v.begin(), v.end(), is_digit);
        return ok ? std::string() : "needs a whole number >= 0 (got '" + v + "')";
    },
    "");

void add_vehicle_and_cycle(CLI::App& cmd, Options& o, const char* vehicle_help) {
    cmd.add_option("--vehicle", o.vehicle, vehicle_help)->type_name("NAME|FILE");
    cmd.add_option("--cycle", o.cycles, "cycle preset or cycle CSV (time_s,speed_kmh[,grade_pct][,gear])")
        ->type_name("NAME|FILE");
}

void add_target(CLI::App& cmd, Options& o, const char* help) {
    cmd.add_option("--target", o.target, help)
        ->check(CLI::IsMember({"fuel", "nox"}).description(""))
        ->type_name("fuel|nox");
}

void add_ga_budget(CLI::App& cmd, Options& o) {
    cmd.add_option("--population", o.population, "individuals per generation")
        ->check(whole_number)
        ->type_name("N")
        ->capture_default_str();
    cmd.add_option("--generations", o.generations, "generations")
        ->check(whole_number)
        ->type_name("N")
        ->capture_default_str();
    cmd.add_option("--seed", o.seed, "random seed")->check(natural_number)->type_name("S")->capture_default_str();
}

void define_run(CLI::App& app, Options& o) {
    auto* cmd = app.add_subcommand("run", "Simulates one vehicle over one cycle.");
    add_vehicle_and_cycle(*cmd, o, "vehicle preset (see `hevsim list`) or vehicle JSON file");
    cmd->add_flag("--hot-start", o.hot_start, "start with a warm engine and gearbox (default: cold, at 298.15 K)");
    cmd->add_flag("--json", o.json, "print the result as one JSON object");
    cmd->add_option("--history", o.history, "write the per-step time history to FILE.csv")->type_name("FILE.csv");
    cmd->add_option("--strategy", o.strategy,
                    "a hybrid's real-time strategy with its defaults: tlm-tot, tlm-rec, tlst, ecms, aecms "
                    "(default: the vehicle's rule-based strategy)")
        ->type_name("NAME");
    cmd->add_option("--params", o.params, "a strategy parameter file (from `hevsim calibrate`)")->type_name("FILE");
    add_target(*cmd, o, "the objective the strategy weighs (default fuel)");
    cmd->add_flag("--forward", o.forward,
                  "the reference forward mode: a virtual driver follows the trace, CVODE integrates (slower); "
                  "a hybrid runs the controls of its rule or --strategy, compared with the fast kernel");
}

void define_table(CLI::App& app, Options& o) {
    // `hevsim table noise` (thesis Tab. 4.3) and `hevsim table oop` (Tab. 4.2) optimize and plot in
    // Python: the hevsim launcher routes them to hevcpp.studies before this program starts.
    auto* cmd = app.add_subcommand("table", "Simulates every vehicle preset over cycles and prints a table "
                                            "(`hevsim table noise`: thesis Tab. 4.3, BAS combustion noise; "
                                            "`hevsim table oop`: Tab. 4.2, the series car's OOP-cube variants).");
    cmd->add_option("--cycle", o.cycles, "cycle to run (repeatable; default: nedc)")->type_name("NAME|FILE");
    cmd->add_flag("--hot-start", o.hot_start,
                  "start warm (default: cold) -- the table always shows the cold-start penalty too");
}

void define_list(CLI::App& app) { app.add_subcommand("list", "Lists the vehicle and cycle presets."); }

void define_optimize(CLI::App& app, Options& o) {
    auto* cmd = app.add_subcommand("optimize", "Finds the best operating strategy of a hybrid on a cycle.");
    cmd->add_option("method", o.method, "bo: the benchmark optimizer over the hybrid's whole control vector (DP paths "
                                        "and the rule as seeds, a local SOC-balanced search, then a genetic "
                                        "algorithm); dp: dynamic programming over SOC")
        ->check(CLI::Validator(
            [](std::string& m) {
                return m == "bo" || m == "dp" ? std::string() : "unknown optimizer '" + m + "' (valid: bo, dp)";
            },
            ""))
        ->type_name("bo|dp");
    add_vehicle_and_cycle(*cmd, o, "a parallel or series hybrid (see `hevsim list`)");
    add_target(*cmd, o, "what to minimize (default fuel; final SOC held at its start)");
    cmd->add_flag("--hot-start", o.hot_start, "start with a warm engine and gearbox");
    add_ga_budget(*cmd, o);
    cmd->add_option("--hold", o.hold, "one gene per K steps")
        ->check(whole_number)
        ->type_name("K")
        ->capture_default_str();
    cmd->add_option("--checkpoint", o.checkpoint,
                    "write the optimizer's state every 25 generations or refinement sweeps, when stopped and at the end")
        ->type_name("FILE");
    cmd->add_flag("--resume", o.resume, "continue from --checkpoint");
    cmd->add_option("--controls", o.controls, "write the best control per step")->type_name("FILE.csv");
    cmd->add_flag("--json", o.json, "print the result as one JSON object");
    cmd->add_flag("--quasi-static", o.quasi_static, "the model DP solves (always on for dp)");
    cmd->add_option("--soc-points", o.soc_points, "dp: SOC grid nodes (default 1001; --cold: 61)")
        ->check(whole_number)
        ->type_name("N");
    cmd->add_option("--control-points", o.control_points, "dp: control candidates per step (default 101; --cold: 11)")
        ->check(whole_number)
        ->type_name("N");
    cmd->add_flag("--cold", o.cold,
                  "dp: the full model (cold or hot start as asked), the engine temperature a state beside SOC");
    cmd->add_option("--temperature-points", o.temperature_points, "dp --cold: engine-temperature grid nodes (default 16)")
        ->check(whole_number)
        ->type_name("N");
    cmd->footer(
        "dp solves the quasi-static model (hot engine and gearbox held, the battery's RC pair at rest, no engine\n"
        "inertia), a parallel or series hybrid's global optimum; bo on the same model: add --quasi-static.\n"
        "dp --cold solves the full model over SOC x engine temperature (the other states follow a reference path).\n"
        "Ctrl-C stops bo after the current generation or refinement sweep (in the DP seeds: once they are\n"
        "solved), writes the checkpoint, reports the best so far (\"status\": \"interrupted\", \"stopped_in\": the\n"
        "phase) and exits with status 130. --resume continues in the phase it stopped in (seeding, GA, final\n"
        "refinement) and ends with the uninterrupted run's result. It refuses a checkpoint written for another\n"
        "vehicle, component file, cycle, option, target, GA or workflow setting, naming what differs.");
}

void define_calibrate(CLI::App& app, Options& o) {
    auto* cmd = app.add_subcommand("calibrate", "Calibrates a real-time strategy for a hybrid on a cycle.");
    cmd->add_option("strategy", o.strategy, "the strategy to calibrate")
        ->type_name("tlm-tot|tlm-rec|tlst|ecms|aecms");
    add_vehicle_and_cycle(*cmd, o, "a parallel or series hybrid (see `hevsim list`)");
    cmd->add_option("--out", o.out, "the parameter file to write (JSON), for `hevsim run --params FILE`")
        ->type_name("FILE");
    add_target(*cmd, o, "what to minimize (default fuel)");
    cmd->add_flag("--hot-start", o.hot_start, "start with a warm engine and gearbox");
    cmd->add_flag("--quasi-static", o.quasi_static, "DP's model (hot, battery RC and temperature held)");
    add_ga_budget(*cmd, o);
    cmd->add_flag("--json", o.json, "print the result as one JSON object");
    cmd->footer(
        "The genetic algorithm searches the strategy's parameters for one mission, then the final SOC is\n"
        "steered onto its target (not plug-in: the start SOC) by shooting the strategy's SOC parameter\n"
        "(TLM and TLST c1, series TLM-REC soc_low, ECMS s; ECMS has only that one).\n"
        "Ctrl-C stops after the current generation, keeps the best so far (\"status\": \"interrupted\")\n"
        "and exits with status 130.");
}

void define_fit(CLI::App& app, hevsim::FitOptions& o) {
    auto* fit = app.add_subcommand("fit", "Fits component models to measured data.");
    fit->require_subcommand(1);
    auto* engine = fit->add_subcommand(
        "engine", "Fits an engine map (hevcpp-engine file) to scattered bench points.");
    engine->add_option("points", o.input, "bench points CSV: speed_rpm,torque_nm,fuel_g_per_s[,nox_mg_per_s]")
        ->required()
        ->type_name("POINTS.csv");
    engine->add_option("--full-load", o.full_load, "CSV speed_rpm,full_load_torque_nm,motoring_torque_nm")
        ->required()
        ->type_name("CURVES.csv");
    engine->add_option("--template", o.template_file,
                       "engine file whose fuel, displacement, idle speed, inertia and warm-up are copied")
        ->required()
        ->type_name("ENGINE.json");
    engine->add_option("--out", o.out, "the engine file to write")->required()->type_name("FILE");
    engine->add_option("--name", o.name, "the fitted engine's name (default: the template's)")->type_name("NAME");
    engine->add_option("--speed-nodes", o.speed_nodes, "grid nodes over the curve's speed range")
        ->check(whole_number)
        ->type_name("N")
        ->capture_default_str();
    engine->add_option("--torque-nodes", o.torque_nodes, "grid nodes from motoring to full-load torque")
        ->check(whole_number)
        ->type_name("N")
        ->capture_default_str();
    engine->add_option("--folds", o.folds, "k of the k-fold cross-validation that picks the smoothing")
        ->check(whole_number)
        ->type_name("K")
        ->capture_default_str();
    engine->add_flag("--json", o.json, "print the result as one JSON object");
    engine->footer("Regularised least squares: bilinear basis on the grid, thin-plate smoothness penalty, its weight\n"
                   "chosen by cross-validation (docs/models.md).");
    auto* gb = fit->add_subcommand("gearbox-thermal", "Fits the gearbox thermal coefficients to a measured trace.");
    gb->add_option("trace", o.input,
                   "CSV time_s,speed_kmh,gearbox_loss_w,engine_temperature_k,gearbox_temperature_k,ambient_temperature_k")
        ->required()
        ->type_name("TRACE.csv");
    gb->add_option("--gearbox", o.gearbox, "gearbox file: its C_gb is held, and --out copies it")->type_name("GEARBOX.json");
    gb->add_option("--out", o.out, "write --gearbox with the fitted coefficients")->type_name("FILE");
    gb->add_flag("--fit-capacity", o.fit_capacity, "fit C_gb too, even with --gearbox");
    gb->add_flag("--json", o.json, "print the result as one JSON object");
    gb->footer("C_gb dθ/dt = k1 (θ_ICE − θ) + P_loss − (k3 + k4 + k4' v)(θ − θ_air), linear least squares on the\n"
               "integrated equation. k3 and k4 share one term: the fit gives their sum, and --out splits it in the\n"
               "ratio of the --gearbox file's own k3 : k4.");
    for (auto* c : {engine, gb}) c->group("Commands");
    fit->callback([&o, engine]() { o.what = engine->parsed() ? "engine" : "gearbox-thermal"; });
}

/// What CLI11 cannot say: flags every run of a command needs, and flags that need each other.
void check_required(const std::string& command, const Options& o) {
    if (command == "run" || command == "optimize" || command == "calibrate") {
        if (command == "optimize" && o.method.empty()) throw UsageError("optimize needs a method (valid: bo, dp)");
        if (command == "calibrate" && o.strategy.empty())
            throw UsageError("calibrate needs a strategy (tlm-tot, tlm-rec, tlst, ecms, aecms)");
        if (command == "calibrate" && o.out.empty()) throw UsageError("calibrate needs --out FILE");
        if (o.vehicle.empty()) throw UsageError(command + " needs --vehicle");
        if (o.cycles.size() != 1) throw UsageError(command + " needs exactly one --cycle");
    }
    if (o.resume && o.checkpoint.empty()) throw UsageError("--resume needs --checkpoint FILE");
}

/// Unknown words on a command line: CLI11 collects them (allow_extras) so that the message can
/// name the command.
void refuse_extras(const CLI::App& cmd) {
    const auto extra = cmd.remaining();
    if (extra.empty()) return;
    const bool flag = extra.front().rfind('-', 0) == 0;
    throw UsageError(std::string(flag ? "unknown option '" : "unexpected argument '") + extra.front() +
                     "' for `hevsim " + cmd.get_name() + "`");
}

/// A command line that asks for nothing hevsim does: the reason, where help is, status 2.
int usage_error(const char* what) {
    std::cerr << "hevsim: " << what << "\n`hevsim --help` lists the commands, `hevsim COMMAND --help` their options.\n";
    return 2;
}

template <class O>
int run_command(const std::string& command, const O& o) {
    try {
        if constexpr (std::is_same_v<O, hevsim::FitOptions>) {
            return hevsim::cmd_fit(o);
        } else {
        if (command == "run") return hevsim::cmd_run(o);
        if (command == "table") return hevsim::cmd_table(o);
        if (command == "optimize") return hevsim::cmd_optimize(o);
        if (command == "calibrate") return hevsim::cmd_calibrate(o);
        return hevsim::cmd_list();
        }
    } catch (const hev::InputError& e) {
        std::cerr << "hevsim: error: " << e.what() << '\n';
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "hevsim: internal error: " << e.what() << '\n';
        return 3;
    }
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app("Simulates cars over driving cycles (hevcpp " HEV_VERSION ").", "hevsim");
    app.formatter(std::make_shared<Help>());
    app.set_version_flag("--version", "hevsim " HEV_VERSION);
    app.footer("hevsim COMMAND --help   options of a command");
    Options run, table, optimize, calibrate;
    hevsim::FitOptions fit;
    calibrate.population = 40;  // a strategy has a few parameters, not a control per step
    calibrate.generations = 60;
    define_run(app, run);
    define_table(app, table);
    define_list(app);
    define_optimize(app, optimize);
    define_calibrate(app, calibrate);
    define_fit(app, fit);
    for (auto* cmd : app.get_subcommands({})) cmd->allow_extras()->group("Commands");
    const auto options_of = [&](const std::string& command) -> const Options& {
        return command == "table" ? table : command == "optimize" ? optimize : command == "calibrate" ? calibrate : run;
    };
    const auto is_command = [&](const char* word) {
        const auto all = app.get_subcommands({});
        return std::any_of(all.begin(), all.end(), [&](const CLI::App* c) { return c->get_name() == word; });
    };
    std::string command;
    try {
        if (argc > 1 && argv[1][0] != '-' && !is_command(argv[1]))
            throw UsageError(std::string("unknown command '") + argv[1] +
                             "' (valid: run, table, list, optimize, calibrate, fit)");
        app.parse(argc, argv);
        const auto parsed = app.get_subcommands();
        if (parsed.empty()) throw UsageError("a command is required");
        command = parsed.front()->get_name();
        refuse_extras(*parsed.front());
        if (command == "fit") {
            if (!fit.out.empty() && fit.what == "gearbox-thermal" && fit.gearbox.empty())
                throw UsageError("fit gearbox-thermal --out needs --gearbox GEARBOX.json (the file it copies)");
        } else {
            check_required(command, options_of(command));
        }
    } catch (const CLI::ParseError& e) {
        if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
        return usage_error(e.what());
    } catch (const UsageError& e) {
        return usage_error(e.what());
    }
    if (command == "fit") return run_command(command, fit);
    return run_command(command, options_of(command));
}
