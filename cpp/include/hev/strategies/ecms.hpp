#pragma once
// ECMS — equivalent consumption minimization (beyond the thesis; the field's reference
// real-time strategy). At each traction step the candidate with the least equivalent rate
//
//   ṁ_eq = w_1·ṁ_fuel + w_2·ṁ_NOx + s·P_chem/Q_HV
//
// wins, with w_1, w_2 the objective's weights (Eq. 3.16) and P_chem = V_oc·i the battery's
// chemical power (charging: negative, a credit). ECMS's factor is s with a weak feedback on the
// SOC error,
//
//   s(t) = s·(1 + g·(SOC_target − SOC)),   g = EcmsParams::soc_feedback = 3,
//
// s found by shooting on the final SOC (calibration.hpp). With s held constant the final SOC is
// not continuous in s in the full model: with a cold engine one on/off decision that flips at
// some s changes the engine's temperature, which changes the cost of running it at the next
// steps, so the same flip repeats over tens of steps (parallel-ci, cold NEDC: the final SOC jumps
// from 0.537 to 0.636 within 1e-8 of s = 2.938), and no s meets the target. The feedback pays
// for what such a flip did to the SOC later in the cycle, so that the final SOC moves little
// with each flip and the shot meets its target (within 0.001 on the cold NEDC of the parallel,
// series and BAS hybrids). A-ECMS needs no knowledge of the cycle: s follows the SOC error with a
// PI law,
//
//   s(t) = s0 + kp·(SOC* − SOC) + ki·∫(SOC* − SOC) dt,
//   SOC* = SOC_target − ε_reg,br·½·M·v²/E_batt   (the braking energy still to come, Eq. 3.28)
//
// with vehicle-level defaults. Candidates as in TLM (the series hybrid: engine off and
// `candidates` engine speeds over [idle, ω_max], each on its OOP).
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"

namespace hev {

struct EcmsParams {
    double s = 2.5;              ///< equivalence factor (ECMS), s0 (A-ECMS) [-]
    double kp = 0.0;             ///< A-ECMS proportional gain [1/unit SOC]
    double ki = 0.0;             ///< A-ECMS integral gain [1/(unit SOC·s)]
    int candidates = 51;
    double not_supplied_cost = 1.0;  ///< [g-equivalent/s per W short], as the objective's ΔE_req
    double regen_credit = 0.6;       ///< ε_reg,br of SOC* (A-ECMS)
    /// g of ECMS's feedback s·(1 + g·(SOC_target − SOC)) [1/unit SOC]: +3 % on s for 1 % SOC
    /// short. Not a calibrated parameter (the shot moves s alone); A-ECMS: 0, its PI law steers;
    /// plug-ins: 0, their SOC is meant to leave the target while they deplete.
    double soc_feedback = 3.0;
};

/// Defaults of A-ECMS (the same for every cycle).
EcmsParams adaptive_ecms_defaults();

/// The equivalence factor of ECMS (constant s) and A-ECMS (the PI law on SOC* above); one per
/// run, as it integrates the SOC error.
class EquivalenceFactor {
public:
    /// `mass_eq`, `battery_energy`: the car's M_eq [kg] and E_batt [J] for SOC*.
    EquivalenceFactor(const EcmsParams& params, double soc_target, double mass_eq, double battery_energy);
    /// The factor at step k (the integral advanced over the steps since the last call).
    double at(int k, double soc, double v, double dt);

private:
    double s_, kp_, ki_, feedback_, soc_target_, kinetic_soc_, integral_ = 0;
    int last_k_ = -1;
};

namespace detail {
/// Objective units per joule of battery chemical energy at s = 1: the objective's weights over
/// the heating values (Q_HV for fuel; for NOx Q_NOx = 220 MJ/kg, TLM's constant), so that one
/// factor serves the fuel and the NOx target.
double ecms_per_joule(const Objective& o, double q_hv);
/// ṁ_eq of one candidate, in the objective's units per second.
template <class Candidate>
double equivalent_rate(const Objective& obj, const EcmsParams& p, double s_eq, const Candidate& c) {
    return obj.fuel_weight * 1e3 * c.fuel + obj.nox_weight * 1e3 * c.nox + s_eq * c.p_chem + p.not_supplied_cost * c.not_supplied;
}
}  // namespace detail

class EcmsParallel final : public ParallelLaw {
public:
    /// `soc_target`: the SOC the PI law steers to (A-ECMS).
    EcmsParallel(const EcmsParams& params, const ParallelProblem& problem, double soc_target);
    double control(const ParallelProblem& problem, const ParallelNow& now) override;

private:
    EcmsParams params_;
    EquivalenceFactor factor_;
    double per_joule_;  ///< objective units per joule of battery chemical energy at s = 1
};

/// ECMS/A-ECMS for the series hybrid: the same equivalent rate and PI law (Eq. 3.28 with the
/// series car's M_eq and E_batt). Series defaults (StrategyParams::defaults) start s from the
/// pair's own exchange rate at its best point (fuel target: 1/ε_ICE&EM2,max) and scale A-ECMS's
/// gains with it. Along the OOP line the equivalent rate is nearly linear in the generator's
/// power, so the choice is close to bang-bang (off or full line power) and the final SOC of a
/// constant s jumps over a narrow band of s.
class EcmsSeries final : public SeriesLaw {
public:
    EcmsSeries(const EcmsParams& params, const SeriesProblem& problem, double soc_target);
    double control(const SeriesProblem& problem, const SeriesNow& now) override;

private:
    EcmsParams params_;
    EquivalenceFactor factor_;
    double per_joule_;
};

}  // namespace hev
