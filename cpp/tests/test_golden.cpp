// Golden-section search: known minima, the bounds, the iteration cap, NaN and bad input.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "hev/errors.hpp"
#include "hev/optim/golden.hpp"

using namespace hev;
using optim::golden_section;

namespace {
constexpr int initial_evaluations = 4;  // two interior points and both bounds
}

TEST_CASE("known minima to within the tolerance") {
    const optim::GoldenSettings s{1e-4, 40};
    const auto q = golden_section([](double x) { return (x - 1.234) * (x - 1.234) + 2; }, 0, 5, s);
    CHECK(q.converged);
    CHECK(std::abs(q.x - 1.234) <= s.tolerance);
    CHECK(q.value == doctest::Approx(2));

    const auto v = golden_section([](double x) { return std::abs(x - 0.3); }, -1, 1, s);
    CHECK(std::abs(v.x - 0.3) <= s.tolerance);

    const auto c = golden_section([](double x) { return std::cos(x); }, 2, 4, s);
    CHECK(std::abs(c.x - std::numbers::pi) <= s.tolerance);
    CHECK(c.value == doctest::Approx(-1));
}

TEST_CASE("a monotone function returns the bound itself") {
    CHECK(golden_section([](double x) { return x; }, -2, 3).x == -2);
    CHECK(golden_section([](double x) { return -std::exp(x); }, -2, 3).x == 3);
    const auto same = golden_section([](double x) { return x * x; }, 1.5, 1.5);
    CHECK(same.x == 1.5);
    CHECK(same.evaluations == 1);
    CHECK(same.converged);
}

TEST_CASE("the iteration cap holds and one evaluation is added per iteration") {
    int calls = 0;
    auto f = [&](double x) {
        ++calls;
        return (x - 1.234) * (x - 1.234);
    };
    const auto capped = golden_section(f, 0, 5, {1e-4, 5});
    CHECK(capped.iterations == 5);
    CHECK_FALSE(capped.converged);
    CHECK(capped.evaluations == capped.iterations + initial_evaluations);
    CHECK(calls == capped.evaluations);

    calls = 0;
    const auto full = golden_section(f, 0, 5, {1e-4, 40});
    // The bracket shrinks by 0.618 per iteration: 5·0.618^n ≤ 1e-4 first at n = 23.
    CHECK(full.iterations == 23);
    CHECK(full.evaluations == full.iterations + initial_evaluations);
    CHECK(calls == full.evaluations);
}

TEST_CASE("NaN counts as +inf: never chosen, never an endless loop") {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const auto r = golden_section([&](double x) { return x > 2 ? nan : (x - 1) * (x - 1); }, 0, 5);
    CHECK(std::abs(r.x - 1) <= 1e-4);
    CHECK_FALSE(std::isnan(r.value));

    const auto all = golden_section([&](double) { return nan; }, 0, 5, {1e-4, 10});
    CHECK(all.iterations <= 10);
    CHECK(std::isinf(all.value));
}

TEST_CASE("what f throws propagates") {
    CHECK_THROWS_AS(golden_section([](double) -> double { throw std::runtime_error("boom"); }, 0, 1),
                    std::runtime_error);
}

TEST_CASE("bad bounds and settings name the field and the rule") {
    auto f = [](double x) { return x * x; };
    const double inf = std::numeric_limits<double>::infinity();
    CHECK_THROWS_WITH_AS(golden_section(f, 2, 1), "golden_section: lower: must be <= upper", InputError);
    CHECK_THROWS_WITH_AS(golden_section(f, -inf, 1), "golden_section: lower: must be finite", InputError);
    CHECK_THROWS_WITH_AS(golden_section(f, 0, std::nan("")), "golden_section: upper: must be finite", InputError);
    CHECK_THROWS_WITH_AS(golden_section(f, -1e308, 1e308), doctest::Contains("upper - lower must be finite"),
                         InputError);
    CHECK_THROWS_WITH_AS(golden_section(f, 0, 1, {0.0, 40}), "golden_section: tolerance: must be > 0", InputError);
    CHECK_THROWS_WITH_AS(golden_section(f, 0, 1, {1e-4, 0}), "golden_section: max_iterations: must be >= 1",
                         InputError);
}
