#pragma once
// The real-time strategies on the BAS mild hybrid: TLM (Eq. 3.17a), TLST (Eq. 3.26–3.28) and
// (A-)ECMS over the belt machine's power, as on the parallel hybrid (tlm.hpp, tlst.hpp, ecms.hpp)
// with the BAS's own candidates: the machine idle (always allowed) and `candidates` powers over
// the step's bounds. The machine turns with the engine, so no candidate is electric-only and the
// engine's losses are always counted. TLM adds the combustion-noise term c6·P_CN,l (Eq. 4.9–4.11,
// TlmParams) from the candidates' ΔCN.
#include "hev/powertrains/bas.hpp"
#include "hev/strategies/candidates.hpp"
#include "hev/strategies/ecms.hpp"
#include "hev/strategies/plugin.hpp"
#include "hev/strategies/tlm.hpp"
#include "hev/strategies/tlst.hpp"

namespace hev {

/// The candidate of least score at a traction step: the machine idle first, then `count` powers
/// evenly over the step's bounds (the first on a tie).
template <class Score>
double least(const BasProblem& problem, const BasNow& now, int count, const Score& score) {
    const auto& s = problem.demand()[static_cast<std::size_t>(now.k)];
    return detail::least_candidate(std::clamp(0.0, s.lo, s.hi), s.lo, (s.hi - s.lo) / (count - 1), count, score);
}

class TlmBas final : public BasLaw {
public:
    explicit TlmBas(const TlmParams& params);
    double control(const BasProblem& problem, const BasNow& now) override;
    /// The weighted loss of one candidate (Eq. 3.17a with c6·P_CN,l of Eq. 4.9, the quantity TLM minimizes).
    double loss(const BasProblem& problem, const BasNow& now, const BasCandidate& c) const;
    /// P_CN,l of one candidate (Eq. 4.10–4.11) [W]; 0 where the engine does not fire.
    double noise_loss(const BasProblem& problem, const BasNow& now, const BasCandidate& c) const;

private:
    TlmParams p_;
};

class TlstBas final : public BasLaw {
public:
    /// `soc_target`: SOC_target of Eq. 3.28. Eq. 3.26's electric-only threshold does not apply
    /// (the engine always turns): c1 is unused.
    TlstBas(const TlstParams& params, const BasProblem& problem, double soc_target);
    double control(const BasProblem& problem, const BasNow& now) override;

private:
    TlstParams p_;
    double soc_target_, kinetic_soc_;
};

class EcmsBas final : public BasLaw {
public:
    EcmsBas(const EcmsParams& params, const BasProblem& problem, double soc_target);
    double control(const BasProblem& problem, const BasNow& now) override;

private:
    EcmsParams params_;
    EquivalenceFactor factor_;
    double per_joule_;
};

}  // namespace hev
