#pragma once
// Gridded tables with linear interpolation (1-D, 2-D, 3-D).
//
// Axes are strictly increasing and finite; values are finite. Any argument, NaN and ±Inf
// included, gives a cell index within the table (a NaN argument gives a NaN value). An axis with a constant step
// is located in O(1) by arithmetic, any other by binary search. The out-of-range policy is
// chosen per lookup: `clamp` holds the edge value, `linear` extrapolates the edge cell.
// Callers that treat outside points as infeasible test `contains` first.
//
// Hot loops locate an axis once (AxisPos) and reuse the position for every table that shares
// the axis: a fuel and a NOx map on the same grid cost one search.
//
// Points and values are immutable once built and shared between copies: a car, and every
// problem built over it, copies its maps as reference counts, not as megabytes of doubles.
#include <algorithm>
#include <array>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace hev {

/// Immutable doubles shared by every copy of a table or axis; `data` caches the first element
/// so that lookups read one pointer, as from a vector of their own.
class SharedValues {
public:
    SharedValues() = default;
    explicit SharedValues(std::vector<double> v)
        : values_(std::make_shared<const std::vector<double>>(std::move(v))), data_(values_->data()) {}
    const double* data() const noexcept { return data_; }
    /// The values as a vector (an empty one for a default-constructed table).
    const std::vector<double>& vector() const noexcept { return values_ ? *values_ : empty(); }

private:
    static const std::vector<double>& empty() noexcept {
        static const std::vector<double> none;
        return none;
    }
    std::shared_ptr<const std::vector<double>> values_;
    const double* data_ = nullptr;
};

enum class OutOfRange { clamp, linear };

/// Position on an axis: value = (1 − w)·v[i] + w·v[i + 1].
struct AxisPos {
    int i = 0;
    double w = 0.0;
};

class Axis {
public:
    Axis() = default;
    /// Throws InputError naming `what` when the axis is too short, not finite or not increasing.
    Axis(std::vector<double> points, const std::string& what = "axis");

    AxisPos locate(double x, OutOfRange policy) const noexcept;
    /// locate(x, policy), bit for bit, for an x that most likely lies in cell `near` (where a
    /// slowly changing state was a step ago). On that path the cell index is a predicted branch,
    /// not a result of x, so the float-to-int conversions leave the state's step-to-step chain.
    AxisPos locate_near(double x, OutOfRange policy, int near) const noexcept;
    bool contains(double x) const noexcept { return x >= front() && x <= back(); }
    double front() const noexcept { return x_.data()[0]; }
    double back() const noexcept { return x_.data()[n_ - 1]; }
    int size() const noexcept { return n_; }
    double operator[](int i) const noexcept { return x_.data()[i]; }
    const std::vector<double>& points() const noexcept { return x_.vector(); }
    bool uniform() const noexcept { return uniform_; }
    /// The constants of the uniform path (meaningful when uniform()): x lies at s = (x − x0)·inv_step
    /// cells from the front, the cell index held within [0, last_cell]. Batch kernels that
    /// locate many points at once repeat locate()'s arithmetic with them.
    struct Grid {
        double x0, inv_step, last_cell;
    };
    Grid grid() const noexcept { return {x0_, inv_step_, last_cell_}; }
    /// Whether both are copies of one axis (they share their points): they locate alike.
    bool same_as(const Axis& other) const noexcept { return x_.data() == other.x_.data(); }

private:
    AxisPos search(double x, OutOfRange policy) const noexcept;  ///< non-uniform axes
    SharedValues x_;
    int n_ = 0;
    bool uniform_ = false;
    double x0_ = 0.0, inv_step_ = 0.0, last_cell_ = 0.0;  // the uniform fast path's constants
};

class Table1D {
public:
    Table1D() = default;
    Table1D(Axis x, std::vector<double> values, const std::string& what = "table");
    double operator()(double x, OutOfRange policy = OutOfRange::clamp) const noexcept {
        return at(x_.locate(x, policy));
    }
    double at(AxisPos p) const noexcept {
        const double* v = v_.data() + p.i;
        return v[0] + p.w * (v[1] - v[0]);
    }
    const Axis& axis() const noexcept { return x_; }
    const std::vector<double>& values() const noexcept { return v_.vector(); }

private:
    Axis x_;
    SharedValues v_;
};

/// values[i·ny + j] at (x[i], y[j]).
class Table2D {
public:
    Table2D() = default;
    Table2D(Axis x, Axis y, std::vector<double> values, const std::string& what = "table");
    double operator()(double x, double y, OutOfRange policy = OutOfRange::clamp) const noexcept {
        return at(x_.locate(x, policy), y_.locate(y, policy));
    }
    double at(AxisPos px, AxisPos py) const noexcept {
        const double* r0 = v_.data() + static_cast<std::ptrdiff_t>(px.i) * ny_ + py.i;
        const double* r1 = r0 + ny_;
        const double a = r0[0] + py.w * (r0[1] - r0[0]);
        const double b = r1[0] + py.w * (r1[1] - r1[0]);
        return a + px.w * (b - a);
    }
    bool contains(double x, double y) const noexcept { return x_.contains(x) && y_.contains(y); }
    const Axis& x() const noexcept { return x_; }
    const Axis& y() const noexcept { return y_; }
    double value(int i, int j) const noexcept { return v_.data()[static_cast<std::ptrdiff_t>(i) * ny_ + j]; }
    const std::vector<double>& values() const noexcept { return v_.vector(); }
    /// values() as laid out in memory: row i (x[i]) starts at data() + i·y().size().
    const double* data() const noexcept { return v_.data(); }
    /// The least and the greatest value (0 for an empty table): interpolation stays within them.
    double min_value() const noexcept { return min_; }
    double max_value() const noexcept { return max_; }

private:
    Axis x_, y_;
    int ny_ = 0;
    double min_ = 0, max_ = 0;
    SharedValues v_;
};

/// N tables on one grid, interleaved per node: one location and one pass of loads serve all N
/// (the battery's circuit parameters, an engine's fuel and NOx maps).
template <int N>
class Table2DSet {
public:
    Table2DSet() = default;
    /// The tables must share their axes.
    explicit Table2DSet(const std::array<const Table2D*, N>& tables) : x_(tables[0]->x()), y_(tables[0]->y()) {
        ny_ = y_.size();
        std::vector<double> v(static_cast<std::size_t>(x_.size()) * static_cast<std::size_t>(ny_) * N);
        for (int i = 0; i < x_.size(); ++i)
            for (int j = 0; j < ny_; ++j)
                for (int n = 0; n < N; ++n) v[(static_cast<std::size_t>(i) * ny_ + j) * N + n] = tables[n]->value(i, j);
        v_ = SharedValues(std::move(v));
    }
    [[gnu::always_inline]] std::array<double, N> at(AxisPos px, AxisPos py) const noexcept {
        const double* r0 = v_.data() + (static_cast<std::ptrdiff_t>(px.i) * ny_ + py.i) * N;
        const double* r1 = r0 + static_cast<std::ptrdiff_t>(ny_) * N;
        std::array<double, N> out;
#ifdef _OPENMP  // one vectorised pass over the N tables (hevcore builds with OpenMP)
#pragma omp simd
#endif
        for (int n = 0; n < N; ++n) {
            const double a = r0[n] + py.w * (r0[N + n] - r0[n]);
            const double b = r1[n] + py.w * (r1[N + n] - r1[n]);
            out[static_cast<std::size_t>(n)] = a + px.w * (b - a);
        }
        return out;
    }
    const Axis& x() const noexcept { return x_; }
    const Axis& y() const noexcept { return y_; }

private:
    Axis x_, y_;
    int ny_ = 0;
    SharedValues v_;
};

/// values[(i·ny + j)·nz + k] at (x[i], y[j], z[k]).
class Table3D {
public:
    Table3D() = default;
    Table3D(Axis x, Axis y, Axis z, std::vector<double> values, const std::string& what = "table");
    double operator()(double x, double y, double z, OutOfRange policy = OutOfRange::clamp) const noexcept {
        return at(x_.locate(x, policy), y_.locate(y, policy), z_.locate(z, policy));
    }
    double at(AxisPos px, AxisPos py, AxisPos pz) const noexcept;
    /// The value at node (i, j, k).
    double value(int i, int j, int k) const noexcept {
        return v_.data()[(static_cast<std::ptrdiff_t>(i) * ny_ + j) * nz_ + k];
    }
    const Axis& x() const noexcept { return x_; }
    const Axis& y() const noexcept { return y_; }
    const Axis& z() const noexcept { return z_; }

private:
    Axis x_, y_, z_;
    int ny_ = 0, nz_ = 0;
    SharedValues v_;
};

// Hot in every kernel: the uniform path is defined here so that it inlines; the binary
// search for other axes stays out of line.
[[gnu::always_inline]] inline AxisPos Axis::locate(double x, OutOfRange policy) const noexcept {
    if (!uniform_) [[unlikely]]
        return search(x, policy);
    // Arithmetic location; clamp in floating point so that a huge or NaN argument never
    // overflows int: the tests are written so that NaN fails both and lands in cell 0 (the
    // value is then NaN, never a read outside the table). The cell fraction needs no division
    // on a uniform axis.
    const double s = (x - x0_) * inv_step_;
    const double cell = s > 0.0 ? (s < last_cell_ ? s : last_cell_) : 0.0;
    const int i = static_cast<int>(cell);
    double w = s - i;
    if (policy == OutOfRange::clamp) w = std::clamp(w, 0.0, 1.0);
    return {i, w};
}

[[gnu::always_inline]] inline AxisPos Axis::locate_near(double x, OutOfRange policy, int near) const noexcept {
    if (uniform_) [[likely]] {
        // Within cell `near` (0 ≤ near ≤ last cell) locate() computes exactly this.
        const double s = (x - x0_) * inv_step_;
        const double lo = near;
        if (s >= lo && s < lo + 1.0) [[likely]]
            return {near, s - lo};
    }
    return locate(x, policy);
}

}  // namespace hev
