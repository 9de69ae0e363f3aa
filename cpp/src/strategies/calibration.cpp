#include "hev/strategies/calibration.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "hev/errors.hpp"
#include "hev/powertrains/hybrid.hpp"

namespace hev {

namespace {
constexpr double window_penalty = 1.0e5;  // J per unit SOC beyond the window: steeper than any fuel gain
bool is_tlm(StrategyKind k) { return k == StrategyKind::tlm_tot || k == StrategyKind::tlm_rec; }
}  // namespace

std::string soc_parameter(StrategyKind kind, Architecture architecture) {
    if (kind == StrategyKind::ecms || kind == StrategyKind::aecms) return "s";
    if (kind == StrategyKind::tlm_rec && architecture == Architecture::series) return "soc_low";
    if (kind == StrategyKind::tlst && architecture == Architecture::bas) return "c2";  // the BAS has no electric-only threshold
    return "c1";  // TLM: weight of the engine's losses; TLST: the electric-only threshold
}

template <class Topology>
Calibration::Calibration(const HybridProblem<Topology>& problem, StrategyParams base, std::vector<Parameter> free,
                         double soc_window)
    : run_([&problem](const StrategyParams& p) { return evaluate_strategy(problem, p); }),
      soc_target_(problem.soc_target()),
      plug_in_(problem.car().plug_in),
      base_(std::move(base)),
      free_(std::move(free)),
      window_(soc_window) {
    base_.check();
    // A law of the other architecture would throw inside the optimizers' parallel loops: refuse here.
    (void)make_law(base_, problem);
    init();
    // TLST on the NOx target: each candidate's SOC parameter shot before it is judged. J's SOC
    // term (w_3 = 5000 per unit SOC) outweighs a whole cycle's NOx at a miss of 0.001, so a search
    // on J alone ranks runs by their final SOC, not by their NOx; TLST's runs are cheap enough to
    // shoot each (some 20 runs), so the search compares runs that all end on the target.
    const auto& obj = problem.options().objective;
    const auto steer = soc_parameter(base_.kind, base_.architecture);
    const auto f = std::find_if(free_.begin(), free_.end(), [&](const Parameter& p) { return p.name == steer; });
    if (base_.kind == StrategyKind::tlst && obj.nox_weight > 0 && obj.fuel_weight == 0 && !plug_in_ &&
        f != free_.end() && f->lower < f->upper) {
        const double lower = f->lower, upper = f->upper;
        shot_ = [&problem, lower, upper](const StrategyParams& p) {
            return shoot_soc(problem, p, lower, upper).evaluation;
        };
    }
}

void Calibration::init() {
    if (free_.empty()) throw InputError("calibration", "parameters", "needs at least one free parameter");
    for (const auto& f : free_) {
        (void)base_.get(f.name);  // names a parameter of this strategy
        if (!(f.lower <= f.upper) || !std::isfinite(f.lower) || !std::isfinite(f.upper))
            throw InputError("calibration", f.name, "bounds must be finite with lower <= upper");
        lower_.push_back(f.lower);
        upper_.push_back(f.upper);
    }
    if (!(window_ >= 0)) throw InputError("calibration", "soc_window", "must be >= 0");
}

template <class Topology>
std::vector<Calibration::Parameter> Calibration::default_parameters(StrategyKind kind,
                                                                    const HybridProblem<Topology>& problem) {
    const bool series = architecture_of(problem.car()) == Architecture::series;
    const auto d = StrategyParams::defaults(kind, problem);
    const auto& obj = problem.options().objective;
    const bool nox = obj.nox_weight > 0 && obj.fuel_weight == 0;
    const bool cold = !problem.options().sim.hot_start && !problem.options().quasi_static;
    std::vector<Parameter> f;
    if (is_tlm(kind)) {
        const double mid = 0.5 * (d.tlm.soc.low + d.tlm.soc.high);
        // The free band may sit below the target: a cycle that ends braking from speed (motorway)
        // returns SOC the strategy cannot refuse. Knots out of order get the worst fitness.
        f = {{"c1", 0.1, 3.0}, {"c4", 0.0, 5.0}, {"soc_low", d.tlm.soc.bottom + 0.005, mid + 0.05},
             {"soc_high", mid - 0.05, d.tlm.soc.top - 0.005}, {"shift_bottom_w", -30000, 0}, {"shift_top_w", 0, 30000}};
        if (cold) f.push_back({"c2", 0.0, 3.0});
        if (nox) {
            // NOx target: the fuel loss may vanish; the NOx and SOC terms need room to balance
            // (series-ci NEDC: the best runs lie near c1 = 0, c4 and c5 above 5).
            f[0].lower = 0.0;
            f.push_back({"c5", 0.0, series ? 20.0 : 5.0});
            if (series) f[1].upper = 20.0;
            // Q_NOx (TOT: Eq. 3.22a/3.25a; REC: 3.22b/3.25b, the factor of ε_NOx,max) is what a unit
            // of battery energy is worth in NOx, as ECMS's s is; the default, the best point's
            // P/ṁ_NOx, makes engine-off always as cheap as the best point, so the battery drains and
            // the SOC term then charges at high load.
            f.push_back({"q_nox", 0.3 * d.tlm.q_nox, 1.5 * d.tlm.q_nox});
        }
        // BAS, an objective that prices the noise dose: the noise term's weight is calibrated
        // too (its shape, a, v_limit, b and the target, are the study's inputs).
        if (architecture_of(problem.car()) == Architecture::bas && obj.noise_weight > 0) f.push_back({"c6", 0.0, 5.0});
    } else if (kind == StrategyKind::tlst && series) {
        // c3 (the pull towards the best point, Eq. 3.30a/b) matters for either target. NOx target:
        // c1 from -40 kW, so that the generator may keep running at the minimum-BSNOx point through
        // braking and standstill. That point's power lies below NEDC's mean demand, so with c1 >= 0
        // only a strong SOC term (c2) meets the SOC target, and it drives the engine off that point
        // (series-ci cold NEDC: NOx +14 % against the conventional car, c1 -> 0).
        f = {{"c1", nox ? -40000.0 : 0.0, 40000.0}, {"c2", 0.0, 2.0e6}, {"c3", 0.0, 1.0}};
    } else if (kind == StrategyKind::tlst && architecture_of(problem.car()) == Architecture::bas) {
        f = {{"c2", 0.0, 1.0e6}};  // c1 (electric-only) does not apply
        if (nox) f.push_back({"c3", 0.0, 1.0});
    } else if (kind == StrategyKind::tlst) {
        f = {{"c1", 0.0, 30000.0}, {"c2", 0.0, 1.0e6}};
        if (nox) f.push_back({"c3", 0.0, 1.0});
    } else if (series) {
        // around the series defaults' exchange rate s0 (strategy.cpp): [s0/3, 2·s0], the gains to 4× and 20×.
        // NOx target: to 8·s0, as the best point's exchange rate undervalues the battery there
        // (series-ci cold NEDC: the SOC target lies near 3.3·s0, 2·s0 ends at SOC 0.45).
        f = {{"s", d.ecms.s / 3.0, (nox ? 8.0 : 2.0) * d.ecms.s}};
        if (kind == StrategyKind::aecms) f.insert(f.end(), {{"kp", 0.0, 4.0 * d.ecms.kp}, {"ki", 0.0, 20.0 * d.ecms.ki}});
    } else {
        f = {{"s", 0.4 * d.ecms.s, 2.0 * d.ecms.s}};  // fuel target: 1–5
        if (kind == StrategyKind::aecms) f.insert(f.end(), {{"kp", 0.0, 4.0 * d.ecms.kp}, {"ki", 0.0, 20.0 * d.ecms.ki}});
    }
    if (d.cs_start_soc) {
        const auto& l = problem.car().battery.layout();
        f.push_back({"cs_start_soc", l.soc_min + 0.01, l.soc_min + 0.2});
    }
    return f;
}

namespace {
// A calibration's values are strategy parameters, not controls: each has its own range
// (StrategyParams::set, or the worst fitness in evaluate), so only NaN and infinity are refused.
bool finite(double v) { return std::isfinite(v); }

[[noreturn]] void refuse_value(std::span<const double> x, const std::string& where) {
    const auto j = static_cast<std::size_t>(std::find_if_not(x.begin(), x.end(), finite) - x.begin());
    throw InputError("calibration", where + "[" + std::to_string(j) + "]", "must be finite");
}
}  // namespace

StrategyParams Calibration::params(std::span<const double> x) const {
    if (static_cast<int>(x.size()) != dimension())
        throw InputError("calibration", "length", "expected " + std::to_string(dimension()) +
                                                      " values (one per free parameter), got " + std::to_string(x.size()));
    if (!std::all_of(x.begin(), x.end(), finite)) refuse_value(x, "x");
    StrategyParams p = base_;
    for (std::size_t i = 0; i < free_.size(); ++i) p.set(free_[i].name, x[i]);
    return p;
}

std::vector<double> Calibration::vector(const StrategyParams& p) const {
    std::vector<double> x;
    for (const auto& f : free_) x.push_back(p.get(f.name));
    return x;
}

Evaluation Calibration::evaluate(std::span<const double> x) const {
    const StrategyParams p = params(x);
    Evaluation ev;
    try {
        p.check();
    } catch (const InputError&) {  // e.g. knots out of order inside the bounds: the worst fitness
        ev.objective = std::numeric_limits<double>::infinity();
        return ev;
    }
    ev = shot_ ? shot_(p) : run_(p);
    const double miss =
        plug_in_ && ev.final_soc >= soc_target_ ? 0.0 : std::abs(ev.final_soc - soc_target_) - window_;
    if (miss > 0) ev.objective += window_penalty * miss;
    return ev;
}

void Calibration::evaluate_batch(std::span<const double> population, std::span<Evaluation> out, int threads) const {
    detail::evaluate_rows(
        population, out, dimension(), threads,
        [&](const double* x) { return evaluate({x, static_cast<std::size_t>(dimension())}); }, finite,
        [](std::span<const double> row, std::size_t index) { refuse_value(row, "population[" + std::to_string(index) + "]"); });
}

namespace {
/// Sets the shot quantity x on a parameter set (one parameter, or several moved together).
using Setter = std::function<void(StrategyParams&, double)>;

/// The scan's grid over [lower, upper] and the runs each bracket's bisection may take: 16 cells
/// find a sign change the bounds' own runs miss (a final SOC that goes up and down with the
/// parameter), 30 halvings narrow a bracket to 1e-9 of its width, so a bracket that does not
/// converge holds a jump of the final SOC over the target, not a slow approach.
constexpr int scan_cells = 16;
constexpr int bisection_runs = 30;
constexpr int scan_brackets = 4;  ///< brackets bisected, those with the smallest miss first

template <class Problem>
ShootResult shoot(const Problem& problem, StrategyParams params, const Setter& set, double x0, double lower,
                  double upper, double tolerance, int max_runs) {
    if (!(lower < upper)) throw InputError("shoot_soc", "lower, upper", "must satisfy lower < upper");
    ShootResult r;
    const double target = problem.soc_target();
    if (params.cs_start_soc && problem.car().plug_in) {
        r.params = params;
        r.evaluation = evaluate_strategy(problem, params);
        r.runs = 1;
        r.converged = true;
        return r;
    }
    auto run = [&](double x, Evaluation& ev) {
        set(params, x);
        ev = evaluate_strategy(problem, params);
        ++r.runs;
        return ev.final_soc - target;
    };
    auto keep = [&](double x, const Evaluation& ev) {
        set(params, x);
        r.params = params;
        r.evaluation = ev;
        r.converged = std::abs(ev.final_soc - target) <= tolerance;
    };
    // one run at x, kept where it is the nearest to the target yet
    auto try_at = [&](double x) {
        Evaluation ev;
        const double f = run(x, ev);
        if (std::abs(f) < std::abs(r.evaluation.final_soc - target)) keep(x, ev);
        return f;
    };
    Evaluation ex;
    run(x0, ex);
    keep(x0, ex);
    if (r.converged) return r;  // already there
    double a = lower, b = upper, fa = try_at(a), fb = try_at(b);
    const double f_lower = fa, f_upper = fb;
    if (r.converged) return r;  // met at a bound
    // Illinois regula falsi: robust on a monotone but stepped response.
    if (fa * fb < 0) {
        const int limit = r.runs + max_runs;
        while (r.runs < limit) {
            const double x = b - fb * (b - a) / (fb - fa);
            const double fx = try_at(x);
            if (r.converged) return r;
            if (fx * fb < 0) {
                a = b;
                fa = fb;
            } else {
                fa *= 0.5;
            }
            b = x;
            fb = fx;
        }
    }
    // Not bracketed by the bounds, or the regula falsi stalled: scan the range for every sign
    // change of the final SOC's miss and bisect those brackets.
    std::vector<std::pair<double, double>> grid;  // (x, final SOC − target)
    grid.emplace_back(lower, f_lower);
    for (int i = 1; i < scan_cells; ++i) {
        const double x = lower + (upper - lower) * i / scan_cells;
        grid.emplace_back(x, try_at(x));
        if (r.converged) return r;
    }
    grid.emplace_back(upper, f_upper);
    std::vector<std::size_t> brackets;
    for (std::size_t i = 0; i + 1 < grid.size(); ++i)
        if (grid[i].second * grid[i + 1].second < 0) brackets.push_back(i);
    const auto miss = [&](std::size_t i) { return std::min(std::abs(grid[i].second), std::abs(grid[i + 1].second)); };
    std::sort(brackets.begin(), brackets.end(), [&](std::size_t i, std::size_t j) { return miss(i) < miss(j); });
    if (brackets.size() > static_cast<std::size_t>(scan_brackets)) brackets.resize(scan_brackets);
    for (const std::size_t i : brackets) {
        double lo = grid[i].first, hi = grid[i + 1].first, f_lo = grid[i].second;
        for (int n = 0; n < bisection_runs; ++n) {
            const double x = 0.5 * (lo + hi);
            const double fx = try_at(x);
            if (r.converged) return r;
            if (fx * f_lo < 0) {
                hi = x;
            } else {
                lo = x;
                f_lo = fx;
            }
        }
    }
    return r;  // no value meets the tolerance: the nearest run, converged false
}

template <class Problem>
ShootResult shoot(const Problem& problem, StrategyParams params, const std::string& name, double lower, double upper,
                  double tolerance, int max_runs) {
    const double x0 = params.get(name);
    return shoot(problem, std::move(params), [&name](StrategyParams& p, double x) { p.set(name, x); }, x0, lower,
                 upper, tolerance, max_runs);
}

constexpr const char* soc_knots[] = {"soc_bottom", "soc_low", "soc_high", "soc_top"};

/// TLM's last resort: the SOC cost's four knots moved together by one offset, the band's shape
/// kept. Where the engine's loss barely prices the battery's energy (BAS TLM-REC: the engine
/// turns anyway and its recoverable loss is nearly flat in its load) and a cycle's last braking
/// returns more SOC than the band's edges may move (the BAS's small pack on the NEDC: +0.1), only
/// a band wholly below the target ends the run on it. Offsets keep the knots within (0, 1).
template <class Problem>
ShootResult shoot_knots(const Problem& problem, const StrategyParams& from, double tolerance, int max_runs) {
    double knot[4];
    for (int i = 0; i < 4; ++i) knot[i] = from.get(soc_knots[i]);
    const auto set = [knot](StrategyParams& p, double offset) {
        for (int i = 0; i < 4; ++i) p.set(soc_knots[i], knot[i] + offset);
    };
    const double lower = std::max(-0.25, 0.01 - knot[0]), upper = std::min(0.25, 0.99 - knot[3]);
    return shoot(problem, from, set, 0.0, lower, upper, tolerance, max_runs);
}
}  // namespace

template <class Topology>
ShootResult shoot_soc(const HybridProblem<Topology>& problem, StrategyParams params, double lower, double upper,
                      double tolerance, int max_runs) {
    const auto name = soc_parameter(params.kind, params.architecture);
    return shoot(problem, std::move(params), name, lower, upper, tolerance, max_runs);
}

template <class Topology>
ShootResult steer_soc(const HybridProblem<Topology>& problem, StrategyParams params,
                      const std::vector<Calibration::Parameter>& bounds, double tolerance) {
    std::vector<std::string> names{soc_parameter(params.kind, params.architecture)};
    if (is_tlm(params.kind))  // the SOC cost's free band moves the final SOC where c1 cannot
        for (const char* n : {"soc_high", "soc_low"})
            if (names.front() != n) names.emplace_back(n);
    const double target = problem.soc_target();
    ShootResult best;
    int runs = 0;
    bool have = false;
    for (const auto& n : names) {
        const auto b = std::find_if(bounds.begin(), bounds.end(), [&](const auto& f) { return f.name == n; });
        if (b == bounds.end()) continue;
        const StrategyParams& from = have ? best.params : params;
        // the band's edges keep their order: soc_low < soc_high
        const double lower = n == "soc_high" ? std::max(b->lower, from.get("soc_low") + 1e-3) : b->lower;
        const double upper = n == "soc_low" ? std::min(b->upper, from.get("soc_high") - 1e-3) : b->upper;
        if (!(lower < upper)) continue;
        auto r = shoot(problem, from, n, lower, upper, tolerance, 40);
        runs += r.runs;
        if (!have || std::abs(r.evaluation.final_soc - target) < std::abs(best.evaluation.final_soc - target)) best = r;
        have = true;
        if (best.converged) break;
    }
    if (is_tlm(params.kind) && !problem.car().plug_in && !(have && best.converged)) {
        auto r = shoot_knots(problem, have ? best.params : params, tolerance, 40);
        runs += r.runs;
        if (!have || std::abs(r.evaluation.final_soc - target) < std::abs(best.evaluation.final_soc - target)) best = r;
        have = true;
    }
    if (!have) {
        best.params = params;
        best.evaluation = evaluate_strategy(problem, params);
        best.converged = std::abs(best.evaluation.final_soc - target) <= tolerance;
        runs += 1;
    }
    best.runs = runs;
    return best;
}

// The calibration on each topology.
#define HEV_CALIBRATION_FOR(T)                                                                                    \
    template Calibration::Calibration(const HybridProblem<T>&, StrategyParams, std::vector<Parameter>, double);   \
    template std::vector<Calibration::Parameter> Calibration::default_parameters(StrategyKind,                    \
                                                                                 const HybridProblem<T>&);        \
    template ShootResult shoot_soc(const HybridProblem<T>&, StrategyParams, double, double, double, int);         \
    template ShootResult steer_soc(const HybridProblem<T>&, StrategyParams, const std::vector<Calibration::Parameter>&, \
                                   double);
HEV_CALIBRATION_FOR(P2Topology)
HEV_CALIBRATION_FOR(SeriesTopology)
HEV_CALIBRATION_FOR(BasTopology)
#undef HEV_CALIBRATION_FOR

}  // namespace hev
