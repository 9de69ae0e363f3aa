#include "integrator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

namespace hev::detail {

namespace {

[[noreturn]] void fail(const std::string& call, int flag, const CvodeSession& s) {
    std::string code = "flag " + std::to_string(flag);
    if (call.starts_with("CVode")) {
        char* name = CVodeGetReturnFlagName(flag);
        if (name) code = std::string(name) + ", " + code;
        std::free(name);
    }
    std::string msg = "simulate_forward: " + call + " failed (" + code + ") in cycle step " + std::to_string(s.step);
    if (!s.last_message.empty()) msg += ": " + s.last_message;
    throw std::runtime_error(msg);
}

void check(int flag, const std::string& call, const CvodeSession& s) {
    if (flag < 0) fail(call, flag, s);
}

template <class T>
T* check_ptr(T* p, const char* call) {
    if (!p) throw std::runtime_error(std::string("simulate_forward: ") + call + " returned null");
    return p;
}

void store_message(int, const char* module, const char* function, char* msg, void* data) {
    static_cast<CvodeSession*>(data)->last_message =
        std::string(module ? module : "") + "::" + (function ? function : "") + ": " + (msg ? msg : "");
}

int right_hand_side(sunrealtype t, N_Vector y, N_Vector ydot, void* data) {
    auto& s = *static_cast<CvodeSession*>(data);
    try {
        double* dy = N_VGetArrayPointer(ydot);
        s.rhs(t, N_VGetArrayPointer(y), dy);
        const bool finite = std::all_of(dy, dy + s.size, [](double x) { return std::isfinite(x); });
        return finite ? 0 : 1;  // recoverable: CVODE retries with a smaller step
    } catch (...) {
        s.failure = std::current_exception();
        return -1;
    }
}

}  // namespace

SUNContext CvodeIntegrator::create_context() {
    SUNContext c = nullptr;
    const int flag = SUNContext_Create(nullptr, &c);
    if (flag != 0) fail("SUNContext_Create", flag, s_);
    return check_ptr(c, "SUNContext_Create");
}

CvodeIntegrator::CvodeIntegrator(CvodeSession& s, const ForwardOptions& o, std::span<const double> y0, std::span<const double> scale)
    : s_(s), ctx_(create_context()),
      y_(check_ptr(N_VNew_Serial(static_cast<sunindextype>(y0.size()), ctx_.get()), "N_VNew_Serial")),
      a_(check_ptr(SUNDenseMatrix(static_cast<sunindextype>(y0.size()), static_cast<sunindextype>(y0.size()),
                                  ctx_.get()),
                   "SUNDenseMatrix")),
      ls_(check_ptr(SUNLinSol_Dense(y_.get(), a_.get(), ctx_.get()), "SUNLinSol_Dense")),
      mem_(check_ptr(CVodeCreate(CV_BDF, ctx_.get()), "CVodeCreate")) {
    s_.size = static_cast<int>(y0.size());
    void* mem = mem_.get();
    std::copy(y0.begin(), y0.end(), N_VGetArrayPointer(y_.get()));
    check(CVodeSetErrHandlerFn(mem, store_message, &s_), "CVodeSetErrHandlerFn", s_);
    check(CVodeInit(mem, right_hand_side, 0.0, y_.get()), "CVodeInit", s_);
    check(CVodeSetUserData(mem, &s_), "CVodeSetUserData", s_);
    const Owned<N_Vector, FreeVector> atol(check_ptr(N_VClone(y_.get()), "N_VClone"));
    for (std::size_t i = 0; i < y0.size(); ++i) N_VGetArrayPointer(atol.get())[i] = o.absolute_tolerance * scale[i];
    check(CVodeSVtolerances(mem, o.relative_tolerance, atol.get()), "CVodeSVtolerances", s_);
    check(CVodeSetLinearSolver(mem, ls_.get(), a_.get()), "CVodeSetLinearSolver", s_);
    check(CVodeSetMaxStep(mem, o.max_step_s), "CVodeSetMaxStep", s_);
    check(CVodeSetMaxNumSteps(mem, o.max_steps_per_sample), "CVodeSetMaxNumSteps", s_);
}

void CvodeIntegrator::advance(double t1) {
    check(CVodeSetStopTime(mem_.get(), t1), "CVodeSetStopTime", s_);
    sunrealtype t = 0;
    const int flag = CVode(mem_.get(), t1, y_.get(), &t, CV_NORMAL);
    if (s_.failure) std::rethrow_exception(s_.failure);
    check(flag, "CVode", s_);
    long n = 0, f = 0;
    check(CVodeGetNumSteps(mem_.get(), &n), "CVodeGetNumSteps", s_);
    check(CVodeGetNumRhsEvals(mem_.get(), &f), "CVodeGetNumRhsEvals", s_);
    steps += n;
    rhs_evaluations += f;
}

void CvodeIntegrator::restart(double t0) { check(CVodeReInit(mem_.get(), t0, y_.get()), "CVodeReInit", s_); }

void set_tracking_errors(ForwardResult& r) {
    const auto& h = r.history;
    double sum = 0;
    r.max_speed_error_m_s = 0;
    for (std::size_t i = 0; i < h.time_s.size(); ++i) {
        const double err = h.target_speed_m_s[i] - h.speed_m_s[i];
        r.max_speed_error_m_s = std::max(r.max_speed_error_m_s, std::abs(err));
        sum += err * err;
    }
    r.rms_speed_error_m_s = std::sqrt(sum / static_cast<double>(h.time_s.size()));
}

void validate_forward_options(const ForwardOptions& o) {
    auto positive = [](double x) { return std::isfinite(x) && x > 0; };
    if (!positive(o.max_step_s)) throw std::invalid_argument("ForwardOptions: max_step_s must be > 0");
    if (!positive(o.standstill_speed_m_s))
        throw std::invalid_argument("ForwardOptions: standstill_speed_m_s must be > 0");
    if (!positive(o.max_brake_deceleration))
        throw std::invalid_argument("ForwardOptions: max_brake_deceleration must be > 0");
    if (o.max_steps_per_sample < 1) throw std::invalid_argument("ForwardOptions: max_steps_per_sample must be >= 1");
    if (o.fixed_pedals) {
        const auto& f = *o.fixed_pedals;
        if (!(f.accelerator >= 0 && f.accelerator <= 1 && f.brake >= 0 && f.brake <= 1))
            throw std::invalid_argument("ForwardOptions: fixed pedal positions must lie in [0, 1]");
    }
}

}  // namespace hev::detail
