#include "hev/strategies/calibration.hpp"

#include <cmath>

#include "hev/errors.hpp"
#include "hev/powertrains/hybrid.hpp"

namespace hev {

namespace {
constexpr double window_penalty = 1.0e5;  // J per unit SOC beyond the window: steeper than any fuel gain
bool is_tlm(StrategyKind k) { return k == StrategyKind::tlm_tot || k == StrategyKind::tlm_rec; }
}  // namespace

std::string soc_parameter(StrategyKind kind) {
    if (kind == StrategyKind::ecms || kind == StrategyKind::aecms) return "s";
    return "c1";  // TLM: weight of the engine's losses; TLST: the electric-only threshold
}

Calibration::Calibration(const ParallelProblem& problem, StrategyParams base, std::vector<Parameter> free,
                         double soc_window)
    : problem_(&problem), base_(std::move(base)), free_(std::move(free)), window_(soc_window) {
    base_.check();
    if (free_.empty()) throw InputError("calibration", "parameters", "needs at least one free parameter");
    for (const auto& f : free_) {
        (void)base_.get(f.name);  // names a parameter of this strategy
        if (!(f.lower <= f.upper) || !std::isfinite(f.lower) || !std::isfinite(f.upper))
            throw InputError("calibration", f.name, "bounds must be finite with lower <= upper");
        lower_.push_back(f.lower);
        upper_.push_back(f.upper);
    }
    if (!(soc_window >= 0)) throw InputError("calibration", "soc_window", "must be >= 0");
}

std::vector<Calibration::Parameter> Calibration::default_parameters(StrategyKind kind, const ParallelProblem& problem) {
    const auto d = StrategyParams::defaults(kind, problem);
    const auto& obj = problem.options().objective;
    const bool nox = obj.nox_weight > 0 && obj.fuel_weight == 0;
    const bool cold = !problem.options().sim.hot_start && !problem.options().quasi_static;
    std::vector<Parameter> f;
    if (is_tlm(kind)) {
        const double mid = 0.5 * (d.tlm.soc.low + d.tlm.soc.high);
        f = {{"c1", 0.1, 3.0}, {"c4", 0.0, 5.0}, {"soc_low", d.tlm.soc.bottom + 0.005, mid - 0.001},
             {"soc_high", mid + 0.001, d.tlm.soc.top - 0.005}, {"shift_bottom_w", -30000, 0}, {"shift_top_w", 0, 30000}};
        if (cold) f.push_back({"c2", 0.0, 3.0});
        if (nox) f.push_back({"c5", 0.0, 5.0});
    } else if (kind == StrategyKind::tlst) {
        f = {{"c1", 0.0, 30000.0}, {"c2", 0.0, 1.0e6}};
        if (nox) f.push_back({"c3", 0.0, 1.0});
    } else {
        f = {{"s", 1.0, 5.0}};
        if (kind == StrategyKind::aecms) f.insert(f.end(), {{"kp", 0.0, 100.0}, {"ki", 0.0, 0.2}});
    }
    if (d.cs_start_soc) {
        const auto& l = problem.car().battery.layout();
        f.push_back({"cs_start_soc", l.soc_min + 0.01, l.soc_min + 0.2});
    }
    return f;
}

StrategyParams Calibration::params(std::span<const double> x) const {
    detail::check_controls(x, dimension());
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
    ev = evaluate_strategy(*problem_, p);
    const double miss = problem_->car().plug_in && ev.final_soc >= problem_->soc_target()
                            ? 0.0
                            : std::abs(ev.final_soc - problem_->soc_target()) - window_;
    if (miss > 0) ev.objective += window_penalty * miss;
    return ev;
}

void Calibration::evaluate_batch(std::span<const double> population, std::span<Evaluation> out, int threads) const {
    detail::evaluate_rows(population, out, dimension(), threads,
                          [&](const double* x) { return evaluate({x, static_cast<std::size_t>(dimension())}); });
}

ShootResult shoot_soc(const ParallelProblem& problem, StrategyParams params, double lower, double upper,
                      double tolerance, int max_runs) {
    if (!(lower < upper)) throw InputError("shoot_soc", "lower, upper", "must satisfy lower < upper");
    ShootResult r;
    const std::string name = soc_parameter(params.kind);
    const double target = problem.soc_target();
    if (params.cs_start_soc && problem.car().plug_in) {
        r.params = params;
        r.evaluation = evaluate_strategy(problem, params);
        r.runs = 1;
        r.converged = true;
        return r;
    }
    auto run = [&](double x, Evaluation& ev) {
        params.set(name, x);
        ev = evaluate_strategy(problem, params);
        ++r.runs;
        return ev.final_soc - target;
    };
    auto keep = [&](double x, const Evaluation& ev) {
        params.set(name, x);
        r.params = params;
        r.evaluation = ev;
        r.converged = std::abs(ev.final_soc - target) <= tolerance;
    };
    Evaluation ea, eb, ex;
    const double x0 = params.get(name);
    run(x0, ex);
    keep(x0, ex);
    if (r.converged) return r;  // already there
    double a = lower, b = upper, fa = run(a, ea), fb = run(b, eb);
    if (std::abs(fa) < std::abs(r.evaluation.final_soc - target)) keep(a, ea);
    if (std::abs(fb) < std::abs(r.evaluation.final_soc - target)) keep(b, eb);
    if (r.converged || fa * fb > 0) return r;  // met at a bound, or not bracketed: the best seen
    // Illinois regula falsi: robust on a monotone but stepped response.
    while (r.runs < max_runs) {
        const double x = b - fb * (b - a) / (fb - fa);
        const double fx = run(x, ex);
        if (std::abs(fx) < std::abs(r.evaluation.final_soc - target)) keep(x, ex);
        if (r.converged) break;
        if (fx * fb < 0) {
            a = b;
            fa = fb;
        } else {
            fa *= 0.5;
        }
        b = x;
        fb = fx;
    }
    return r;
}

}  // namespace hev
