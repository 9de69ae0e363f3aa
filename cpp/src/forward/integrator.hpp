#pragma once
// CVODE plumbing shared by the forward modes: every SUNDIALS call checked (an error names the
// call, its flag, the cycle step and CVODE's own message), every object owned. Internal.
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

}  // namespace hev::detail
