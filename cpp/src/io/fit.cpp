#include "hev/io/fit.hpp"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>

#include "../csv_reader.hpp"
#include "../json_reader.hpp"
#include "hev/errors.hpp"
#include "hev/units.hpp"

namespace hev::fit {

namespace {

// ---- numeric CSV -----------------------------------------------------------------------------

using io::csv::split;
using io::csv::trim;

/// A CSV of numbers with named columns; `,` or (spreadsheets) `;` with decimal commas.
struct NumericCsv {
    std::string file;
    std::map<std::string, std::vector<double>> columns;
    std::vector<int> line_of_row;  ///< the file's line number of each data row (for messages)

    const std::vector<double>& at(const std::string& c) const { return columns.at(c); }
    bool has(const std::string& c) const { return columns.count(c) > 0; }
    std::string where(std::size_t row, const std::string& column) const {
        return "line " + std::to_string(line_of_row[row]) + ", " + column;
    }
    [[noreturn]] void fail(std::size_t row, const std::string& column, const std::string& rule) const {
        throw InputError(file, where(row, column), rule);
    }
};

NumericCsv read_csv(const std::filesystem::path& path, const std::vector<std::string>& required,
                    const std::vector<std::string>& optional) {
    NumericCsv csv;
    csv.file = path.string();
    const auto lines = io::csv::lines_of(io::read_text_file(path));  // the reader drops a byte-order mark
    std::size_t first = 0;
    while (first < lines.size() && trim(lines[first]).empty()) ++first;
    if (first == lines.size()) throw InputError(csv.file, "line 1", "the file is empty (expected a header)");
    const std::string header_at = "line " + std::to_string(first + 1);
    const auto dialect = io::csv::dialect_of(lines[first], csv.file, header_at);
    const char sep = dialect.separator;
    const auto header = split(lines[first], sep);
    std::vector<std::string> expected = required;
    expected.insert(expected.end(), optional.begin(), optional.end());
    std::string list;
    for (const auto& e : expected) list += (list.empty() ? "" : ", ") + e;
    for (const auto& h : header) {
        if (std::find(expected.begin(), expected.end(), h) == expected.end())
            throw InputError(csv.file, header_at + ", column \"" + h + "\"", "unknown column (expected " + list + ")");
        if (csv.columns.count(h)) throw InputError(csv.file, header_at + ", column \"" + h + "\"", "appears twice");
        csv.columns[h];
    }
    for (const auto& r : required)
        if (!csv.columns.count(r)) throw InputError(csv.file, header_at, "missing column " + r + " (needs " + list + ")");
    for (std::size_t n = first + 1; n < lines.size(); ++n) {
        if (trim(lines[n]).empty()) continue;
        const int line_no = static_cast<int>(n) + 1;
        const auto cells = split(lines[n], sep);
        if (cells.size() != header.size())
            throw InputError(csv.file, "line " + std::to_string(line_no),
                             "has " + std::to_string(cells.size()) + " fields, the header has " +
                                 std::to_string(header.size()));
        for (std::size_t c = 0; c < cells.size(); ++c) {
            const double v = io::csv::parse_number(cells[c], dialect, csv.file, [&] {
                return "line " + std::to_string(line_no) + ", " + header[c];
            });
            csv.columns[header[c]].push_back(v);
        }
        csv.line_of_row.push_back(line_no);
    }
    return csv;
}

double interpolate(const std::vector<double>& x, const std::vector<double>& y, double at) {
    if (at <= x.front()) return y.front();
    if (at >= x.back()) return y.back();
    const auto i = static_cast<std::size_t>(std::upper_bound(x.begin(), x.end(), at) - x.begin()) - 1;
    const double f = (at - x[i]) / (x[i + 1] - x[i]);
    return y[i] + f * (y[i + 1] - y[i]);
}

std::vector<double> linspace(double a, double b, int n) {
    std::vector<double> v(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) v[static_cast<std::size_t>(i)] = a + (b - a) * i / (n - 1);
    return v;
}

// ---- regularised least squares on a grid -----------------------------------------------------

using SpMat = Eigen::SparseMatrix<double>;
using Triplet = Eigen::Triplet<double>;

/// Row i of the design matrix: the four bilinear weights of point (x, y) on the grid.
SpMat design_matrix(const std::vector<double>& x, const std::vector<double>& y, const std::vector<double>& xs,
                    const std::vector<double>& ys) {
    const int nx = static_cast<int>(xs.size()), ny = static_cast<int>(ys.size());
    std::vector<Triplet> t;
    t.reserve(x.size() * 4);
    const auto cell = [](const std::vector<double>& axis, double v) {
        const double h = (axis.back() - axis.front()) / static_cast<double>(axis.size() - 1);
        const int i = std::clamp(static_cast<int>(std::floor((v - axis.front()) / h)), 0, static_cast<int>(axis.size()) - 2);
        return std::pair{i, std::clamp((v - axis[static_cast<std::size_t>(i)]) / h, 0.0, 1.0)};
    };
    for (std::size_t p = 0; p < x.size(); ++p) {
        const auto [i, fx] = cell(xs, x[p]);
        const auto [j, fy] = cell(ys, y[p]);
        const int r = static_cast<int>(p);
        t.emplace_back(r, i * ny + j, (1 - fx) * (1 - fy));
        t.emplace_back(r, (i + 1) * ny + j, fx * (1 - fy));
        t.emplace_back(r, i * ny + j + 1, (1 - fx) * fy);
        t.emplace_back(r, (i + 1) * ny + j + 1, fx * fy);
    }
    SpMat a(static_cast<int>(x.size()), nx * ny);
    a.setFromTriplets(t.begin(), t.end());
    return a;
}

/// Discrete thin-plate energy ∫∫ f_uu² + 2·f_uv² + f_vv² over the grid scaled to the unit square.
SpMat thin_plate_penalty(int nx, int ny) {
    const double hx = 1.0 / (nx - 1), hy = 1.0 / (ny - 1);
    const auto id = [ny](int i, int j) { return i * ny + j; };
    std::vector<Triplet> t;
    int row = 0;
    const double area = hx * hy;
    const double wxx = std::sqrt(area) / (hx * hx), wyy = std::sqrt(area) / (hy * hy);
    const double wxy = std::sqrt(2 * area) / (hx * hy);
    for (int i = 1; i + 1 < nx; ++i)
        for (int j = 0; j < ny; ++j, ++row) {
            t.emplace_back(row, id(i - 1, j), wxx);
            t.emplace_back(row, id(i, j), -2 * wxx);
            t.emplace_back(row, id(i + 1, j), wxx);
        }
    for (int i = 0; i < nx; ++i)
        for (int j = 1; j + 1 < ny; ++j, ++row) {
            t.emplace_back(row, id(i, j - 1), wyy);
            t.emplace_back(row, id(i, j), -2 * wyy);
            t.emplace_back(row, id(i, j + 1), wyy);
        }
    for (int i = 0; i + 1 < nx; ++i)
        for (int j = 0; j + 1 < ny; ++j, ++row) {
            t.emplace_back(row, id(i, j), wxy);
            t.emplace_back(row, id(i + 1, j), -wxy);
            t.emplace_back(row, id(i, j + 1), -wxy);
            t.emplace_back(row, id(i + 1, j + 1), wxy);
        }
    SpMat d(row, nx * ny);
    d.setFromTriplets(t.begin(), t.end());
    return SpMat(d.transpose() * d);
}

/// Solves (AᵀA/n + λ·P)·c = Aᵀz/n for every right-hand side column.
Eigen::MatrixXd solve(const SpMat& ata, const Eigen::MatrixXd& atz, double n, const SpMat& penalty, double lambda) {
    SpMat normal = ata / n + lambda * penalty;
    Eigen::SimplicialLDLT<SpMat> ldlt(normal);
    if (ldlt.info() != Eigen::Success) throw std::runtime_error("fit: the normal equations are singular");
    return ldlt.solve(atz / n);
}

/// Weight floor of the relative misfit: values below this share of the largest count as it, so
/// that a zero reading does not get an infinite weight.
constexpr double relative_weight_floor = 0.005;

/// Fits every column of z over the grid, each with the lambda its cross-validation prefers.
/// The misfit is relative, (f − z)/z: bench instruments state their error as a share of the
/// reading, and an absolute misfit would let the ~5 g/s points at full load drown the ~0.1 g/s
/// idle points that dominate urban cycles.
std::vector<FittedMap> fit_surfaces(const std::vector<double>& x, const std::vector<double>& y,
                                    const Eigen::MatrixXd& z, const std::vector<double>& xs,
                                    const std::vector<double>& ys, const SurfaceSettings& s,
                                    const std::vector<double>& lambdas) {
    const auto n = static_cast<int>(x.size());
    const SpMat a_plain = design_matrix(x, y, xs, ys);
    const SpMat penalty = thin_plate_penalty(static_cast<int>(xs.size()), static_cast<int>(ys.size()));
    // Folds: a seeded shuffle, so that a run is reproducible.
    std::vector<int> order(static_cast<std::size_t>(n));
    std::iota(order.begin(), order.end(), 0);
    std::mt19937_64 rng(s.seed);
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<std::vector<int>> members(static_cast<std::size_t>(s.folds));
    for (int k = 0; k < n; ++k) members[static_cast<std::size_t>(k % s.folds)].push_back(order[static_cast<std::size_t>(k)]);

    std::vector<FittedMap> out;
    for (Eigen::Index col = 0; col < z.cols(); ++col) {
        const double floor = relative_weight_floor * std::max(z.col(col).cwiseAbs().maxCoeff(), 1e-300);
        const Eigen::VectorXd w = z.col(col).cwiseAbs().cwiseMax(floor).cwiseInverse();
        const SpMat a = w.asDiagonal() * a_plain;
        const Eigen::VectorXd zw = w.cwiseProduct(z.col(col));  // the relative residual is a·c − zw
        const SpMat ata_all = SpMat(a.transpose() * a);
        const Eigen::VectorXd atz_all = a.transpose() * zw;
        // Each fold's AᵀA and Aᵀz; a training set's are the total less its fold's.
        std::vector<SpMat> ata_fold;
        std::vector<Eigen::VectorXd> atz_fold;
        for (const auto& m : members) {
            std::vector<Triplet> sel;
            for (std::size_t r = 0; r < m.size(); ++r) sel.emplace_back(static_cast<int>(r), m[r], 1.0);
            SpMat pick(static_cast<int>(m.size()), n);
            pick.setFromTriplets(sel.begin(), sel.end());
            const SpMat af = pick * a;
            ata_fold.push_back(SpMat(af.transpose() * af));
            atz_fold.push_back(af.transpose() * (pick * zw));
        }
        FittedMap map;
        double best = std::numeric_limits<double>::infinity();
        for (double lambda : lambdas) {
            double sq = 0;
            for (std::size_t f = 0; f < members.size(); ++f) {
                const double n_train = n - static_cast<double>(members[f].size());
                const Eigen::VectorXd c =
                    solve(SpMat(ata_all - ata_fold[f]), atz_all - atz_fold[f], n_train, penalty, lambda);
                for (int k : members[f]) sq += std::pow(a.row(k).dot(c) - zw(k), 2);
            }
            const double rms = std::sqrt(sq / n);
            map.cv_rms_by_smoothing.push_back(rms);
            if (rms < best) best = rms, map.smoothing = lambda;
        }
        map.cv_rms = best;
        const Eigen::VectorXd coef = solve(ata_all, atz_all, n, penalty, map.smoothing);
        map.fit_rms = std::sqrt((a * coef - zw).squaredNorm() / n);
        map.values.assign(coef.data(), coef.data() + coef.size());
        out.push_back(std::move(map));
    }
    return out;
}

}  // namespace

// ---- engine ------------------------------------------------------------------------------------

BenchPoints load_bench_points(const std::filesystem::path& path) {
    const auto csv = read_csv(path, {"speed_rpm", "torque_nm", "fuel_g_per_s"}, {"nox_mg_per_s"});
    BenchPoints p;
    p.file = csv.file;
    p.speed_rpm = csv.at("speed_rpm");
    p.torque_nm = csv.at("torque_nm");
    p.fuel_g_per_s = csv.at("fuel_g_per_s");
    if (csv.has("nox_mg_per_s")) p.nox_mg_per_s = csv.at("nox_mg_per_s");
    if (static_cast<int>(p.speed_rpm.size()) < min_bench_points)
        throw InputError(p.file, "rows", "needs at least " + std::to_string(min_bench_points) + " points (got " +
                                             std::to_string(p.speed_rpm.size()) + ")");
    for (std::size_t i = 0; i < p.speed_rpm.size(); ++i) {
        if (p.speed_rpm[i] <= 0 || p.speed_rpm[i] > 30000) csv.fail(i, "speed_rpm", "must be in (0, 30000] rpm");
        if (p.fuel_g_per_s[i] < 0 || p.fuel_g_per_s[i] > 100) csv.fail(i, "fuel_g_per_s", "must be in [0, 100] g/s");
        if (p.has_nox() && (p.nox_mg_per_s[i] < 0 || p.nox_mg_per_s[i] > 10000))
            csv.fail(i, "nox_mg_per_s", "must be in [0, 10000] mg/s");
    }
    return p;
}

TorqueCurves load_torque_curves(const std::filesystem::path& path) {
    const auto csv = read_csv(path, {"speed_rpm", "full_load_torque_nm", "motoring_torque_nm"}, {});
    TorqueCurves c;
    c.file = csv.file;
    c.speed_rpm = csv.at("speed_rpm");
    c.full_load_nm = csv.at("full_load_torque_nm");
    c.motoring_nm = csv.at("motoring_torque_nm");
    if (c.speed_rpm.size() < 2) throw InputError(c.file, "rows", "needs at least 2 speeds");
    for (std::size_t i = 0; i < c.speed_rpm.size(); ++i) {
        if (c.speed_rpm[i] < 0 || c.speed_rpm[i] > 30000) csv.fail(i, "speed_rpm", "must be in [0, 30000] rpm");
        if (i > 0 && !(c.speed_rpm[i] > c.speed_rpm[i - 1])) csv.fail(i, "speed_rpm", "must increase strictly");
        if (c.full_load_nm[i] <= 0 || c.full_load_nm[i] > 10000)
            csv.fail(i, "full_load_torque_nm", "must be in (0, 10000] N·m");
        if (c.motoring_nm[i] >= 0 || c.motoring_nm[i] < -10000)
            csv.fail(i, "motoring_torque_nm", "must be in [-10000, 0) N·m");
    }
    return c;
}

double TorqueCurves::full_load_at(double rpm) const { return interpolate(speed_rpm, full_load_nm, rpm); }
double TorqueCurves::motoring_at(double rpm) const { return interpolate(speed_rpm, motoring_nm, rpm); }

EngineFit fit_engine(const BenchPoints& p, const TorqueCurves& curves, const SurfaceSettings& s) {
    if (s.speed_nodes < 3 || s.torque_nodes < 3) throw InputError("fit", "grid", "needs at least 3 x 3 nodes");
    if (s.folds < 2) throw InputError("fit", "folds", "needs at least 2 folds");
    const auto n = p.speed_rpm.size();
    if (static_cast<int>(n) < std::max(min_bench_points, s.folds))
        throw InputError(p.file, "rows", "needs at least " + std::to_string(min_bench_points) + " points");
    const double lo = curves.speed_rpm.front(), hi = curves.speed_rpm.back();
    const auto line = [&](std::size_t i) { return "point " + std::to_string(i + 1); };
    double t_top = *std::max_element(curves.full_load_nm.begin(), curves.full_load_nm.end());
    for (std::size_t i = 0; i < n; ++i) {
        const double w = p.speed_rpm[i], t = p.torque_nm[i];
        if (w < lo || w > hi)
            throw InputError(p.file, line(i) + ", speed_rpm",
                             "must lie in the full-load curve's speed range [" + io::show(lo) + ", " + io::show(hi) +
                                 "] rpm of " + curves.file + " (got " + io::show(w) + ")");
        const double tmax = curves.full_load_at(w), tmot = curves.motoring_at(w);
        if (t > tmax * (1 + full_load_tolerance))
            throw InputError(p.file, line(i) + ", torque_nm",
                             "lies above the full-load torque " + io::show(tmax) + " N·m at " + io::show(w) +
                                 " rpm by more than 2 % (got " + io::show(t) + ")");
        if (t < tmot)
            throw InputError(p.file, line(i) + ", torque_nm",
                             "lies below the motoring torque " + io::show(tmot) + " N·m at " + io::show(w) +
                                 " rpm (got " + io::show(t) + ")");
        t_top = std::max(t_top, t);
    }
    EngineFit fit;
    fit.points = static_cast<int>(n);
    fit.speed_rpm = linspace(lo, hi, s.speed_nodes);
    const double t_bottom = *std::min_element(curves.motoring_nm.begin(), curves.motoring_nm.end());
    fit.torque_nm = linspace(t_bottom, t_top, s.torque_nodes);
    for (double w : fit.speed_rpm) {
        fit.full_load_nm.push_back(curves.full_load_at(w));
        fit.motoring_nm.push_back(curves.motoring_at(w));
    }
    fit.smoothing_candidates = s.smoothing;
    if (fit.smoothing_candidates.empty())
        for (int e = -12; e <= 2; ++e) fit.smoothing_candidates.push_back(std::pow(10.0, e));

    Eigen::MatrixXd z(static_cast<Eigen::Index>(n), p.has_nox() ? 2 : 1);
    for (std::size_t i = 0; i < n; ++i) {
        z(static_cast<Eigen::Index>(i), 0) = p.fuel_g_per_s[i];
        if (p.has_nox()) z(static_cast<Eigen::Index>(i), 1) = p.nox_mg_per_s[i];
    }
    auto maps = fit_surfaces(p.speed_rpm, p.torque_nm, z, fit.speed_rpm, fit.torque_nm, s, fit.smoothing_candidates);
    fit.fuel_g_per_s = std::move(maps[0]);
    if (p.has_nox()) fit.nox_mg_per_s = std::move(maps[1]);
    return fit;
}

void write_engine(const EngineFit& fit, const std::filesystem::path& template_file, const std::filesystem::path& out,
                  const std::string& name, const std::string& points_file) {
    const std::string tfile = template_file.string();
    nlohmann::json t;
    try {
        t = nlohmann::json::parse(io::read_text_file(template_file));
    } catch (const nlohmann::json::exception& e) {
        throw InputError(tfile, "(file)", std::string("is not valid JSON: ") + e.what());
    }
    if (!t.is_object() || t.value("format", "") != "hevcpp-engine")
        throw InputError(tfile, "format", "must be \"hevcpp-engine\" (the template is an engine file)");
    const auto number_list = [&](const char* key) {
        if (!t.contains("warmup") || !t["warmup"].is_object() || !t["warmup"].contains(key))
            throw InputError(tfile, std::string("warmup.") + key, "is missing");
        return t["warmup"][key].get<std::vector<double>>();
    };
    if (!t.contains("speed_rpm")) throw InputError(tfile, "speed_rpm", "is missing");
    const auto t_speed = t["speed_rpm"].get<std::vector<double>>();
    const auto t_friction = number_list("cold_friction_torque_nm");
    if (t_speed.size() != t_friction.size() || t_speed.size() < 2)
        throw InputError(tfile, "warmup.cold_friction_torque_nm", "must have one value per speed_rpm");

    const auto round = [](double v, double step) { return std::round(v / step) * step; };
    const auto grid = [&](const FittedMap& m, double hi, double step) {
        nlohmann::json rows = nlohmann::json::array();
        const std::size_t nt = fit.torque_nm.size();
        for (std::size_t i = 0; i < fit.speed_rpm.size(); ++i) {
            nlohmann::json row = nlohmann::json::array();
            for (std::size_t j = 0; j < nt; ++j) row.push_back(round(std::clamp(m.values[i * nt + j], 0.0, hi), step));
            rows.push_back(row);
        }
        return rows;
    };
    nlohmann::json e;
    e["format"] = "hevcpp-engine";
    e["format_version"] = 1;
    e["name"] = name.empty() ? t.value("name", "fitted engine") : name;
    e["description"] = "engine map fitted to bench points";
    std::string prov = "fitted by `hevsim fit engine` from " + std::filesystem::path(points_file).filename().string() +
                       " (" + std::to_string(fit.points) + " points; bilinear basis on the grid, thin-plate penalty, " +
                       "relative misfit, fuel lambda " + io::show(fit.fuel_g_per_s.smoothing) + ", " +
                       "cross-validated RMS relative error " + io::show(100 * fit.fuel_g_per_s.cv_rms) + " %)";
    prov += "; fuel, displacement, idle, inertia and warm-up from " + template_file.filename().string();
    e["provenance"] = prov;
    for (const char* key : {"fuel_type", "fuel_lhv_mj_per_kg", "fuel_density_kg_per_l", "displacement_l",
                            "idle_speed_rpm", "inertia_kg_m2"}) {
        if (!t.contains(key)) throw InputError(tfile, key, "is missing");
        e[key] = t[key];
    }
    e["speed_rpm"] = fit.speed_rpm;
    e["torque_nm"] = fit.torque_nm;
    e["fuel_g_per_s"] = grid(fit.fuel_g_per_s, 100, 1e-6);
    if (fit.nox_mg_per_s) e["nox_mg_per_s"] = grid(*fit.nox_mg_per_s, 10000, 1e-4);
    e["full_load_torque_nm"] = fit.full_load_nm;
    e["motoring_torque_nm"] = fit.motoring_nm;
    nlohmann::json warmup = t["warmup"];
    std::vector<double> friction;
    for (double w : fit.speed_rpm) friction.push_back(round(interpolate(t_speed, t_friction, w), 1e-4));
    warmup["cold_friction_torque_nm"] = friction;
    e["warmup"] = warmup;
    std::ofstream f(out);
    if (!f) throw InputError(out.string(), "(file)", "cannot be written");
    f << e.dump(1) << '\n';
}

// ---- gearbox thermal -------------------------------------------------------------------------

ThermalTrace load_thermal_trace(const std::filesystem::path& path) {
    const auto csv = read_csv(path,
                              {"time_s", "speed_kmh", "gearbox_loss_w", "engine_temperature_k", "gearbox_temperature_k",
                               "ambient_temperature_k"},
                              {});
    ThermalTrace tr;
    tr.file = csv.file;
    tr.time_s = csv.at("time_s");
    tr.speed_kmh = csv.at("speed_kmh");
    tr.gearbox_loss_w = csv.at("gearbox_loss_w");
    tr.engine_k = csv.at("engine_temperature_k");
    tr.gearbox_k = csv.at("gearbox_temperature_k");
    tr.ambient_k = csv.at("ambient_temperature_k");
    if (tr.time_s.size() < 20) throw InputError(tr.file, "rows", "needs at least 20 samples");
    for (std::size_t i = 0; i < tr.time_s.size(); ++i) {
        if (i > 0 && !(tr.time_s[i] > tr.time_s[i - 1])) csv.fail(i, "time_s", "must increase strictly");
        if (tr.speed_kmh[i] < 0 || tr.speed_kmh[i] > 500) csv.fail(i, "speed_kmh", "must be in [0, 500] km/h");
        if (tr.gearbox_loss_w[i] < 0 || tr.gearbox_loss_w[i] > 1e6) csv.fail(i, "gearbox_loss_w", "must be in [0, 1e6] W");
        for (const auto& [col, v] : {std::pair{"engine_temperature_k", &tr.engine_k},
                                     std::pair{"gearbox_temperature_k", &tr.gearbox_k},
                                     std::pair{"ambient_temperature_k", &tr.ambient_k}})
            if ((*v)[i] < 200 || (*v)[i] > 450) csv.fail(i, col, "must be in [200, 450] K (a temperature in kelvin)");
    }
    const auto [lo, hi] = std::minmax_element(tr.gearbox_k.begin(), tr.gearbox_k.end());
    if (*hi - *lo < 1.0)
        throw InputError(tr.file, "gearbox_temperature_k", "varies by less than 1 K: the trace cannot determine the model");
    return tr;
}

GearboxThermalFit fit_gearbox_thermal(const ThermalTrace& tr, std::optional<double> capacity) {
    // C·(θ_j − θ_0) = E_j + k1·I1_j − kb·I2_j − kv·I3_j, the sums over the intervals before row j;
    // θ over an interval is its trapezoid mean, the inputs are the interval's first row's.
    const auto n = static_cast<Eigen::Index>(tr.time_s.size());
    const bool free_c = !capacity.has_value();
    const Eigen::Index unknowns = free_c ? 5 : 4;  // [C], C·θ_0, k1, kb, kv
    Eigen::MatrixXd a(n, unknowns);
    Eigen::VectorXd rhs(n);
    double e = 0, i1 = 0, i2 = 0, i3 = 0;
    for (Eigen::Index j = 0; j < n; ++j) {
        const auto u = static_cast<std::size_t>(j);
        if (j > 0) {
            const std::size_t k = u - 1;
            const double dt = tr.time_s[u] - tr.time_s[k];
            const double mean = 0.5 * (tr.gearbox_k[k] + tr.gearbox_k[u]);
            const double v = units::kmh_to_m_s(tr.speed_kmh[k]);
            e += tr.gearbox_loss_w[k] * dt;
            i1 += (tr.engine_k[k] - mean) * dt;
            i2 += (mean - tr.ambient_k[k]) * dt;
            i3 += v * (mean - tr.ambient_k[k]) * dt;
        }
        Eigen::Index c = 0;
        if (free_c) a(j, c++) = tr.gearbox_k[u];
        a(j, c++) = -1.0;
        a(j, c++) = -i1;
        a(j, c++) = i2;
        a(j, c++) = i3;
        rhs(j) = free_c ? e : e - *capacity * tr.gearbox_k[u];
    }
    // Columns differ by orders of magnitude (K against K·s): scale them before the QR.
    const Eigen::VectorXd scale = a.colwise().norm().transpose().cwiseMax(1e-300);
    const Eigen::MatrixXd as = a * scale.cwiseInverse().asDiagonal();
    const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(as);
    if (qr.rank() < unknowns)
        throw InputError(tr.file, "rows", "the trace does not determine the model (engine, speed and loss do not vary enough)");
    const Eigen::VectorXd x = qr.solve(rhs).cwiseQuotient(scale);
    GearboxThermalFit f;
    Eigen::Index c = 0;
    f.capacity_fitted = free_c;
    f.capacity_j_per_k = free_c ? x(c++) : *capacity;
    const double c_theta0 = x(c++);
    f.engine_conductance = x(c++);
    f.still_air_and_body_conductance = x(c++);
    f.conductance_per_speed = x(c++);
    f.start_temperature_k = c_theta0 / f.capacity_j_per_k;
    if (!(f.capacity_j_per_k > 0))
        throw InputError(tr.file, "gearbox_temperature_k",
                         "the fitted thermal capacity is not positive: the trace does not determine it (give --gearbox to hold C_gb)");
    const auto model = gearbox_temperature(tr, f, f.start_temperature_k);
    double sq = 0;
    for (std::size_t k = 0; k < model.size(); ++k) {
        const double d = model[k] - tr.gearbox_k[k];
        sq += d * d;
        f.max_abs_k = std::max(f.max_abs_k, std::abs(d));
    }
    f.rms_k = std::sqrt(sq / static_cast<double>(model.size()));
    return f;
}

std::vector<double> gearbox_temperature(const ThermalTrace& tr, const GearboxThermalFit& f, double theta0) {
    std::vector<double> th(tr.time_s.size());
    th[0] = theta0;
    for (std::size_t k = 0; k + 1 < th.size(); ++k) {
        const double dt = tr.time_s[k + 1] - tr.time_s[k];
        const double v = units::kmh_to_m_s(tr.speed_kmh[k]);
        const double g = f.engine_conductance + f.still_air_and_body_conductance + f.conductance_per_speed * v;
        const double drive = f.engine_conductance * tr.engine_k[k] +
                             (g - f.engine_conductance) * tr.ambient_k[k] + tr.gearbox_loss_w[k];
        if (std::abs(g) * dt < 1e-9 * f.capacity_j_per_k) {  // no exchange: the losses only heat it
            th[k + 1] = th[k] + (drive - g * th[k]) * dt / f.capacity_j_per_k;
        } else {
            const double eq = drive / g;
            th[k + 1] = eq + (th[k] - eq) * std::exp(-g * dt / f.capacity_j_per_k);
        }
    }
    return th;
}

void write_gearbox(const GearboxThermalFit& f, const std::filesystem::path& gearbox_file, const std::filesystem::path& out,
                   const std::string& trace_file) {
    const std::string gfile = gearbox_file.string();
    nlohmann::json g;
    try {
        g = nlohmann::json::parse(io::read_text_file(gearbox_file));
    } catch (const nlohmann::json::exception& e) {
        throw InputError(gfile, "(file)", std::string("is not valid JSON: ") + e.what());
    }
    if (!g.is_object() || !g.contains("thermal") || !g["thermal"].is_object())
        throw InputError(gfile, "thermal", "is missing (the file must be an hevcpp-gearbox file)");
    auto& th = g["thermal"];
    const double k3 = th.value("body_conductance_w_per_k", 0.0), k4 = th.value("air_conductance_w_per_k", 0.0);
    const double share3 = k3 + k4 > 0 ? k3 / (k3 + k4) : 0.0;
    const auto check = [&](const char* key, double v, bool zero_ok) {
        if (!(zero_ok ? v >= 0 : v > 0))
            throw InputError(trace_file, std::string("thermal.") + key,
                             "the fitted value " + io::show(v) + " is " + (zero_ok ? "negative" : "not positive") +
                                 ": the trace does not determine it (longer trace, more speed and temperature variation)");
    };
    check("thermal_capacity_j_per_k", f.capacity_j_per_k, false);
    check("engine_conductance_w_per_k", f.engine_conductance, true);
    check("air_conductance_w_per_k", f.still_air_and_body_conductance * (1 - share3), false);
    check("air_conductance_per_speed_w_s_per_m_k", f.conductance_per_speed, true);
    th["thermal_capacity_j_per_k"] = f.capacity_j_per_k;
    th["engine_conductance_w_per_k"] = f.engine_conductance;
    th["body_conductance_w_per_k"] = f.still_air_and_body_conductance * share3;
    th["air_conductance_w_per_k"] = f.still_air_and_body_conductance * (1 - share3);
    th["air_conductance_per_speed_w_s_per_m_k"] = f.conductance_per_speed;
    g["provenance"] = g.value("provenance", std::string()) + "; thermal coefficients fitted by `hevsim fit gearbox-thermal` to " +
                      std::filesystem::path(trace_file).filename().string() + " (RMS " + io::show(f.rms_k) + " K)";
    std::ofstream o(out);
    if (!o) throw InputError(out.string(), "(file)", "cannot be written");
    o << g.dump(1) << '\n';
}

}  // namespace hev::fit
