#include "json_out.hpp"

#include <algorithm>
#include <cmath>

#include "hev/units.hpp"

namespace hevsim {

namespace {
/// NaN (no battery: no final SOC) as JSON null, which every reader takes.
nlohmann::json number_or_null(double x) { return std::isnan(x) ? nlohmann::json(nullptr) : nlohmann::json(x); }

nlohmann::json audit_json(const hev::EnergyAudit& a) {
    return {{"unit", "J"},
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
}

/// The totals every run reports, forward or kernel.
void add_totals(nlohmann::json& j, const hev::Totals& t) {
    j["fuel_g"] = t.fuel_g;
    j["fuel_l"] = t.fuel_l;
    j["fuel_l_per_100km"] = t.fuel_l_per_100km;
    j["nox_mg"] = t.nox_mg;
    j["nox_mg_per_km"] = t.nox_mg_per_km;
    j["co2_wtw_g_per_km"] = t.co2_wtw_g_per_km;
    j["distance_km"] = t.distance_km;
    j["duration_s"] = t.duration_s;
    j["energy_not_supplied_pct"] = t.energy_not_supplied_pct;
    j["final_soc"] = number_or_null(t.final_soc);
    j["final_engine_temperature_k"] = t.final_engine_temperature_k;
    j["final_gearbox_temperature_k"] = number_or_null(t.final_gearbox_temperature_k);
}

nlohmann::json run_header(const std::string& vehicle, hev::Architecture a, const std::string& cycle, bool hot_start) {
    return {{"vehicle", vehicle}, {"architecture", hev::to_string(a)}, {"cycle", cycle}, {"hot_start", hot_start}};
}
}  // namespace

nlohmann::json to_json(const hev::Run& run, const std::string& cycle, bool hot_start) {
    nlohmann::json j = run_header(run.vehicle, run.architecture, cycle, hot_start);
    add_totals(j, run.result.totals);
    j["energy_audit"] = audit_json(run.result.audit);
    return j;
}

nlohmann::json to_json(const ForwardReport& r) {
    const auto& f = r.run.forward;
    nlohmann::json j = run_header(r.vehicle, r.architecture, r.cycle, r.hot_start);
    j["mode"] = "forward";
    j["controls"] = r.controls.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.controls);
    add_totals(j, f.totals);
    j["tracking"] = {{"max_speed_error_kmh", hev::units::m_s_to_kmh(f.max_speed_error_m_s)},
                     {"rms_speed_error_kmh", hev::units::m_s_to_kmh(f.rms_speed_error_m_s)},
                     {"cvode_steps", f.internal_steps},
                     {"rhs_evaluations", f.rhs_evaluations}};
    j["energy"] = {{"unit", "J"},
                   {"fuel_chemical", f.fuel_chemical_j},
                   {"engine_work", f.engine_work_j},
                   {"friction_brakes", f.brake_energy_j},
                   {"gearbox_losses", f.gearbox_loss_j}};
    if (r.architecture != hev::Architecture::conventional) {
        const auto& d = r.run.detail;
        j["energy"]["battery_chemical"] = d.battery_chemical_j;
        j["energy"]["battery_losses"] = d.battery_loss_j;
    }
    nlohmann::json kernel;
    add_totals(kernel, r.run.kernel.totals);
    kernel["energy_audit"] = audit_json(r.run.kernel.audit);
    j["kernel"] = kernel;
    const double kernel_fuel = r.run.kernel.totals.fuel_kg;
    j["fuel_vs_kernel_pct"] = kernel_fuel > 0 ? nlohmann::json(100.0 * (f.totals.fuel_kg / kernel_fuel - 1.0))
                                              : nlohmann::json(nullptr);
    return j;
}

nlohmann::json to_json(const hev::BenchmarkResult& r, double soc_start) {
    const auto& ev = r.evaluation;
    nlohmann::json j;
    j["status"] = hev::optim::to_string(r.ga.status);
    if (!r.stopped_in.empty()) j["stopped_in"] = r.stopped_in;
    j["generations"] = r.ga.generations;
    j["evaluations"] = r.ga.evaluations;
    j["objective"] = r.ga.best_fitness;
    j["fuel_g"] = ev.fuel_kg * 1e3;
    j["nox_mg"] = ev.nox_kg * 1e6;
    j["final_soc"] = ev.final_soc;
    j["soc_start"] = soc_start;
    j["energy_not_supplied_pct"] = 100.0 * ev.not_supplied_share;
    j["co2_wtw_g_per_km"] = r.result.totals.co2_wtw_g_per_km;
    j["wall_s"] = r.ga.wall_seconds;
    j["evals_per_s"] = r.ga.evaluations / std::max(r.ga.wall_seconds, 1e-9);
    j["operator_share"] = r.ga.operator_share();
    return j;
}

namespace {
/// What both DP results report: the DP value beside the kernel's J of its path, and the path's totals.
template <class Dp>
nlohmann::json dp_json(const Dp& r, const hev::Evaluation& ev, const hev::Result& result, double soc_start) {
    nlohmann::json j;
    j["value"] = r.value;
    j["objective"] = ev.objective;
    j["interpolation_error_pct"] = 100.0 * (r.value / ev.objective - 1.0);
    j["fuel_g"] = ev.fuel_kg * 1e3;
    j["nox_mg"] = ev.nox_kg * 1e6;
    j["final_soc"] = ev.final_soc;
    j["soc_start"] = soc_start;
    j["co2_wtw_g_per_km"] = result.totals.co2_wtw_g_per_km;
    j["wall_s"] = r.wall_seconds;
    return j;
}
}  // namespace

nlohmann::json to_json(const hev::optim::DpResult& r, const hev::Evaluation& ev, const hev::Result& result,
                       double soc_start, const hev::optim::DpSettings& grid) {
    auto j = dp_json(r, ev, result, soc_start);
    j["grid"] = {grid.soc_points, grid.control_points};
    return j;
}

nlohmann::json to_json(const hev::optim::DpColdResult& r, const hev::Evaluation& ev, const hev::Result& result,
                       double soc_start, const hev::optim::DpColdSettings& grid) {
    auto j = dp_json(r, ev, result, soc_start);
    j["model"] = "cold";
    j["grid"] = {grid.soc_points, grid.temperature_points, grid.control_points};
    j["final_engine_temperature_k"] = result.totals.final_engine_temperature_k;
    return j;
}

nlohmann::json to_json(const hev::CalibrationResult& r, const CalibrationRequest& request) {
    const auto& ev = r.evaluation;
    nlohmann::json j;
    j["status"] = hev::optim::to_string(r.status);
    j["strategy"] = request.strategy;
    j["vehicle"] = request.vehicle;
    j["cycle"] = request.cycle;
    j["target"] = request.target;
    j["parameters"] = nlohmann::json::object();
    for (const auto& n : r.params.names()) j["parameters"][n] = r.params.get(n);
    j["objective"] = ev.objective;
    j["fuel_g"] = ev.fuel_kg * 1e3;
    j["nox_mg"] = ev.nox_kg * 1e6;
    j["soc_start"] = request.soc_start;
    j["final_soc"] = ev.final_soc;
    j["soc_converged"] = r.soc_converged;
    j["runs"] = r.evaluations;
    j["ga_seconds"] = r.search_seconds;
    j["out"] = request.out;
    return j;
}

namespace {
nlohmann::json map_json(const hev::fit::FittedMap& m, const std::vector<double>& candidates) {
    return {{"smoothing", m.smoothing},
            {"cv_rms", m.cv_rms},
            {"fit_rms", m.fit_rms},
            {"cv_rms_by_smoothing", {{"smoothing", candidates}, {"cv_rms", m.cv_rms_by_smoothing}}}};
}
}  // namespace

nlohmann::json to_json(const hev::fit::EngineFit& f, const std::string& out) {
    nlohmann::json j = {{"out", out},
                        {"points", f.points},
                        {"speed_nodes", f.speed_rpm.size()},
                        {"torque_nodes", f.torque_nm.size()},
                        {"speed_rpm", {f.speed_rpm.front(), f.speed_rpm.back()}},
                        {"torque_nm", {f.torque_nm.front(), f.torque_nm.back()}},
                        {"fuel_g_per_s", map_json(f.fuel_g_per_s, f.smoothing_candidates)}};
    if (f.nox_mg_per_s) j["nox_mg_per_s"] = map_json(*f.nox_mg_per_s, f.smoothing_candidates);
    return j;
}

nlohmann::json to_json(const hev::fit::GearboxThermalFit& f, const std::string& out) {
    return {{"out", out.empty() ? nlohmann::json(nullptr) : nlohmann::json(out)},
            {"thermal_capacity_j_per_k", f.capacity_j_per_k},
            {"capacity_fitted", f.capacity_fitted},
            {"engine_conductance_w_per_k", f.engine_conductance},
            {"body_and_still_air_conductance_w_per_k", f.still_air_and_body_conductance},
            {"air_conductance_per_speed_w_s_per_m_k", f.conductance_per_speed},
            {"start_temperature_k", f.start_temperature_k},
            {"rms_k", f.rms_k},
            {"max_abs_k", f.max_abs_k}};
}

}  // namespace hevsim
