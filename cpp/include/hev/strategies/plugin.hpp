#pragma once
// Plug-in operation [4.1, Fig. 4.17], SPEC §6.4: charge depleting down to SOC_CS,start
// (a calibration parameter), then charge sustaining with a real-time strategy that holds
// SOC_CS,start. Charge depleting drives electrically (the engine runs only where a limit
// forces it), or, as an option, with its own hybrid strategy ("hybrid charge depleting").
// Once the SOC has reached SOC_CS,start the car stays in charge sustaining.
//
// One template for both architectures. Electric driving: the parallel hybrid asks the machine
// for the whole demand (the kernel's limits bring the engine in); the series hybrid keeps the
// engine off unless the bus asks for more than the battery can give, and then runs the
// engine–generator on its optimal operating line for that shortfall.
#include <memory>

#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"

namespace hev {

template <class Law>
struct LawTraits;
template <>
struct LawTraits<ParallelLaw> {
    using Problem = ParallelProblem;
    using Now = ParallelNow;
};
template <>
struct LawTraits<SeriesLaw> {
    using Problem = SeriesProblem;
    using Now = SeriesNow;
};
template <>
struct LawTraits<BasLaw> {
    using Problem = BasProblem;
    using Now = BasNow;
};

template <class Law>
class BasicChargeDepleting final : public Law {
public:
    using Problem = typename LawTraits<Law>::Problem;
    using Now = typename LawTraits<Law>::Now;
    /// `sustain`: the charge-sustaining law (its SOC target SOC_CS,start); `depleting`: the
    /// hybrid charge-depleting law, or null for electric driving.
    BasicChargeDepleting(double cs_start_soc, std::unique_ptr<Law> sustain, std::unique_ptr<Law> depleting = nullptr);
    double control(const Problem& problem, const Now& now) override;
    bool sustaining() const { return sustaining_; }

private:
    double cs_start_;
    std::unique_ptr<Law> sustain_, depleting_;
    bool sustaining_ = false;
};

using ChargeDepleting = BasicChargeDepleting<ParallelLaw>;
using SeriesChargeDepleting = BasicChargeDepleting<SeriesLaw>;
extern template class BasicChargeDepleting<ParallelLaw>;
extern template class BasicChargeDepleting<SeriesLaw>;
extern template class BasicChargeDepleting<BasLaw>;

}  // namespace hev
