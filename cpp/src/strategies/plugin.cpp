#include "hev/strategies/plugin.hpp"

#include "hev/errors.hpp"

namespace hev {

ChargeDepleting::ChargeDepleting(double cs_start_soc, std::unique_ptr<ParallelLaw> sustain,
                                 std::unique_ptr<ParallelLaw> depleting)
    : cs_start_(cs_start_soc), sustain_(std::move(sustain)), depleting_(std::move(depleting)) {
    if (!sustain_) throw InputError("parameters", "strategy", "charge depleting needs a charge-sustaining law");
}

double ChargeDepleting::control(const ParallelProblem& problem, const ParallelNow& now) {
    if (!sustaining_ && now.soc <= cs_start_) sustaining_ = true;
    if (sustaining_) return sustain_->control(problem, now);
    return depleting_ ? depleting_->control(problem, now) : now.p_need;  // electric; limits bring the engine in
}

}  // namespace hev
