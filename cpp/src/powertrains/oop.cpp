#include "hev/powertrains/oop.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <future>
#include <limits>
#include <mutex>
#include <optional>
#include <string>

#include "hev/errors.hpp"

namespace hev {

namespace {

constexpr const char* kWhere = "OopOptions";

[[noreturn]] void fail(const std::string& field, const std::string& rule) { throw InputError(kWhere, field, rule); }

std::string rpm(double w) { return std::to_string(static_cast<long>(std::lround(units::rad_s_to_rpm(w)))) + " rpm"; }

/// n uniform points from a to b.
std::vector<double> linspace(double a, double b, int n) {
    std::vector<double> x(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) x[static_cast<std::size_t>(i)] = i == n - 1 ? b : a + (b - a) * i / (n - 1);
    return x;
}

double default_blend_speed(const Engine& e, OopTarget target) {
    if (e.fuel_type == FuelType::gasoline) return units::rpm_to_rad_s(1700);
    return units::rpm_to_rad_s(target == OopTarget::fuel ? 1500 : 1100);
}

/// The search of Eq. 3.14a/b at one (ω, dω/dt, θ); pure and thread-safe.
class Search {
public:
    Search(const Engine& e, const Machine& g, const OopOptions& o, double inertia)
        : e_(e), g_(g), o_(o), inertia_(inertia) {}

    /// Upper end of the torque search at (ω, dω/dt, θ) [N·m].
    double max_torque(double w, double dw, double theta) const {
        return std::min({e_.max_torque(w), g_.max_generator_torque(w) + inertia_ * dw,
                         e_.fuel.y().back() - e_.cold_friction(w, theta)});
    }

    /// P_EM2,el [W], positive into the bus (Eq. 3.13).
    double electric_power(double w, double dw, double torque) const {
        return -g_.electric_power(w, -(torque - inertia_ * dw));
    }

    /// The objective P/ṁ; −inf where the rate is zero.
    double score(double w, double dw, double theta, double torque) const {
        const double m = o_.target == OopTarget::fuel ? e_.fuel_rate(w, torque, theta) : e_.nox_rate(w, torque, theta);
        if (!(m > 0)) return -std::numeric_limits<double>::infinity();
        const double p = o_.system ? electric_power(w, dw, torque) : w * torque;
        return p / m;
    }

    /// Optimal brake torque: grid of at most torque_step, then golden section around the best node.
    double optimal_torque(double w, double dw, double theta) const {
        const double lo = o_.min_torque;
        const double hi = max_torque(w, dw, theta);
        if (!(hi > lo)) return std::max(hi, 0.0);
        const int n = static_cast<int>(std::ceil((hi - lo) / o_.torque_step)) + 1;
        const double step = (hi - lo) / (n - 1);
        int best = 0;
        double best_s = -std::numeric_limits<double>::infinity();
        for (int i = 0; i < n; ++i) {
            const double t = i == n - 1 ? hi : lo + step * i;
            const double s = score(w, dw, theta, t);
            if (s > best_s) best_s = s, best = i;
        }
        const double t_best = best == n - 1 ? hi : lo + step * best;
        if (!std::isfinite(best_s)) return t_best;
        // Golden section over the two cells around the best node (bracket clipped to [lo, hi]).
        double a = std::max(lo, t_best - step), b = std::min(hi, t_best + step);
        constexpr double r = 0.6180339887498949;
        double c = b - r * (b - a), d = a + r * (b - a);
        double fc = score(w, dw, theta, c), fd = score(w, dw, theta, d);
        for (int it = 0; it < 40 && b - a > 1e-6; ++it) {
            if (fc >= fd) {
                b = d, d = c, fd = fc;
                c = b - r * (b - a), fc = score(w, dw, theta, c);
            } else {
                a = c, c = d, fc = fd;
                d = a + r * (b - a), fd = score(w, dw, theta, d);
            }
        }
        const double t_gold = fc >= fd ? c : d;
        return std::max(fc, fd) > best_s ? t_gold : t_best;
    }

private:
    const Engine& e_;
    const Machine& g_;
    const OopOptions& o_;
    double inertia_;
};

OopOptions resolve(const Engine& e, const Machine& g, OopOptions o) {
    auto finite = [](double x) { return std::isfinite(x); };
    if (o.target == OopTarget::nox &&
        std::none_of(e.nox.values().begin(), e.nox.values().end(), [](double v) { return v > 0; }))
        fail("target", "nox needs an engine with a NOx map (engine '" + e.name + "' has none)");

    const double top = std::min(e.max_speed(), g.max_speed());
    if (!o.min_speed) o.min_speed = e.idle_speed;
    if (!o.max_speed) o.max_speed = top;
    if (!finite(*o.min_speed) || *o.min_speed < e.idle_speed - 1e-9)
        fail("min_speed", "must be >= the engine's idle speed (" + rpm(e.idle_speed) + ")");
    if (!finite(*o.max_speed) || *o.max_speed > top + 1e-9)
        fail("max_speed", "must be <= the lower of the engine's and the generator's top speeds (" + rpm(top) + ")");
    if (!(*o.max_speed > *o.min_speed)) fail("max_speed", "must be above min_speed");
    if (!finite(o.speed_step) || !(o.speed_step > 0)) fail("speed_step", "must be > 0");

    if (!finite(o.max_acceleration) || !(o.max_acceleration > 0)) fail("max_acceleration", "must be > 0");
    if (o.acceleration_points < 3 || o.acceleration_points % 2 == 0)
        fail("acceleration_points", "must be odd and >= 3 (dω/dt = 0 is a grid point)");
    const double warm = e.warmup.warm_temperature_k;
    if (!finite(o.cold_temperature) || !(o.cold_temperature > 0) || !(o.cold_temperature < warm))
        fail("cold_temperature", "must be > 0 K and below the engine's warm temperature (" + std::to_string(warm) + " K)");
    if (o.temperature_points < 2) fail("temperature_points", "must be >= 2");

    if (!finite(o.torque_step) || !(o.torque_step > 0) || o.torque_step > 10)
        fail("torque_step", "must be in (0, 10] N·m");
    if (!finite(o.min_torque) || !(o.min_torque > 0)) fail("min_torque", "must be > 0");
    if (!finite(o.nox_heating_value) || !(o.nox_heating_value > 0)) fail("nox_heating_value", "must be > 0");

    if (!o.blend_speed) o.blend_speed = default_blend_speed(e, o.target);
    if (o.linear_transition &&
        (!finite(*o.blend_speed) || !(*o.blend_speed > e.idle_speed) || *o.blend_speed > *o.max_speed + 1e-9))
        fail("blend_speed", "must be above the idle speed (" + rpm(e.idle_speed) + ") and <= max_speed (" +
                                rpm(*o.max_speed) + ")");
    return o;
}

/// Calls f with every value generate() reads, in one fixed order: numbers, options and tables.
/// (Names only reach error messages, which are never cached; the engine's interleaved fuel_nox
/// maps are a copy of fuel and nox that generate does not read.)
template <class F>
void visit_cube_inputs(const Engine& e, const Machine& g, const OopOptions& o, F&& f) {
    f(static_cast<int>(e.fuel_type)), f(e.lhv_j_per_kg), f(e.density_kg_per_m3), f(e.displacement_m3);
    f(e.idle_speed), f(e.inertia), f(e.fuel), f(e.nox), f(e.full_load), f(e.motoring);
    const auto& w = e.warmup;
    f(w.thermal_capacity_j_per_k), f(w.heat_fraction), f(w.heat_loss_w_per_k), f(w.warm_temperature_k);
    f(w.cold_temperature_k), f(w.cold_friction_exponent), f(w.cold_friction_torque);
    f(g.inertia), f(g.efficiency), f(g.max_motoring_torque), f(g.max_generating_torque);
    f(static_cast<int>(o.target)), f(o.system), f(o.warmup), f(o.transient), f(o.linear_transition);
    f(o.blend_speed), f(o.min_speed), f(o.max_speed), f(o.speed_step), f(o.max_acceleration);
    f(o.acceleration_points), f(o.cold_temperature), f(o.temperature_points), f(o.min_torque);
    f(o.torque_step), f(o.nox_heating_value);
}

/// Appends numbers as exact bit patterns, vectors with their lengths before them.
struct Words {
    std::vector<std::uint64_t> words;
    void operator()(double x) { words.push_back(std::bit_cast<std::uint64_t>(x)); }
    void operator()(int x) { words.push_back(static_cast<std::uint64_t>(static_cast<std::int64_t>(x))); }
    void operator()(bool x) { words.push_back(x ? 1 : 0); }
    void operator()(const std::optional<double>& x) { (*this)(x.has_value()), (*this)(x.value_or(0.0)); }
    void operator()(const std::vector<double>& v) {
        words.push_back(v.size());
        for (const double x : v) (*this)(x);
    }
};

template <class... F>
struct Overload : F... {
    using F::operator()...;
};
template <class... F>
Overload(F...) -> Overload<F...>;

/// Every input as bits, the tables' points and values included: equal keys give equal cubes.
class CubeKey {
public:
    CubeKey() = default;
    CubeKey(const Engine& e, const Machine& g, const OopOptions& o) {
        Words w;
        visit_cube_inputs(e, g, o, Overload{[&](const Table1D& t) { w(t.axis().points()), w(t.values()); },
                                            [&](const Table2D& t) { w(t.x().points()), w(t.y().points()), w(t.values()); },
                                            [&](const auto& x) { w(x); }});
        words_ = std::move(w.words);
        for (const auto x : words_) hash_ = (hash_ ^ x) * 0x100000001b3ULL;  // FNV-1a over words
    }
    bool operator==(const CubeKey& other) const { return hash_ == other.hash_ && words_ == other.words_; }

private:
    std::vector<std::uint64_t> words_;
    std::uint64_t hash_ = 0xcbf29ce484222325ULL;
};

/// The inputs as they are held: the numbers as bits and the tables themselves, which are
/// immutable and share their storage with every copy. A caller whose tables are copies of
/// these (the same storage) and whose numbers are equal has the same inputs, known without
/// reading the tables' contents; the copies kept here keep that storage alive, so that its
/// address cannot come back with other contents.
class HeldInputs {
public:
    HeldInputs() = default;
    HeldInputs(const Engine& e, const Machine& g, const OopOptions& o) {
        visit_cube_inputs(e, g, o, Collect{*this});
    }
    /// Whether (e, g, o) has these numbers and tables copied from these.
    bool held_by(const Engine& e, const Machine& g, const OopOptions& o) const {
        if (tables_1d_.empty() && tables_2d_.empty()) return false;  // nothing held yet
        Match m(*this);
        visit_cube_inputs(e, g, o, m);
        return m.same && m.numbers.words == numbers_.words;
    }

private:
    struct Collect {
        HeldInputs& h;
        void operator()(const Table1D& t) { h.tables_1d_.push_back(t); }
        void operator()(const Table2D& t) { h.tables_2d_.push_back(t); }
        void operator()(const auto& x) { h.numbers_(x); }
    };
    struct Match {
        explicit Match(const HeldInputs& held) : h(held) {}
        const HeldInputs& h;
        bool same = true;
        std::size_t n1 = 0, n2 = 0;
        Words numbers;
        void operator()(const Table1D& t) {
            const Table1D& held = h.tables_1d_[n1++];
            same = same && t.axis().same_as(held.axis()) && t.values().data() == held.values().data() &&
                   t.values().size() == held.values().size();
        }
        void operator()(const Table2D& t) {
            const Table2D& held = h.tables_2d_[n2++];
            same = same && t.x().same_as(held.x()) && t.y().same_as(held.y()) && t.data() == held.data() &&
                   t.values().size() == held.values().size();
        }
        void operator()(const auto& x) { numbers(x); }
    };
    Words numbers_;
    std::vector<Table1D> tables_1d_;
    std::vector<Table2D> tables_2d_;
};

/// The cubes of OopCube::cached; an entry is in the cache from the moment its generation starts,
/// so that a second caller waits for that cube instead of generating its own.
class CubeCache {
public:
    using Cube = std::shared_ptr<const OopCube>;

    Cube get(const Engine& e, const Machine& g, const OopOptions& o) {
        if (auto cube = held(e, g, o)) return cube->get();
        CubeKey key(e, g, o);
        HeldInputs inputs(e, g, o);
        std::promise<Cube> promise;
        std::shared_future<Cube> cube;
        std::uint64_t id = 0;
        {
            const std::lock_guard lock(mutex_);
            auto it = std::find_if(entries_.begin(), entries_.end(), [&](const Entry& x) { return x.key == key; });
            if (it != entries_.end()) {
                it->last_use = ++clock_;
                it->inputs = std::move(inputs);  // the latest caller's tables answer next time
                cube = it->cube;
            } else {
                if (entries_.size() >= OopCube::cache_capacity) evict_oldest();
                id = ++clock_;
                cube = promise.get_future().share();
                entries_.push_back({std::move(key), std::move(inputs), cube, id, id});
            }
        }
        if (id != 0) {  // this call generates
            try {
                promise.set_value(std::make_shared<const OopCube>(OopCube::generate(e, g, o)));
            } catch (...) {
                promise.set_exception(std::current_exception());
                const std::lock_guard lock(mutex_);
                std::erase_if(entries_, [&](const Entry& x) { return x.id == id; });
            }
        }
        return cube.get();  // rethrows the generation's error
    }

private:
    struct Entry {
        CubeKey key;
        HeldInputs inputs;
        std::shared_future<Cube> cube;
        std::uint64_t id = 0, last_use = 0;
    };

    /// The entry whose held inputs (e, g, o) shares, without building the content key.
    std::optional<std::shared_future<Cube>> held(const Engine& e, const Machine& g, const OopOptions& o) {
        const std::lock_guard lock(mutex_);
        for (auto& x : entries_)
            if (x.inputs.held_by(e, g, o)) {
                x.last_use = ++clock_;
                return x.cube;
            }
        return std::nullopt;
    }

    void evict_oldest() {
        const auto oldest = std::min_element(entries_.begin(), entries_.end(),
                                             [](const Entry& a, const Entry& b) { return a.last_use < b.last_use; });
        entries_.erase(oldest);  // a cube still being generated reaches its callers all the same
    }

    std::mutex mutex_;
    std::vector<Entry> entries_;  // at most cache_capacity: a linear search
    std::uint64_t clock_ = 0;
};

}  // namespace

std::shared_ptr<const OopCube> OopCube::cached(const Engine& engine, const Machine& generator, const OopOptions& options) {
    static CubeCache cache;
    return cache.get(engine, generator, options);
}

OopOptions oop_variant(OopVariant v, OopOptions base) {
    const int n = static_cast<int>(v);
    if (n < 1 || n > 5) fail("variant", "must be one of the five cases of Tab. 4.2");
    base.system = n >= 3;
    base.warmup = n == 2 || n >= 4;
    base.transient = n == 5;
    return base;
}

OopCube OopCube::generate(const Engine& engine, const Machine& generator, const OopOptions& options) {
    OopCube c;
    c.options_ = resolve(engine, generator, options);
    const OopOptions& o = c.options_;
    c.idle_speed_ = engine.idle_speed;
    c.inertia_ = engine.inertia + generator.inertia;
    c.lhv_ = engine.lhv_j_per_kg;
    const double warm = engine.warmup.warm_temperature_k;

    const int ns = static_cast<int>(std::ceil((*o.max_speed - *o.min_speed) / o.speed_step - 1e-9)) + 1;
    const auto ws = linspace(*o.min_speed, *o.max_speed, std::max(ns, 2));
    std::vector<double> as(static_cast<std::size_t>(o.acceleration_points));  // symmetric, exact 0 in the middle
    for (int j = 0, h = o.acceleration_points / 2; j < o.acceleration_points; ++j)
        as[static_cast<std::size_t>(j)] = o.max_acceleration * (j - h) / h;
    const auto ts = linspace(o.cold_temperature, warm, o.temperature_points);
    const int nw = static_cast<int>(ws.size()), na = static_cast<int>(as.size()), nt = static_cast<int>(ts.size());
    const int a0 = na / 2;  // dω/dt = 0

    const Search search(engine, generator, o, c.inertia_);
    auto decision_acc = [&](int j) { return o.transient ? as[static_cast<std::size_t>(j)] : 0.0; };
    auto decision_temp = [&](int k) { return o.warmup ? ts[static_cast<std::size_t>(k)] : warm; };

    // Every node must leave a torque range: the generating limit shrinks it when decelerating.
    for (double w : ws) {
        if (std::min(engine.max_torque(w), engine.fuel.y().back() - engine.cold_friction(w, ts.front())) < o.min_torque)
            fail("min_torque", "above the engine's usable torque at " + rpm(w));
        if (search.max_torque(w, as.front(), ts.front()) < o.min_torque)
            fail("max_acceleration", "too large: at " + rpm(w) + " and dω/dt = −max_acceleration the generator's "
                                     "torque limit leaves no brake torque above min_torque");
    }
    if (o.linear_transition && search.max_torque(*o.blend_speed, as.front(), ts.front()) < o.min_torque)
        fail("max_acceleration", "too large for the generator's torque limit at the blend speed");

    // P_OOP at the blend speed, per decision (dω/dt, θ).
    const double wb = *o.blend_speed;
    std::vector<double> p_blend(static_cast<std::size_t>(na * nt), 0.0);
    if (o.linear_transition)
        for (int j = 0; j < na; ++j)
            for (int k = 0; k < nt; ++k)
                p_blend[static_cast<std::size_t>(j * nt + k)] = wb * search.optimal_torque(wb, decision_acc(j), decision_temp(k));

    const std::size_t total = static_cast<std::size_t>(nw) * na * nt;
    std::vector<double> vt(total), vp(total), vel(total), vf(total), vn(total);

#pragma omp parallel for schedule(static)
    for (int i = 0; i < nw; ++i) {
        const double w = ws[static_cast<std::size_t>(i)];
        const double ramp = std::clamp((w - engine.idle_speed) / (wb - engine.idle_speed), 0.0, 1.0);
        for (int j = 0; j < na; ++j) {
            const double dw = as[static_cast<std::size_t>(j)];
            for (int k = 0; k < nt; ++k) {
                const double th = ts[static_cast<std::size_t>(k)];
                double t = search.optimal_torque(w, decision_acc(j), decision_temp(k));
                if (o.linear_transition && w < wb)
                    t = std::min(t, p_blend[static_cast<std::size_t>(j * nt + k)] * ramp / w);
                // A choice made elsewhere (stationary, hot) must still respect the limits here.
                t = std::max(0.0, std::min(t, search.max_torque(w, dw, th)));
                const std::size_t n = (static_cast<std::size_t>(i) * na + j) * nt + k;
                vt[n] = t;
                vp[n] = w * t;
                vel[n] = search.electric_power(w, dw, t);
                vf[n] = engine.fuel_rate(w, t, th);
                vn[n] = engine.nox_rate(w, t, th);
            }
        }
    }

    // The operating line (dω/dt = 0, hot).
    c.line_.reserve(static_cast<std::size_t>(nw));
    for (int i = 0; i < nw; ++i) {
        const std::size_t n = (static_cast<std::size_t>(i) * na + a0) * nt + (nt - 1);
        c.line_.push_back(c.make_point(ws[static_cast<std::size_t>(i)], 0.0, warm, vt[n], vp[n], vel[n], vf[n], vn[n]));
    }
    for (std::size_t i = 1; i < c.line_.size(); ++i)
        if (c.line_[i].system_efficiency > c.line_[c.best_].system_efficiency) c.best_ = i;

    const Axis xw(ws, "OOP speed axis"), xa(as, "OOP acceleration axis"), xt(ts, "OOP temperature axis");
    c.torque_ = Table3D(xw, xa, xt, std::move(vt), "OOP torque");
    c.engine_power_ = Table3D(xw, xa, xt, std::move(vp), "OOP engine power");
    c.electric_power_ = Table3D(xw, xa, xt, std::move(vel), "OOP electric power");
    c.fuel_rate_ = Table3D(xw, xa, xt, std::move(vf), "OOP fuel rate");
    c.nox_rate_ = Table3D(xw, xa, xt, std::move(vn), "OOP NOx rate");
    return c;
}

OopPoint OopCube::make_point(double w, double dw, double theta, double torque, double p_e, double p_el,
                             double fuel, double nox) const {
    OopPoint p;
    p.speed = w, p.acceleration = dw, p.temperature = theta, p.torque = torque;
    p.engine_power = p_e, p.electric_power = p_el, p.fuel_rate = fuel, p.nox_rate = nox;
    const double source = options_.target == OopTarget::fuel ? fuel * lhv_ : nox * options_.nox_heating_value;
    if (source > 0) {
        p.engine_efficiency = p_e / source;
        p.system_efficiency = p_el / source;
    }
    const double shaft = p_e - inertia_ * w * dw;
    if (shaft > 0) p.generator_efficiency = p_el / shaft;
    return p;
}

OopPoint OopCube::point(double w, double dw, double theta) const {
    const AxisPos pw = speed_axis().locate(w, OutOfRange::clamp);
    const AxisPos pa = acceleration_axis().locate(dw, OutOfRange::clamp);
    const AxisPos pt = temperature_axis().locate(theta, OutOfRange::clamp);
    return make_point(w, dw, theta, torque_.at(pw, pa, pt), engine_power_.at(pw, pa, pt),
                      electric_power_.at(pw, pa, pt), fuel_rate_.at(pw, pa, pt), nox_rate_.at(pw, pa, pt));
}

}  // namespace hev
