// hevsim — command-line front end of the hevcpp core.
//
//   hevsim run --vehicle NAME|FILE --cycle NAME|FILE [--hot-start] [--json] [--history FILE.csv]
//   hevsim table [--cycle NAME|FILE]... [--hot-start]
//   hevsim list
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/simulation.hpp"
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
    "  --history FILE.csv    write the per-step time history to FILE.csv\n";

const char* usage_table =
    "usage: hevsim table [--cycle NAME|FILE]... [--hot-start]\n"
    "\n"
    "  --cycle NAME|FILE     cycle to run (repeatable; default: nedc)\n"
    "  --hot-start           start warm (default: cold) -- the table always shows the cold-start penalty too\n";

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
    if (o.command != "run" && o.command != "table" && o.command != "list")
        throw UsageError("unknown command '" + o.command + "' (valid: run, table, list)");
    for (i = 1; i < args.size(); ++i) {
        const auto& a = args[i];
        if (a == "--help" || a == "-h") o.help = true;
        else if (a == "--vehicle" && o.command == "run") o.vehicle = value(a);
        else if (a == "--cycle" && o.command != "list") o.cycles.push_back(value(a));
        else if (a == "--hot-start" && o.command != "list") o.hot_start = true;
        else if (a == "--json" && o.command == "run") o.json = true;
        else if (a == "--history" && o.command == "run") o.history = value(a);
        else throw UsageError("unknown option '" + a + "' for `hevsim " + o.command + "`");
    }
    if (o.help) return o;
    if (o.command == "run") {
        if (o.vehicle.empty()) throw UsageError("run needs --vehicle");
        if (o.cycles.size() != 1) throw UsageError("run needs exactly one --cycle");
    }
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

int cmd_run(const Options& o) {
    const auto cycle = hev::Cycle::load(hev::data::cycle_path(o.cycles.front()));
    const auto run = simulate(o.vehicle, cycle, o.hot_start, !o.history.empty());
    if (!o.history.empty()) write_history(o.history, run.history);
    if (o.json) {
        std::cout << to_json(run, cycle, o.hot_start).dump(2) << '\n';
        return 0;
    }
    const auto& t = run.result.totals;
    std::printf("%s on %s (%s start)\n", run.vehicle.c_str(), cycle.name.c_str(), o.hot_start ? "hot" : "cold");
    std::printf("  distance              %10.3f km\n", t.distance_km);
    std::printf("  fuel                  %10.1f g   %6.2f l/100 km\n", t.fuel_g, t.fuel_l_per_100km);
    std::printf("  CO2 well-to-wheel     %10.1f g/km\n", t.co2_wtw_g_per_km);
    std::printf("  NOx                   %10.1f mg/km\n", t.nox_mg_per_km);
    if (!std::isnan(t.final_soc)) std::printf("  final SOC             %10.4f\n", t.final_soc);
    std::printf("  energy not supplied   %10.3f %%\n", t.energy_not_supplied_pct);
    std::printf("  energy audit closure  %10.2e (relative)\n", run.result.audit.closure_rel());
    return 0;
}

int cmd_table(const Options& o) {
    const std::vector<std::string> cycles = o.cycles.empty() ? std::vector<std::string>{"nedc"} : o.cycles;
    std::printf("%-20s %-14s %8s %8s %9s %10s %7s %7s %8s\n", "vehicle", "cycle", "fuel g", "l/100km", "CO2 g/km",
                "NOx mg/km", "SOC end", "ENS %", "cold +%");
    for (const auto& c : cycles) {
        const auto cycle = hev::Cycle::load(hev::data::cycle_path(c));
        for (const auto& v : hev::data::vehicle_presets()) {
            const auto cold = simulate(v, cycle, false, false).result.totals;
            const auto hot = simulate(v, cycle, true, false).result.totals;
            const auto& t = o.hot_start ? hot : cold;
            char soc[16] = "      -";
            if (!std::isnan(t.final_soc)) std::snprintf(soc, sizeof soc, "%7.3f", t.final_soc);
            std::printf("%-20s %-14s %8.1f %8.2f %9.1f %10.1f %7s %7.3f %8.1f\n", v.c_str(), cycle.name.c_str(), t.fuel_g,
                        t.fuel_l_per_100km, t.co2_wtw_g_per_km, t.nox_mg_per_km, soc, t.energy_not_supplied_pct,
                        100.0 * (cold.fuel_kg / hot.fuel_kg - 1.0));
        }
    }
    return 0;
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
                      : o.command == "list" ? usage_list : usage_main);
        return 0;
    }
    try {
        if (o.command == "run") return cmd_run(o);
        if (o.command == "table") return cmd_table(o);
        return cmd_list();
    } catch (const hev::InputError& e) {
        std::cerr << "hevsim: error: " << e.what() << '\n';
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "hevsim: internal error: " << e.what() << '\n';
        return 3;
    }
}
