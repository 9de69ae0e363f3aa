#include "hev/table.hpp"

#include <algorithm>
#include <cmath>

#include "hev/errors.hpp"

namespace hev {

namespace {
void check_values(const std::vector<double>& v, std::size_t expected, const std::string& what) {
    if (v.size() != expected)
        throw InputError(what, "values", "expected " + std::to_string(expected) + " values, got " +
                                             std::to_string(v.size()));
    for (std::size_t i = 0; i < v.size(); ++i)
        if (!std::isfinite(v[i]))
            throw InputError(what, "values[" + std::to_string(i) + "]", "must be finite");
}
}  // namespace

Axis::Axis(std::vector<double> points, const std::string& what) {
    if (points.size() < 2) throw InputError(what, "axis", "needs at least 2 points");
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (!std::isfinite(points[i]))
            throw InputError(what, "axis[" + std::to_string(i) + "]", "must be finite");
        if (i > 0 && !(points[i] > points[i - 1]))
            throw InputError(what, "axis[" + std::to_string(i) + "]", "must be strictly increasing");
    }
    const double step = (points.back() - points.front()) / static_cast<double>(points.size() - 1);
    uniform_ = std::all_of(points.begin(), points.end(), [&, k = 0.0](double v) mutable {
        return std::abs(v - (points.front() + step * k++)) <= 1e-9 * std::max(1.0, std::abs(v));
    });
    inv_step_ = 1.0 / step;
    x0_ = points.front();
    last_cell_ = static_cast<double>(points.size() - 2);
    n_ = static_cast<int>(points.size());
    x_ = SharedValues(std::move(points));
}

AxisPos Axis::search(double x, OutOfRange policy) const noexcept {
    const double* p = x_.data();
    const double* it = std::upper_bound(p + 1, p + n_ - 1, x);
    const int i = static_cast<int>(it - p) - 1;
    const double x0 = p[i];
    double w = (x - x0) / (p[i + 1] - x0);
    if (policy == OutOfRange::clamp) w = std::clamp(w, 0.0, 1.0);
    return {i, w};
}

Table1D::Table1D(Axis x, std::vector<double> values, const std::string& what) : x_(std::move(x)) {
    check_values(values, static_cast<std::size_t>(x_.size()), what);
    v_ = SharedValues(std::move(values));
}

Table2D::Table2D(Axis x, Axis y, std::vector<double> values, const std::string& what)
    : x_(std::move(x)), y_(std::move(y)), ny_(y_.size()) {
    check_values(values, static_cast<std::size_t>(x_.size()) * static_cast<std::size_t>(ny_), what);
    const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
    min_ = *lo;
    max_ = *hi;
    v_ = SharedValues(std::move(values));
}

Table3D::Table3D(Axis x, Axis y, Axis z, std::vector<double> values, const std::string& what)
    : x_(std::move(x)), y_(std::move(y)), z_(std::move(z)), ny_(y_.size()), nz_(z_.size()) {
    check_values(values, static_cast<std::size_t>(x_.size()) * ny_ * nz_, what);
    v_ = SharedValues(std::move(values));
}

double Table3D::at(AxisPos px, AxisPos py, AxisPos pz) const noexcept {
    auto plane = [&](int i) {
        const double* r0 = v_.data() + (static_cast<std::ptrdiff_t>(i) * ny_ + py.i) * nz_ + pz.i;
        const double* r1 = r0 + nz_;
        const double a = r0[0] + pz.w * (r0[1] - r0[0]);
        const double b = r1[0] + pz.w * (r1[1] - r1[0]);
        return a + py.w * (b - a);
    };
    const double a = plane(px.i);
    const double b = plane(px.i + 1);
    return a + px.w * (b - a);
}

}  // namespace hev
