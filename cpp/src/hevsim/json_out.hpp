#pragma once
// The JSON of every `hevsim ... --json`: one function per result type, so that a key is named
// in one place and every command spells it the same way.
#include <nlohmann/json.hpp>
#include <string>

#include "hev/forward/hybrid.hpp"
#include "hev/io/fit.hpp"
#include "hev/optim/dp.hpp"
#include "hev/simulation.hpp"
#include "hev/workflows.hpp"

namespace hevsim {

/// `hevsim run`: totals, final state and the energy audit of one run.
nlohmann::json to_json(const hev::Run& run, const std::string& cycle, bool hot_start);

/// `hevsim run --forward`: the forward run beside the kernel's, and what ran.
struct ForwardReport {
    std::string vehicle;
    hev::Architecture architecture = hev::Architecture::conventional;
    std::string cycle;
    bool hot_start = false;
    std::string controls;  ///< "rule", the strategy or its parameter file; empty for a conventional car
    hev::ForwardComparison run;
};
/// The keys of `hevsim run` (the forward run's totals) without its energy audit, then the
/// driver's tracking, the forward energies and the kernel's run ("kernel", with its audit).
nlohmann::json to_json(const ForwardReport& r);

/// `hevsim optimize bo`: the GA's outcome and the best controls' run.
nlohmann::json to_json(const hev::BenchmarkResult& r, double soc_start);

/// `hevsim optimize dp`: the DP value, the kernel's re-simulation of its path, and the grid.
nlohmann::json to_json(const hev::optim::DpResult& r, const hev::Evaluation& ev, const hev::Result& result,
                       double soc_start, const hev::optim::DpSettings& grid);
nlohmann::json to_json(const hev::optim::DpColdResult& r, const hev::Evaluation& ev, const hev::Result& result,
                       double soc_start, const hev::optim::DpColdSettings& grid);

/// What `hevsim calibrate` was asked: names the JSON repeats beside the result.
struct CalibrationRequest {
    std::string strategy, vehicle, cycle, target, out;
    double soc_start = 0;
};
/// `hevsim calibrate`: the calibrated parameters and their run.
nlohmann::json to_json(const hev::CalibrationResult& r, const CalibrationRequest& request);

/// `hevsim fit engine`: the grid, each map's chosen smoothing and its cross-validated error.
nlohmann::json to_json(const hev::fit::EngineFit& f, const std::string& out);
/// `hevsim fit gearbox-thermal`: the fitted coefficients and the re-run's residual.
nlohmann::json to_json(const hev::fit::GearboxThermalFit& f, const std::string& out);

}  // namespace hevsim
