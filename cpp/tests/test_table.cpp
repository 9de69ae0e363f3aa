// Gridded tables: hand-computed interpolation, edge policies, and bad axes.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include "hev/errors.hpp"
#include "hev/table.hpp"

using namespace hev;

TEST_CASE("1-D interpolation on uniform and non-uniform axes") {
    Table1D u(Axis({0, 1, 2, 3}), {0, 10, 20, 40});
    CHECK(u.axis().uniform());
    CHECK(u(2.5) == doctest::Approx(30));
    CHECK(u(0.25) == doctest::Approx(2.5));
    Table1D nu(Axis({0, 1, 4}), {0, 10, 40});
    CHECK_FALSE(nu.axis().uniform());
    CHECK(nu(2.5) == doctest::Approx(25));
    CHECK(nu(1.0) == doctest::Approx(10));
}

TEST_CASE("out-of-range policies are explicit") {
    Table1D t(Axis({0, 1, 2}), {0, 1, 4});
    CHECK(t(-1, OutOfRange::clamp) == doctest::Approx(0));
    CHECK(t(3, OutOfRange::clamp) == doctest::Approx(4));
    CHECK(t(-1, OutOfRange::linear) == doctest::Approx(-1));
    CHECK(t(3, OutOfRange::linear) == doctest::Approx(7));
    CHECK(t.axis().contains(2.0));
    CHECK_FALSE(t.axis().contains(2.0001));
}

TEST_CASE("locating a huge or NaN argument stays inside the table") {
    Axis a({0, 1, 2});
    const auto p = a.locate(1e300, OutOfRange::clamp);
    CHECK(p.i == 1);
    CHECK(p.w == 1.0);
    const auto q = a.locate(-1e300, OutOfRange::clamp);
    CHECK(q.i == 0);
    CHECK(q.w == 0.0);
}

TEST_CASE("locate_near is locate, bit for bit, wherever x and the hint lie") {
    const Axis uniform({-2.0, -0.5, 1.0, 2.5, 4.0}), irregular({0.0, 0.3, 1.0, 4.0});
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (const Axis* a : {&uniform, &irregular})
        for (OutOfRange policy : {OutOfRange::clamp, OutOfRange::linear})
            for (double x : {-1e300, -3.0, -2.0, -1.7, -0.5, 0.0, 0.29, 0.3, 0.999, 2.5, 3.99, 4.0, 4.5, 1e300, nan})
                for (int near = 0; near <= a->size() - 2; ++near) {
                    const AxisPos p = a->locate(x, policy), q = a->locate_near(x, policy, near);
                    CHECK(p.i == q.i);
                    if (std::isnan(p.w)) CHECK(std::isnan(q.w));
                    else CHECK(p.w == q.w);
                }
}

TEST_CASE("2-D bilinear interpolation matches the hand value") {
    // f(x, y) = 2x + 3y + xy is reproduced exactly at nodes; bilinear is exact for it.
    std::vector<double> v;
    for (double x : {0.0, 1.0, 2.0})
        for (double y : {0.0, 2.0, 4.0, 6.0}) v.push_back(2 * x + 3 * y + x * y);
    Table2D t(Axis({0, 1, 2}), Axis({0, 2, 4, 6}), v);
    CHECK(t(1.5, 3.0) == doctest::Approx(2 * 1.5 + 3 * 3 + 1.5 * 3));
    CHECK(t(0.2, 5.5) == doctest::Approx(2 * 0.2 + 3 * 5.5 + 0.2 * 5.5));
}

TEST_CASE("3-D trilinear interpolation matches the hand value") {
    std::vector<double> v;
    for (double x : {0.0, 1.0})
        for (double y : {0.0, 1.0, 2.0})
            for (double z : {0.0, 10.0}) v.push_back(x + 10 * y + 100 * z);
    Table3D t(Axis({0, 1}), Axis({0, 1, 2}), Axis({0, 10}), v);
    CHECK(t(0.5, 1.5, 2.5) == doctest::Approx(0.5 + 15 + 250));
}

TEST_CASE("bad axes and values are rejected with the rule") {
    CHECK_THROWS_WITH_AS(Axis({0, 2, 1}, "speed"), doctest::Contains("strictly increasing"), InputError);
    CHECK_THROWS_WITH_AS(Axis({0, 0}, "speed"), doctest::Contains("strictly increasing"), InputError);
    CHECK_THROWS_WITH_AS(Axis({1}, "speed"), doctest::Contains("at least 2"), InputError);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_WITH_AS(Axis({0, nan}, "speed"), doctest::Contains("finite"), InputError);
    CHECK_THROWS_WITH_AS(Table1D(Axis({0, 1}), {0, nan}, "fuel"), doctest::Contains("finite"), InputError);
    CHECK_THROWS_WITH_AS(Table2D(Axis({0, 1}), Axis({0, 1}), {1, 2, 3}, "fuel"), doctest::Contains("expected 4"),
                         InputError);
}

TEST_CASE("NaN, infinite and huge arguments locate within the table") {
    const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
    const Axis uniform({0, 1, 2, 3}), irregular({0, 1, 4, 9});
    for (const Axis* a : {&uniform, &irregular}) {
        for (double x : {nan, inf, -inf, 1e308, -1e308, 5e18, -5e18}) {
            for (auto policy : {OutOfRange::clamp, OutOfRange::linear}) {
                const AxisPos p = a->locate(x, policy);
                CHECK(p.i >= 0);
                CHECK(p.i <= a->size() - 2);
                const AxisPos q = a->locate_near(x, policy, 1);
                CHECK(q.i >= 0);
                CHECK(q.i <= a->size() - 2);
            }
        }
    }
    Table1D t(Axis({0, 1, 2, 3}), {0, 10, 20, 40});
    CHECK(std::isnan(t(nan)));  // a NaN in gives a NaN out, never a read outside the values
    CHECK(t(inf) == 40);
    CHECK(t(-1e308) == 0);
    Table2D m(Axis({0, 1}), Axis({0, 1, 2}), {0, 1, 2, 3, 4, 5});
    CHECK(m(1e308, -1e308) == 3);
}

TEST_CASE("copies of a table share its values and axes; its value range and uniform grid read back") {
    const Axis x({0.0, 1.0, 2.0}), y({10.0, 20.0});
    const Table2D t(x, y, {0.5, 0.25, 3.0, -1.0, 2.0, 0.75});
    const Table2D copy = t;
    CHECK(copy.values().data() == t.values().data());  // shared, not copied
    CHECK(copy.x().same_as(t.x()));
    CHECK(copy.x().points() == x.points());
    CHECK(!Axis({0.0, 1.0, 2.0}).same_as(x));  // equal points built apart: another axis
    CHECK(copy(1.5, 15.0) == t(1.5, 15.0));
    CHECK(t.min_value() == -1.0);
    CHECK(t.max_value() == 3.0);
    const Axis::Grid g = Axis({2.0, 2.5, 3.0, 3.5}).grid();
    CHECK(g.x0 == 2.0);
    CHECK(g.inv_step == 2.0);
    CHECK(g.last_cell == 2.0);
    Table1D one(x, {1.0, 2.0, 4.0});
    const Table1D kept = one;
    one = Table1D(y, {7.0, 8.0});  // a new table in the old one's place leaves the copy as it was
    CHECK(kept(1.5) == 3.0);
    CHECK(kept.values().size() == 3);
    CHECK(Table1D().values().empty());
}
