#pragma once
// The real-time strategies by name, their parameters as named numbers (for calibration and
// parameter files), and the law that runs them on a parallel- or series-hybrid problem.
//
//   tlm-tot, tlm-rec   TLM with total or recoverable engine losses (tlm.hpp)
//   tlst               total load switch thresholds (tlst.hpp)
//   ecms               ECMS with a constant equivalence factor (ecms.hpp)
//   aecms              adaptive ECMS (ecms.hpp)
//
// Plug-in cars add `cs_start_soc` (plugin.hpp); the charge-sustaining law then holds it.
// Parameters belong to one architecture (`architecture`, the parameter file's key of that name):
// the same names steer different laws (TLST: Eq. 3.26–3.28 or 3.30), so make_law refuses
// parameters of the other architecture. The functions over a problem are templates over its
// topology, instantiated for each in strategy.cpp.
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"
#include "hev/simulation.hpp"
#include "hev/strategies/ecms.hpp"
#include "hev/strategies/plugin.hpp"
#include "hev/strategies/tlm.hpp"
#include "hev/strategies/tlst.hpp"

namespace hev {

enum class StrategyKind { tlm_tot, tlm_rec, tlst, ecms, aecms };

std::string to_string(StrategyKind kind);
/// "tlm-tot", "tlm-rec", "tlst", "ecms", "aecms"; throws InputError naming `field` otherwise.
StrategyKind strategy_kind(const std::string& name, const std::string& field = "strategy");

struct StrategyParams {
    StrategyKind kind = StrategyKind::tlm_tot;
    Architecture architecture = Architecture::parallel;  ///< parallel or series: the laws these steer
    TlmParams tlm;
    TlstParams tlst;
    EcmsParams ecms;
    std::optional<double> cs_start_soc;  ///< plug-in: SOC_CS,start; none: charge sustaining from the start
    /// Plug-in, hybrid charge depleting: down to SOC_CS,start the same law with the same
    /// parameters aims at the trip's final target (the SOC floor) instead of driving electrically.
    bool hybrid_depleting = false;
    std::string source;  ///< the file `load` read them from (named in errors); empty when built in code

    /// Defaults for `kind` on `problem`, of its architecture (SOC knots around its target;
    /// plug-in: SOC_CS,start 0.05 above the battery's SOC floor), tuned to the topology (series:
    /// TLST thresholds of the bus's power, ECMS from the engine–generator's exchange rate).
    template <class Topology>
    static StrategyParams defaults(StrategyKind kind, const HybridProblem<Topology>& problem);
    /// The names of this strategy's parameters, in file order.
    std::vector<std::string> names() const;
    double get(const std::string& name) const;
    /// Throws InputError("parameters", name, …) for an unknown name or a non-finite value.
    void set(const std::string& name, double value);
    /// Throws InputError naming the parameter that breaks a rule (knot order, counts, …).
    void check() const;

    /// Reads an `hevcpp-strategy` file: every parameter of its strategy, no other key.
    static StrategyParams load(const std::filesystem::path& path);
    /// Writes one (atomically: a temporary file, then a rename).
    void save(const std::filesystem::path& path) const;
};

/// The law that runs `params` on `problem` (one per run: laws may carry state). Throws
/// InputError("parameters", "architecture", …) for parameters of the other architecture.
template <class Topology>
std::unique_ptr<HybridLaw<Topology>> make_law(const StrategyParams& params, const HybridProblem<Topology>& problem);

/// One run of a strategy over the problem's cycle.
template <class Topology>
Evaluation evaluate_strategy(const HybridProblem<Topology>& problem, const StrategyParams& params);
template <class Topology>
Result simulate_strategy(const HybridProblem<Topology>& problem, const StrategyParams& params, History& history,
                         Evaluation* evaluation = nullptr);

}  // namespace hev
