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
//
// Series hybrid (SPEC §6.3), on the bus's demand P_req,el (EM1 plus the auxiliaries):
//
//   generator off if P_req,el < c1                                                   (Eq. 3.30)
//   else P_gen,el = P_req,el + c3·(P(ε_ICE&EM2,max) − P_req,el) + c2·(SOC* − SOC)      (Eq. 3.30a)
//
// with P(ε_ICE&EM2,max) the electric power of the line's best system point (NOx target: of the
// line's highest P_EM2,el/ṁ_NOx, the minimum-BSNOx point, 3.30b) and SOC* of Eq. 3.28. The
// c2 term is an extension (the thesis' 3.30a has none): without it nothing steers the SOC
// once the engine runs. The pair runs on its optimal operating line at the speed whose
// electric power is P_gen,el (held within the line); P_gen,el ≤ 0 stops the engine.
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"

namespace hev {

struct TlstParams {
    double c1 = 6000.0;          ///< electric-only threshold [W]
    double c2 = 2.0e5;           ///< load shift per unit SOC error [W]
    double c3 = 0.0;             ///< pull towards the minimum-BSNOx power (Eq. 4.5); series: the best point (3.30a/b) [-]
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

class TlstSeries final : public SeriesLaw {
public:
    /// `soc_target`: SOC_target of Eq. 3.28. The best point is the NOx one when the objective
    /// weighs NOx only.
    TlstSeries(const TlstParams& params, const SeriesProblem& problem, double soc_target);
    double control(const SeriesProblem& problem, const SeriesNow& now) override;

private:
    TlstParams p_;
    double soc_target_, kinetic_soc_;
    double p_best_;  ///< P(ε_ICE&EM2,max) or the minimum-BSNOx point's electric power [W]
};

}  // namespace hev
