#include "hev/strategies/strategy.hpp"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <system_error>

#include "../json_reader.hpp"
#include "hev/errors.hpp"
#include "hev/strategies/bas_laws.hpp"

namespace hev {

namespace {
const char* const kind_names[] = {"tlm-tot", "tlm-rec", "tlst", "ecms", "aecms"};
bool is_tlm(StrategyKind k) { return k == StrategyKind::tlm_tot || k == StrategyKind::tlm_rec; }
bool is_ecms(StrategyKind k) { return k == StrategyKind::ecms || k == StrategyKind::aecms; }

/// The parameter named `name` of `p`, or null (const or not as `p`).
template <class P>
auto find(P& p, const std::string& name) -> decltype(&p.tlm.c1) {
    if (name == "cs_start_soc") return p.cs_start_soc ? &*p.cs_start_soc : nullptr;
    if (is_tlm(p.kind)) {
        auto& t = p.tlm;
        const std::pair<const char*, decltype(&p.tlm.c1)> table[] = {
            {"c1", &t.c1}, {"c2", &t.c2}, {"c3", &t.c3}, {"c4", &t.c4}, {"c5", &t.c5}, {"q_nox", &t.q_nox},
            {"soc_bottom", &t.soc.bottom}, {"soc_low", &t.soc.low}, {"soc_high", &t.soc.high},
            {"soc_top", &t.soc.top}, {"shift_bottom_w", &t.soc.shift_bottom_w}, {"shift_top_w", &t.soc.shift_top_w}};
        for (const auto& [n, v] : table)
            if (name == n) return v;
        if (p.architecture == Architecture::bas) {  // the noise term (Eq. 4.9–4.11) is the BAS's
            const std::pair<const char*, decltype(&p.tlm.c1)> noise[] = {
                {"c6", &t.c6}, {"cn_target_db", &t.cn_target_db}, {"cn_b_w", &t.cn_b_w}, {"cn_a", &t.cn_a},
                {"cn_v_limit_kmh", &t.cn_v_limit_kmh}};
            for (const auto& [n, v] : noise)
                if (name == n) return v;
        }
    } else if (p.kind == StrategyKind::tlst) {
        if (name == "c1") return &p.tlst.c1;
        if (name == "c2") return &p.tlst.c2;
        if (name == "c3") return &p.tlst.c3;
    } else {
        if (name == "s") return &p.ecms.s;
        if (p.kind == StrategyKind::aecms && name == "kp") return &p.ecms.kp;
        if (p.kind == StrategyKind::aecms && name == "ki") return &p.ecms.ki;
        if (p.kind == StrategyKind::aecms && name == "regen_credit") return &p.ecms.regen_credit;
    }
    return nullptr;
}

/// Most candidates a law may scan per step: each costs a model evaluation on every step, and
/// 1001 already resolves a machine's torque range to 0.1 %.
constexpr int max_candidates = 1001;

/// The physical range of each parameter in a parameter file (docs/file-formats.md lists the same
/// numbers): every calibration bound lies well inside.
io::Range parameter_range(StrategyKind kind, const std::string& name) {
    using io::Range;
    if (name == "cs_start_soc") return Range::open(0, 1);
    if (is_tlm(kind)) {
        if (name == "q_nox") return Range::left_open(0, 1e13);  // J/kg
        if (name.rfind("soc_", 0) == 0) return Range::closed(0, 1);
        if (name == "shift_bottom_w" || name == "shift_top_w") return Range::closed(-1e6, 1e6);
        if (name == "cn_target_db") return Range::closed(-60, 60);   // dB above the map's reference
        if (name == "cn_b_w") return Range::left_open(0, 1e7);       // W
        if (name == "cn_a") return Range::closed(0, 20);
        if (name == "cn_v_limit_kmh") return Range::left_open(0, 400);
        return Range::closed(0, 1000);  // the weights c1…c6
    }
    if (kind == StrategyKind::tlst) {
        if (name == "c1") return Range::closed(-1e6, 1e6);   // W
        if (name == "c2") return Range::closed(-1e8, 1e8);   // W per unit SOC
        return Range::closed(0, 1);                          // c3
    }
    if (name == "s") return Range::closed(0, 1000);
    if (name == "regen_credit") return Range::closed(0, 1);
    return Range::closed(0, 1e6);  // A-ECMS kp, ki
}
}  // namespace

std::string to_string(StrategyKind kind) { return kind_names[static_cast<int>(kind)]; }

StrategyKind strategy_kind(const std::string& name, const std::string& field) {
    for (int i = 0; i < 5; ++i)
        if (name == kind_names[i]) return static_cast<StrategyKind>(i);
    throw InputError("strategy", field, "must be one of tlm-tot, tlm-rec, tlst, ecms, aecms (got \"" + name + "\")");
}

namespace {
/// The tuning of the defaults shared by the cars whose engine drives the wheels through the
/// gearbox beside a machine (parallel P2 and BAS).
template <class Problem>
void tune_gearbox_side_defaults(StrategyParams& p, const Problem& problem) {
    const auto& obj = problem.options().objective;
    if (obj.nox_weight > 0 && obj.fuel_weight == 0) {
        // NOx target: in the units of s·P_chem·w_2/Q_NOx the battery's worth is about 1/40 of the
        // fuel target's (parallel-ci NEDC: ECMS meets the SOC target at s = 0.063); A-ECMS's
        // gains chosen over NEDC, Artemis urban and road on parallel-ci (kp 6, ki 0.002 1/s)
        p.ecms.s *= 0.025;
        p.ecms.kp *= 0.24;
        p.ecms.ki *= 0.2;
        // TLM-TOT, Eq. 3.22a: Q_NOx from the engine's highest P_ICE/ṁ_NOx at the cycle's speeds, so
        // that the NOx loss is zero at the minimum-BSNOx point and positive elsewhere, as the fuel
        // loss is at the best fuel point (220 MJ/kg would make it a reward for any engine power).
        // TLM-REC keeps Q_NOx,ref: its price ε_NOx,max(ω)·Q_NOx is then the best P/ṁ_NOx at ω (3.22b).
        double best = 0;
        for (int k = 0; k < problem.steps(); ++k) best = std::max(best, problem.best_points(k).best_power_per_nox);
        if (best > 0 && p.kind != StrategyKind::tlm_rec) p.tlm.q_nox = best;
    }
}

void tune_defaults(StrategyParams& p, const ParallelProblem& problem) { tune_gearbox_side_defaults(p, problem); }
/// TLST's c1 (electric-only) does not apply to the BAS: calibration.cpp steers it by c2.
void tune_defaults(StrategyParams& p, const BasProblem& problem) { tune_gearbox_side_defaults(p, problem); }

/// The series hybrid's: the thresholds of the bus's power, ECMS from the pair's exchange rate.
void tune_defaults(StrategyParams& p, const SeriesProblem& problem) {
    const StrategyKind kind = p.kind;
    // Eq. 3.30 on the bus's demand: the generator starts above 10 kW and follows the demand
    // halfway to the best system point (NOx target: the minimum-BSNOx point), 4 kW per
    // percent of SOC error (as SeriesRule).
    p.tlst.c1 = 10000.0;
    p.tlst.c2 = 4.0e5;
    p.tlst.c3 = 0.5;
    // TLM-REC steers its final SOC with soc_low (calibration.hpp): a bottom knot 0.15 below the
    // target gives soc_low the room to bring the final SOC down onto it (its free band otherwise
    // holds the SOC up, and NEDC's last braking returns some 7 % SOC).
    if (kind == StrategyKind::tlm_rec) p.tlm.soc.bottom -= 0.05;
    // ECMS s, A-ECMS s0: the pair's own exchange rate at its best points, in the units of ECMS's
    // s·P_chem·(w_1/Q_HV + w_2/Q_NOx): (w_1/(ε_ICE&EM2,max·Q_HV) + w_2/max(P_EM2,el/ṁ_NOx)) over
    // (w_1/Q_HV + w_2/Q_NOx), i.e. 1/ε_ICE&EM2,max for the fuel target and Q_NOx/max(P_EM2,el/ṁ_NOx)
    // for the NOx target. A-ECMS's gains scale with it from the parallel cars' (kp 25, ki 0.01 at s0 2.5).
    const auto& line = problem.line_best();
    const auto& obj = problem.options().objective;
    const bool nox = obj.nox_weight > 0 && obj.fuel_weight == 0;
    const double q_hv = problem.car().engine.lhv_j_per_kg, q_nox = TlmParams{}.q_nox;
    const double s0 = line.best_efficiency > 0 && (obj.nox_weight == 0 || line.best_power_per_nox > 0)
                          ? (obj.fuel_weight / (line.best_efficiency * q_hv) +
                             (obj.nox_weight > 0 ? obj.nox_weight / line.best_power_per_nox : 0.0)) /
                                (obj.fuel_weight / q_hv + obj.nox_weight / q_nox)
                          : 0.0;
    if (s0 > 0 && std::isfinite(s0) && (kind == StrategyKind::ecms || kind == StrategyKind::aecms)) {
        const double r = s0 / p.ecms.s;
        p.ecms.s = s0;
        p.ecms.kp *= r;
        p.ecms.ki *= r;
    }
    // TLM, NOx target: Q_NOx of Eq. 3.25a from the pair's best P_EM2,el/ṁ_NOx, so that the NOx
    // loss is about zero at the best NOx point and positive elsewhere, as the fuel loss is at the
    // best fuel point (the thesis' 220 MJ/kg leaves Q_NOx·ṁ_NOx far below P_EM2,el on these maps).
    // TLM-REC keeps Q_NOx,ref: its price ε_NOx&EM2,max·Q_NOx is then that same P_EM2,el/ṁ_NOx (3.25b).
    if (nox && line.best_power_per_nox > 0 && kind != StrategyKind::tlm_rec) p.tlm.q_nox = line.best_power_per_nox;
}
}  // namespace

template <class Topology>
StrategyParams StrategyParams::defaults(StrategyKind kind, const HybridProblem<Topology>& problem) {
    StrategyParams p;
    p.kind = kind;
    const auto& layout = problem.car().battery.layout();
    if (problem.car().plug_in) p.cs_start_soc = layout.soc_min + layout.soc_derating_band;
    const double sustain = p.cs_start_soc.value_or(problem.soc_target());
    p.tlm.basis = kind == StrategyKind::tlm_rec ? LossBasis::recoverable : LossBasis::total;
    p.tlm.soc = SocCost::around(sustain);
    if (kind == StrategyKind::aecms) p.ecms = adaptive_ecms_defaults();
    const auto& obj = problem.options().objective;
    if (obj.nox_weight > 0 && obj.fuel_weight == 0) {  // NOx target: the NOx terms on
        p.tlm.c5 = 1.0;
        p.tlst.c3 = 0.5;
    }
    p.architecture = architecture_of(problem.car());
    tune_defaults(p, problem);
    return p;
}

std::vector<std::string> StrategyParams::names() const {
    std::vector<std::string> n;
    if (is_tlm(kind)) n = {"c1", "c2", "c3", "c4", "c5", "q_nox", "soc_bottom", "soc_low", "soc_high", "soc_top",
                           "shift_bottom_w", "shift_top_w"};
    else if (kind == StrategyKind::tlst) n = {"c1", "c2", "c3"};
    else if (kind == StrategyKind::ecms) n = {"s"};
    else n = {"s", "kp", "ki", "regen_credit"};
    if (is_tlm(kind) && architecture == Architecture::bas)
        n.insert(n.end(), {"c6", "cn_target_db", "cn_b_w", "cn_a", "cn_v_limit_kmh"});
    if (cs_start_soc) n.push_back("cs_start_soc");
    return n;
}

double StrategyParams::get(const std::string& name) const {
    const double* v = find(*this, name);
    if (!v) throw InputError("parameters", name, "is not a parameter of " + to_string(kind));
    return *v;
}

void StrategyParams::set(const std::string& name, double value) {
    double* v = find(*this, name);
    if (!v) throw InputError("parameters", name, "is not a parameter of " + to_string(kind));
    if (!std::isfinite(value)) throw InputError("parameters", name, "must be a finite number");
    *v = value;
}

void StrategyParams::check() const {
    for (const auto& n : names())
        if (!std::isfinite(get(n))) throw InputError("parameters", n, "must be a finite number");
    if (is_tlm(kind)) tlm.soc.check();
    if (is_tlm(kind) && architecture == Architecture::bas) {
        if (!(tlm.cn_b_w > 0)) throw InputError("parameters", "cn_b_w", "must be > 0");
        if (!(tlm.cn_v_limit_kmh > 0)) throw InputError("parameters", "cn_v_limit_kmh", "must be > 0");
        if (!(tlm.cn_a >= 0)) throw InputError("parameters", "cn_a", "must be >= 0");
    }
    if (cs_start_soc && (*cs_start_soc <= 0 || *cs_start_soc >= 1))
        throw InputError("parameters", "cs_start_soc", "must lie in (0, 1)");
    for (const int n : {tlm.candidates, ecms.candidates})
        if (n < 2 || n > max_candidates)
            throw InputError("parameters", "candidates", "must be in [2, " + std::to_string(max_candidates) +
                                                            "] (got " + std::to_string(n) + ")");
    if (architecture != Architecture::parallel && architecture != Architecture::series && architecture != Architecture::bas)
        throw InputError("parameters", "architecture", "must be parallel, series or bas");
}

StrategyParams StrategyParams::load(const std::filesystem::path& path) {
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-strategy", 1);
    StrategyParams p;
    p.kind = strategy_kind(r.choice("strategy", {"tlm-tot", "tlm-rec", "tlst", "ecms", "aecms"}));
    p.tlm.basis = p.kind == StrategyKind::tlm_rec ? LossBasis::recoverable : LossBasis::total;
    if (p.kind == StrategyKind::aecms) p.ecms = adaptive_ecms_defaults();
    // the architecture whose laws these parameters steer
    const auto architecture = r.choice("architecture", {"parallel", "series", "bas"});
    p.architecture = architecture == "series" ? Architecture::series
                     : architecture == "bas"  ? Architecture::bas
                                              : Architecture::parallel;
    auto q = r.object("parameters");
    if (q.has("cs_start_soc")) p.cs_start_soc = q.in_range("cs_start_soc", parameter_range(p.kind, "cs_start_soc"));
    // The BAS's noise parameters may be left out: files written before the term keep its defaults (c6 = 0: off).
    const auto optional = [](const std::string& n) { return n == "c6" || n.rfind("cn_", 0) == 0; };
    for (const auto& n : p.names())
        if (n != "cs_start_soc" && (!optional(n) || q.has(n))) p.set(n, q.in_range(n, parameter_range(p.kind, n)));
    if (is_tlm(p.kind) || is_ecms(p.kind)) {
        if (q.has("candidates")) p.tlm.candidates = p.ecms.candidates = q.integer_in("candidates", 2, max_candidates);
    }
    p.source = path.string();
    q.finish();
    if (r.has("charge_depleting"))
        p.hybrid_depleting = r.choice("charge_depleting", {"electric", "hybrid"}) == "hybrid";
    if (r.has("target")) (void)r.text("target");  // what it was calibrated for: free text kept with it
    if (r.has("vehicle")) (void)r.text("vehicle");
    if (r.has("cycle")) (void)r.text("cycle");
    r.finish();
    try {
        p.check();
    } catch (const InputError& e) {
        throw InputError(path.string(), "parameters", e.what());
    }
    return p;
}

void StrategyParams::save(const std::filesystem::path& path) const {
    nlohmann::ordered_json j;
    j["format"] = "hevcpp-strategy";
    j["format_version"] = 1;
    j["strategy"] = to_string(kind);
    j["architecture"] = to_string(architecture);
    if (cs_start_soc) j["charge_depleting"] = hybrid_depleting ? "hybrid" : "electric";
    auto& q = j["parameters"];
    for (const auto& n : names()) q[n] = get(n);
    if (is_tlm(kind)) q["candidates"] = tlm.candidates;
    if (is_ecms(kind)) q["candidates"] = ecms.candidates;
    const auto tmp = std::filesystem::path(path.string() + ".tmp");
    {
        std::ofstream out(tmp);
        if (!out) throw InputError(path.string(), "parameters", "cannot write " + tmp.string());
        out << j.dump(2) << "\n";
        if (!out) throw InputError(path.string(), "parameters", "cannot write " + tmp.string());
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) throw InputError(path.string(), "parameters", "cannot write: " + ec.message());
}

namespace {
template <class TlmLaw, class TlstLaw, class EcmsLaw>
struct LawClasses {
    using Tlm = TlmLaw;
    using Tlst = TlstLaw;
    using Ecms = EcmsLaw;
};
/// Each topology's charge-sustaining laws: the same strategies over its own physics.
template <class Topology>
struct SustainingLaws;
template <>
struct SustainingLaws<P2Topology> : LawClasses<TlmParallel, TlstParallel, EcmsParallel> {};
template <>
struct SustainingLaws<SeriesTopology> : LawClasses<TlmSeries, TlstSeries, EcmsSeries> {};
template <>
struct SustainingLaws<BasTopology> : LawClasses<TlmBas, TlstBas, EcmsBas> {};

template <class Topology>
std::unique_ptr<HybridLaw<Topology>> sustaining_law(const StrategyParams& p, const HybridProblem<Topology>& problem,
                                                    double target) {
    using Laws = SustainingLaws<Topology>;
    switch (p.kind) {
        case StrategyKind::tlm_tot:
        case StrategyKind::tlm_rec: return std::make_unique<typename Laws::Tlm>(p.tlm);
        case StrategyKind::tlst: return std::make_unique<typename Laws::Tlst>(p.tlst, problem, target);
        case StrategyKind::ecms:
        case StrategyKind::aecms: return std::make_unique<typename Laws::Ecms>(p.ecms, problem, target);
    }
    throw InputError("strategy", "kind", "unknown");
}

/// Refuses parameters that the car would silently ignore: SOC_CS,start steers only a plug-in.
template <class Problem>
void check_fits_car(const StrategyParams& p, const Problem& problem) {
    if (p.cs_start_soc && !problem.car().plug_in)
        throw InputError(p.source.empty() ? std::string("parameters") : p.source, "parameters.cs_start_soc",
                         "is for plug-in hybrids only and the vehicle " + name_of(problem.car()) +
                             " is not one (remove the key)");
}
}  // namespace

template <class Topology>
std::unique_ptr<HybridLaw<Topology>> make_law(const StrategyParams& p, const HybridProblem<Topology>& problem) {
    using Law = HybridLaw<Topology>;
    p.check();
    check_fits_car(p, problem);
    const Architecture architecture = architecture_of(problem.car());
    if (p.architecture != architecture)
        throw InputError("parameters", "architecture",
                         "these parameters steer a " + to_string(p.architecture) + " hybrid, the vehicle is " +
                             to_string(architecture));
    if (p.cs_start_soc && problem.car().plug_in)
        return std::make_unique<BasicChargeDepleting<Law>>(
            *p.cs_start_soc, sustaining_law(p, problem, *p.cs_start_soc),
            p.hybrid_depleting ? sustaining_law(p, problem, problem.soc_target()) : nullptr);
    return sustaining_law(p, problem, problem.soc_target());
}

template <class Topology>
Evaluation evaluate_strategy(const HybridProblem<Topology>& problem, const StrategyParams& params) {
    auto law = make_law(params, problem);
    return problem.evaluate_law(*law);
}

template <class Topology>
Result simulate_strategy(const HybridProblem<Topology>& problem, const StrategyParams& params, History& history,
                         Evaluation* evaluation) {
    auto law = make_law(params, problem);
    return problem.simulate_law(*law, history, evaluation);
}

// The strategies on each topology.
#define HEV_STRATEGIES_FOR(T)                                                                                     \
    template StrategyParams StrategyParams::defaults(StrategyKind, const HybridProblem<T>&);                      \
    template std::unique_ptr<HybridLaw<T>> make_law(const StrategyParams&, const HybridProblem<T>&);              \
    template Evaluation evaluate_strategy(const HybridProblem<T>&, const StrategyParams&);                        \
    template Result simulate_strategy(const HybridProblem<T>&, const StrategyParams&, History&, Evaluation*);
HEV_STRATEGIES_FOR(P2Topology)
HEV_STRATEGIES_FOR(SeriesTopology)
HEV_STRATEGIES_FOR(BasTopology)
#undef HEV_STRATEGIES_FOR

}  // namespace hev
