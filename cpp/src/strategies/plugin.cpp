#include "hev/strategies/plugin.hpp"

#include "hev/errors.hpp"

namespace hev {

namespace {
/// Electric driving's control: the whole demand from the machine; the kernel's limits bring the engine in.
double electric(const ParallelProblem&, const ParallelNow& now) { return now.p_need; }
/// Engine off, unless the bus asks for more than the battery can give: the pair covers the
/// shortfall on its optimal operating line.
double electric(const SeriesProblem& problem, const SeriesNow& now) {
    const double short_w = now.p_bus - now.battery.discharge;
    return short_w > 0 ? problem.line_speed(short_w) : 0.0;
}
/// Electric driving is no BAS mode (the machine turns with the engine): the most assist the step allows.
double electric(const BasProblem& problem, const BasNow& now) { return problem.demand()[static_cast<std::size_t>(now.k)].hi; }
}  // namespace

template <class Law>
BasicChargeDepleting<Law>::BasicChargeDepleting(double cs_start_soc, std::unique_ptr<Law> sustain,
                                                std::unique_ptr<Law> depleting)
    : cs_start_(cs_start_soc), sustain_(std::move(sustain)), depleting_(std::move(depleting)) {
    if (!sustain_) throw InputError("parameters", "strategy", "charge depleting needs a charge-sustaining law");
}

template <class Law>
double BasicChargeDepleting<Law>::control(const Problem& problem, const Now& now) {
    if (!sustaining_ && now.soc <= cs_start_) sustaining_ = true;
    if (sustaining_) return sustain_->control(problem, now);
    return depleting_ ? depleting_->control(problem, now) : electric(problem, now);
}

template class BasicChargeDepleting<ParallelLaw>;
template class BasicChargeDepleting<SeriesLaw>;
template class BasicChargeDepleting<BasLaw>;

}  // namespace hev
