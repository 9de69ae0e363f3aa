#pragma once
// TLM — total losses minimization [3.2.3], SPEC §6.2. At each traction step the candidate
// control with the least weighted sum of losses wins:
//
//   PHEV (Eq. 3.17a): c1·P_ICE,l + c2·P_T(ICE),l + c3·P_EM&Batt,l + c4·P_SOC,l + c5·P_NOx,l
//
//   P_ICE,l   TOT: Q_HV·ṁ_fuel − P_ICE (3.18a);  REC: ε_max(ω)·Q_HV·ṁ_fuel − P_ICE (3.18b)
//   P_T,l     ((θ_warm − θ)/(θ_warm − θ_cold))²·P_batt, θ within [θ_cold, θ_warm] (3.20)
//   P_EM&Batt,l  the machine's loss |P_el − P_EM| plus the battery's V_oc·i − V·i (3.19; the
//             battery term carries the auxiliaries' current too, the same for every candidate)
//   P_SOC,l   C_SOC(SOC)·|P_batt − P_shift(SOC)| (SocCost: the SPEC's form of the missing 3.21)
//   P_NOx,l   TOT: Q_NOx·ṁ_NOx − P_ICE (3.22a);  REC: ε_NOx,max(ω)·Q_NOx·ṁ_NOx − P_ICE (3.22b),
//             ε_NOx,max(ω) the best P_ICE/(Q_NOx,ref·ṁ_NOx) at ω (recoverable_nox_price)
//
// with engine-off candidates free of engine and NOx losses. Candidates: `candidates` machine
// powers spread evenly over the step's bounds, plus electric-only (always). Power the
// powertrain cannot give costs `not_supplied_cost` per watt, so a candidate that falls short
// never wins over one that does not.
//
//   SHEV (Eq. 3.17b): c1·P_ICE&EM2,l + c2·P_T(ICE),l + c3·P_Batt,l + c4·P_SOC,l + c5·P_NOx&EM2,l
//
//   P_ICE&EM2,l  TOT: Q_HV·ṁ_fuel − P_EM2,el − (I_ICE + I_EM2)·ω·dω/dt (3.23a); REC: the
//             line's ε_ICE&EM2,max·Q_HV·ṁ_fuel − … (3.23b; the best P_EM2,el/(Q_HV·ṁ) of the
//             OOP cube's line, i.e. best_point().system_efficiency for a fuel cube)
//   P_Batt,l  |P_chem − P_batt| (3.24)
//   P_NOx&EM2,l  TOT: Q_NOx·ṁ_NOx − P_EM2,el − inertia power (3.25a); REC: ε_NOx&EM2,max·Q_NOx·ṁ_NOx
//             − … (3.25b), ε_NOx&EM2,max the line's best P_EM2,el/(Q_NOx,ref·ṁ_NOx)
//   P_T,l, P_SOC,l as above, with P_batt the bus's battery power
//
// The inertia power is what the kernel charges, the shaft's energy change over the step: it is
// stored, not lost. Candidates: engine off (always) and `candidates` speeds spread evenly over
// [idle, ω_max], each on its OOP.
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"

namespace hev {

/// The fictitious SOC loss of TLM (SPEC §6.2, thesis Fig. 3.20): zero between the `low` and
/// `high` knots; below `low` the weight C_SOC rises linearly to 1 at `bottom` (and on beyond it)
/// and the preferred battery power P_shift falls linearly to `shift_bottom_w` (< 0: charge),
/// above `high` they rise to 1 and `shift_top_w` (> 0: discharge) at `top`.
struct SocCost {
    double bottom = 0.50, low = 0.58, high = 0.62, top = 0.70;  ///< SOC knots, strictly increasing
    double shift_bottom_w = -15000, shift_top_w = 15000;         ///< P_shift at the outer knots [W]

    /// Knots spread around `target` by the defaults' distances.
    static SocCost around(double target);
    double weight(double soc) const;      ///< C_SOC
    double shift(double soc) const;       ///< P_shift [W]
    double loss(double soc, double p_batt) const { return weight(soc) * std::abs(p_batt - shift(soc)); }
    /// Throws InputError("parameters", knot, …) unless bottom < low < high < top.
    void check() const;
};

enum class LossBasis { total, recoverable };  ///< TOT (Eq. 3.18a) or REC (Eq. 3.18b)

/// Q_NOx,ref: the NOx heating value in which the map's NOx efficiency ε_NOx = P/(Q_NOx·ṁ_NOx) is
/// stated, the thesis' 220 MJ/kg (TlmParams' default Q_NOx).
inline constexpr double q_nox_reference = 220e6;

/// REC's price of NOx, ε_NOx,max·Q_NOx [J/kg] (Eq. 3.22b/3.25b): the best P/ṁ_NOx scaled by the
/// calibrated Q_NOx over Q_NOx,ref. ε_NOx,max is a property of the map (stated in Q_NOx,ref);
/// with Q_NOx one constant in both factors it would cancel, and REC could not price the battery's
/// energy in NOx as TOT does. At Q_NOx = Q_NOx,ref the price is the best P/ṁ_NOx itself.
inline double recoverable_nox_price(double best_power_per_nox, double q_nox) {
    return best_power_per_nox * (q_nox / q_nox_reference);
}

struct TlmParams {
    LossBasis basis = LossBasis::total;
    double c1 = 1.0;            ///< engine losses
    double c2 = 0.0;            ///< engine thermal term (cold starts)
    double c3 = 1.0;            ///< machine and battery losses
    double c4 = 1.0;            ///< SOC term
    double c5 = 0.0;            ///< NOx losses
    double q_nox = q_nox_reference;  ///< Q_NOx [J/kg]
    /// The BAS's combustion-noise term c6·P_CN,l (Eq. 4.9–4.11; read by TlmBas only):
    /// P_CN = b·(1 − v/v_limit)^a·10^(0.1·(ΔCN − ΔCN_target)) where the engine fires below
    /// v_limit, 0 above it and 0 where the number before b, (1 − v/v_limit)^a·10^(…), is below
    /// c6/b (Eq. 4.9's threshold, b's value taken in W). The target is a ΔCN, in dB above
    /// the noise map's reference level (idle speed, zero torque), as the history's ΔCN.
    double c6 = 0.0;            ///< noise term weight (0: the TLM without it)
    double cn_target_db = 0.0;  ///< ΔCN_target [dB]
    double cn_b_w = 1000.0;     ///< b [W]: the noise term's power at the target
    double cn_a = 3.0;          ///< a: the exponent of the speed weight
    double cn_v_limit_kmh = 50.0;  ///< v_limit [km/h]: no noise term at or above it
    SocCost soc;
    int candidates = 51;        ///< controls over the step's range (≥ 2), plus electric-only
    double not_supplied_cost = 100.0;  ///< per watt short
};

/// TLM for the parallel hybrid (Eq. 3.17a). Stateless: one object may serve many runs.
class TlmParallel final : public ParallelLaw {
public:
    explicit TlmParallel(const TlmParams& params);
    double control(const ParallelProblem& problem, const ParallelNow& now) override;
    /// The weighted loss of one candidate (the quantity TLM minimizes).
    double loss(const ParallelProblem& problem, const ParallelNow& now, const ParallelCandidate& c) const;

private:
    TlmParams p_;
};

/// TLM for the series hybrid (Eq. 3.17b). Stateless: one object may serve many runs.
class TlmSeries final : public SeriesLaw {
public:
    explicit TlmSeries(const TlmParams& params);
    double control(const SeriesProblem& problem, const SeriesNow& now) override;
    /// The weighted loss of one candidate (the quantity TLM minimizes).
    double loss(const SeriesProblem& problem, const SeriesNow& now, const SeriesCandidate& c) const;

private:
    TlmParams p_;
};

}  // namespace hev
