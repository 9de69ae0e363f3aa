// NLopt alternatives: known minima, bounds, bad settings, and the stop flag.
#include <doctest/doctest.h>

#include <cmath>

#include "hev/errors.hpp"
#include "hev/optim/nlopt.hpp"

using namespace hev;
using doctest::Approx;

namespace {
// Shifted sphere: minimum 0 at x_i = 0.1·i.
double sphere(std::span<const double> x) {
    double f = 0;
    for (std::size_t i = 0; i < x.size(); ++i) f += (x[i] - 0.1 * static_cast<double>(i)) * (x[i] - 0.1 * static_cast<double>(i));
    return f;
}
}  // namespace

TEST_CASE("local and global methods find the shifted sphere's minimum") {
    const std::vector<double> lo(8, -2.0), hi(8, 2.0), x0(8, 1.5);
    for (const char* a : {"LN_BOBYQA", "LN_COBYLA", "GN_CRS2_LM"}) {
        optim::NloptSettings s;
        s.algorithm = a;
        s.max_evaluations = 40000;
        const auto r = optim::nlopt_minimize(sphere, lo, hi, x0, s);
        INFO(a << " " << r.status);
        CHECK(r.best_fitness < 1e-4);
        CHECK(r.best[5] == Approx(0.5).epsilon(0.02));
        CHECK(r.evaluations > 0);
    }
}

TEST_CASE("the optimum on a bound is found and the bounds hold") {
    // Minimum of the sphere beyond the box: the answer sits on the upper bound 0.3.
    const std::vector<double> lo(6, -1.0), hi(6, 0.3), x0(6, 0.0);
    optim::NloptSettings s;
    const auto r = optim::nlopt_minimize(sphere, lo, hi, x0, s);
    for (std::size_t i = 0; i < 6; ++i) CHECK(r.best[i] <= 0.3 + 1e-12);
    CHECK(r.best[5] == Approx(0.3).epsilon(1e-6));
}

TEST_CASE("bad settings and a stop flag") {
    const std::vector<double> lo(3, -1.0), hi(3, 1.0), x0(3, 0.5);
    optim::NloptSettings s;
    s.algorithm = "LN_NOPE";
    CHECK_THROWS_WITH_AS(optim::nlopt_minimize(sphere, lo, hi, x0, s), doctest::Contains("unknown NLopt algorithm"),
                         InputError);
    s.algorithm = "LN_BOBYQA";
    s.max_evaluations = 0;
    CHECK_THROWS_AS(optim::nlopt_minimize(sphere, lo, hi, x0, s), InputError);
    s.max_evaluations = 100;
    CHECK_THROWS_AS(optim::nlopt_minimize(sphere, lo, std::vector<double>(2, 1.0), x0, s), InputError);
    std::atomic<bool> stop{true};
    const auto r = optim::nlopt_minimize(sphere, lo, hi, x0, s, &stop);
    CHECK(r.status == "interrupted");
    CHECK(r.best.size() == 3);
}
