#pragma once
// CVODE plumbing shared by the forward modes: every SUNDIALS call checked (an error names the
// call, its flag, the cycle step and CVODE's own message), every object owned. Internal.
#include <algorithm>
#include <array>
#include <exception>
#include <functional>
#include <memory>
#include <span>
#include <string>

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include "hev/forward/cvode.hpp"

namespace hev::detail {

/// What the right-hand side callback sees.
struct CvodeSession {
    std::function<void(double, const double*, double*)> rhs;  ///< dy/dt at (t, y)
    int size = 0;
    int step = 0;  ///< the cycle step being integrated (for messages)
    std::exception_ptr failure;
    std::string last_message;
};

struct FreeContext {
    void operator()(SUNContext c) const { SUNContext_Free(&c); }
};
struct FreeVector {
    void operator()(N_Vector v) const { N_VDestroy(v); }
};
struct FreeMatrix {
    void operator()(SUNMatrix m) const { SUNMatDestroy(m); }
};
struct FreeSolver {
    void operator()(SUNLinearSolver s) const { SUNLinSolFree(s); }
};
struct FreeCvode {
    void operator()(void* m) const { CVodeFree(&m); }
};
template <class P, class D>
using Owned = std::unique_ptr<std::remove_pointer_t<P>, D>;

/// CVODE (BDF, dense Newton) over `y0.size()` states with absolute tolerances
/// ForwardOptions::absolute_tolerance × `scale` per state. The SUNContext, state, matrix, solver
/// and CVODE memory are created in this order and freed in reverse, also when a call fails.
class CvodeIntegrator {
public:
    CvodeIntegrator(CvodeSession& s, const ForwardOptions& o, std::span<const double> y0,
                    std::span<const double> scale);
    /// CVodeReInit at t0 from the current state (a new smooth piece of the right-hand side).
    void restart(double t0);
    /// Integrates to t1 exactly (stop time), accumulating the solver statistics.
    void advance(double t1);
    const double* state() const { return N_VGetArrayPointer(y_.get()); }
    long steps = 0, rhs_evaluations = 0;

private:
    SUNContext create_context();
    CvodeSession& s_;
    Owned<SUNContext, FreeContext> ctx_;
    Owned<N_Vector, FreeVector> y_;
    Owned<SUNMatrix, FreeMatrix> a_;
    Owned<SUNLinearSolver, FreeSolver> ls_;
    Owned<void*, FreeCvode> mem_;
};

/// The checks every forward mode shares (std::invalid_argument naming the option).
void validate_forward_options(const ForwardOptions& o);

/// max and root mean square over the history's samples of v_target − v, into `r`.
void set_tracking_errors(ForwardResult& r);

/// The cycle loop of every forward mode: step k (of `steps`, each `dt` long) is prepared from the
/// state at t_k by `setup(k, y, previous)` (nullptr for the first), the instant recorded by
/// `sample(k, step, y)`, and CVODE restarted there (the trace's acceleration, gear or mode may
/// jump) and advanced to t_k+1 on `rates(step, t, y)`; the end of the last step is sampled too.
/// Returns the final state; the solver's counts go to `r`.
template <class Step, std::size_t N, class Rates, class Setup, class Sample>
std::array<double, N> integrate_cycle(const ForwardOptions& options, std::array<double, N> y,
                                      const std::array<double, N>& scale, int steps, double dt, Rates rates,
                                      Setup setup, Sample sample, ForwardResult& r) {
    Step step{};
    CvodeSession session;
    session.rhs = [&](double t, const double* state, double* dy) {
        std::array<double, N> v;
        std::copy_n(state, N, v.begin());
        const std::array<double, N> rate = rates(step, t, v);
        std::copy(rate.begin(), rate.end(), dy);
    };
    CvodeIntegrator cv(session, options, y, scale);
    for (int k = 0; k < steps; ++k) {
        const Step previous = step;
        step = setup(k, y, k > 0 ? &previous : nullptr);
        session.step = k;
        sample(k, step, y);
        if (k > 0) cv.restart(k * dt);
        cv.advance((k + 1) * dt);
        std::copy_n(cv.state(), N, y.begin());
    }
    sample(steps, step, y);
    r.internal_steps = cv.steps;
    r.rhs_evaluations = cv.rhs_evaluations;
    return y;
}

}  // namespace hev::detail
