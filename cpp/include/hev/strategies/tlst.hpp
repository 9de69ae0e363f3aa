#pragma once
// TLST — total load switch thresholds [3.2.4], SPEC §6.3, parallel hybrid:
//
//   electric only if P_req,cs < c1                                                 (Eq. 3.26)
//   else P_ICE = P_req,cs + P_inertia − c2·(SOC − SOC*_target)                       (Eq. 3.27)
//        SOC*_target = (E_batt·SOC_target − ε_reg,br·½·M·v²)/E_batt, ε_reg,br = 0.6   (Eq. 3.28)
//        + c3·(P_ICE,BSNOx,min − P_req,cs) for NOx targets                            (Eq. 4.5)
//
// P_req,cs + P_inertia is the power the gearbox input asks for at the machine's shaft (the
// kernel adds the engine's own inertia). A positive load shift stops at the engine's optimal
// operating line (the power of its best efficiency at that speed), or at the demand where that
// lies above the line.
#include "hev/powertrains/parallel.hpp"

namespace hev {

struct TlstParams {
    double c1 = 6000.0;          ///< electric-only threshold [W]
    double c2 = 2.0e5;           ///< load shift per unit SOC error [W]
    double c3 = 0.0;             ///< pull towards the minimum-BSNOx power (Eq. 4.5) [-]
    double regen_credit = 0.6;   ///< ε_reg,br of Eq. 3.28
};

class TlstParallel final : public ParallelLaw {
public:
    /// `soc_target`: SOC_target of Eq. 3.28.
    TlstParallel(const TlstParams& params, const ParallelProblem& problem, double soc_target);
    double control(const ParallelProblem& problem, const ParallelNow& now) override;

private:
    TlstParams p_;
    double soc_target_, kinetic_soc_;  ///< ε·½·M/E_batt: SOC per (m/s)² that braking returns
};

}  // namespace hev
