#pragma once
// Plug-in operation [4.1, Fig. 4.17], SPEC §6.4: charge depleting down to SOC_CS,start
// (a calibration parameter), then charge sustaining with a real-time strategy that holds
// SOC_CS,start. Charge depleting drives electrically (the engine runs only where a limit
// forces it), or, as an option, with its own hybrid strategy ("hybrid charge depleting").
// Once the SOC has reached SOC_CS,start the car stays in charge sustaining.
#include <memory>

#include "hev/powertrains/parallel.hpp"

namespace hev {

class ChargeDepleting final : public ParallelLaw {
public:
    /// `sustain`: the charge-sustaining law (its SOC target SOC_CS,start); `depleting`: the
    /// hybrid charge-depleting law, or null for electric driving.
    ChargeDepleting(double cs_start_soc, std::unique_ptr<ParallelLaw> sustain, std::unique_ptr<ParallelLaw> depleting = nullptr);
    double control(const ParallelProblem& problem, const ParallelNow& now) override;
    bool sustaining() const { return sustaining_; }

private:
    double cs_start_;
    std::unique_ptr<ParallelLaw> sustain_, depleting_;
    bool sustaining_ = false;
};

}  // namespace hev
