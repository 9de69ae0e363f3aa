#pragma once
// Fitting measured data to the component models (docs/models.md, "Fitting measured data").
//
// Engine maps: scattered bench points (speed, torque, fuel[, NOx]) -> values at the nodes of a
// speed x torque grid. Basis: the bilinear hat functions of that grid, the very interpolation the
// engine tables use, so the fitted nodes are the map with no resampling step. Regularised least
// squares: mean squared relative misfit + lambda * the discrete thin-plate energy (second differences along
// both axes and the mixed difference, on the grid scaled to the unit square), whose null space is
// the affine maps, so cells without points are filled by the smoothest continuation. lambda is
// chosen from a log grid by k-fold cross-validation. Sparse normal equations (Eigen, LDLT).
//
// Gearbox thermal model C·dθ/dt = k1·(θ_ICE − θ) + P_loss − (k3 + k4 + k4'·v)·(θ − θ_air): the
// equation integrated from the start of the trace is linear in (C, C·θ_0, k1, k3 + k4, k4'), solved
// by column-pivoting QR. k3 and k4 multiply the same difference θ − θ_air, so only their sum is
// determined by any trace.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace hev::fit {

/// Bench points: CSV `speed_rpm,torque_nm,fuel_g_per_s[,nox_mg_per_s]` (docs/file-formats.md).
struct BenchPoints {
    std::string file;
    std::vector<double> speed_rpm, torque_nm, fuel_g_per_s, nox_mg_per_s;  ///< nox empty when absent
    bool has_nox() const { return !nox_mg_per_s.empty(); }
};
BenchPoints load_bench_points(const std::filesystem::path& path);

/// Full-load and motoring curve: CSV `speed_rpm,full_load_torque_nm,motoring_torque_nm`.
struct TorqueCurves {
    std::string file;
    std::vector<double> speed_rpm, full_load_nm, motoring_nm;
    double full_load_at(double rpm) const;
    double motoring_at(double rpm) const;
};
TorqueCurves load_torque_curves(const std::filesystem::path& path);

struct SurfaceSettings {
    int speed_nodes = 41, torque_nodes = 41;
    int folds = 5;                      ///< k of the k-fold cross-validation
    std::vector<double> smoothing = {}; ///< candidate lambdas; empty: 1e-12 ... 1e2 by decades
    std::uint64_t seed = 1;             ///< the random split into folds
};

/// One fitted map on the grid (speed-major, as the engine file stores it).
struct FittedMap {
    std::vector<double> values;  ///< speed_nodes x torque_nodes
    double smoothing = 0;        ///< the lambda cross-validation chose
    double cv_rms = 0;           ///< k-fold cross-validated RMS relative error (f − z)/z
    double fit_rms = 0;          ///< RMS relative residual of the final fit over all points
    std::vector<double> cv_rms_by_smoothing;  ///< per candidate lambda
};

/// Bounds on the points an engine fit accepts: ≥ 20 points, every one inside the curve's speed
/// range, at or above the motoring torque and at most `full_load_tolerance` above full load.
constexpr int min_bench_points = 20;
constexpr double full_load_tolerance = 0.02;

struct EngineFit {
    std::vector<double> speed_rpm, torque_nm;  ///< the grid
    std::vector<double> full_load_nm, motoring_nm;  ///< the curves on the grid's speeds
    FittedMap fuel_g_per_s;
    std::optional<FittedMap> nox_mg_per_s;
    int points = 0;
    std::vector<double> smoothing_candidates;
};

/// Checks the points against the curves (InputError `FILE: line N, COLUMN: RULE`) and fits.
EngineFit fit_engine(const BenchPoints& points, const TorqueCurves& curves, const SurfaceSettings& settings = {});

/// Writes an `hevcpp-engine` file: the fitted grid, maps and curves; every other key (fuel,
/// displacement, idle speed, inertia, warm-up) from `template_file`, its cold-friction curve
/// interpolated onto the new speeds. A template's combustion-noise map and notes are dropped
/// (they belong to its own grid and engine).
void write_engine(const EngineFit& fit, const std::filesystem::path& template_file, const std::filesystem::path& out,
                  const std::string& name, const std::string& points_file);

/// Gearbox thermal trace: CSV `time_s,speed_kmh,gearbox_loss_w,engine_temperature_k,
/// gearbox_temperature_k,ambient_temperature_k`; a row's inputs hold until the next row.
struct ThermalTrace {
    std::string file;
    std::vector<double> time_s, speed_kmh, gearbox_loss_w, engine_k, gearbox_k, ambient_k;
};
ThermalTrace load_thermal_trace(const std::filesystem::path& path);

struct GearboxThermalFit {
    double capacity_j_per_k = 0;            ///< C_gb (fitted, or held when given)
    bool capacity_fitted = true;
    double engine_conductance = 0;          ///< k1 [W/K]
    double still_air_and_body_conductance = 0;  ///< k3 + k4 at standstill [W/K]
    double conductance_per_speed = 0;       ///< k4' [W·s/(m·K)]
    double start_temperature_k = 0;         ///< θ_0 the fit implies
    double rms_k = 0, max_abs_k = 0;        ///< model re-run with the fitted values vs the trace
};

/// Fits the thermal model to a trace; `capacity` holds C_gb (then four unknowns remain).
GearboxThermalFit fit_gearbox_thermal(const ThermalTrace& trace, std::optional<double> capacity = std::nullopt);

/// The gearbox temperature the model gives over the trace's inputs from `theta0` (exact steps).
std::vector<double> gearbox_temperature(const ThermalTrace& trace, const GearboxThermalFit& fit, double theta0);

/// Copies `gearbox_file` to `out` with the fitted thermal values; k3 + k4 is split in the file's
/// own k3 : k4 ratio. Throws InputError when a fitted value is outside what the loader accepts.
void write_gearbox(const GearboxThermalFit& fit, const std::filesystem::path& gearbox_file,
                   const std::filesystem::path& out, const std::string& trace_file);

}  // namespace hev::fit
