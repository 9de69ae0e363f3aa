#include "driveline.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <list>
#include <memory>
#include <mutex>
#include <utility>

#include "hev/errors.hpp"

namespace hev::detail {

void check_cycle(const Cycle& c) {
    if (c.steps() < 1) throw InputError(c.name, "speed", "a cycle needs at least one step");
    if (!(std::isfinite(c.dt) && c.dt > 0)) throw InputError(c.name, "dt", "must be finite and > 0");
    if (c.grade.size() != c.speed.size()) throw InputError(c.name, "grade", "needs one value per speed sample");
    if (!c.gear.empty() && c.gear.size() != c.speed.size()) throw InputError(c.name, "gear", "needs one value per speed sample");
    for (std::size_t i = 0; i < c.speed.size(); ++i)
        if (!(std::isfinite(c.speed[i]) && c.speed[i] >= 0 && std::isfinite(c.grade[i])))
            throw InputError(c.name, "sample " + std::to_string(i), "speed must be finite and >= 0, grade finite");
}

bool locate_alike(const Axis& a, const Axis& b) {
    if (a.uniform() != b.uniform() || a.size() != b.size()) return false;
    if (!a.uniform()) return a.points() == b.points();
    const Axis::Grid ga = a.grid(), gb = b.grid();
    auto same = [](double x, double y) { return std::bit_cast<std::uint64_t>(x) == std::bit_cast<std::uint64_t>(y); };
    return same(ga.x0, gb.x0) && same(ga.inv_step, gb.inv_step) && same(ga.last_cell, gb.last_cell);
}

GearboxThermalSteps::GearboxThermalSteps(const Gearbox& gearbox, double ambient_k, double dt)
    : gearbox_(&gearbox), ambient_(ambient_k), dt_(dt),
      last_bits_(std::bit_cast<std::uint64_t>(std::numeric_limits<double>::quiet_NaN())) {}

EngineCurves::EngineCurves(const Engine& e)
    : engine_(&e),
      shared_(locate_alike(e.fuel.x(), e.full_load.axis()) && locate_alike(e.fuel.x(), e.motoring.axis()) &&
              locate_alike(e.fuel.x(), e.warmup.cold_friction_torque.axis())) {}

int schedule_gear(const ConventionalCar& car, double v, double p_wheel, double v_top) {
    const auto& e = car.engine;
    const auto& gb = car.gearbox;
    if (gb.gearless()) return 0;  // one "gear"
    // The speeds per unit ratio and the load's power once; each gear's speed is then one product.
    const double radius = car.wheel.dynamic_radius;
    const double v_per_ratio = v / radius, top_per_ratio = v_top / radius;
    const double w_max = e.max_speed(), w_shift = car.shift.min_engine_speed;
    auto ratio = [&](int g) { return car.overall_ratio(g); };
    const double p = std::max(p_wheel, 0.0) / (car.final_drive_efficiency * 0.95) + car.auxiliary_power;
    for (int g = gb.gears() - 1; g >= 0; --g) {
        const double w = v_per_ratio * ratio(g);
        if (w >= w_shift && !(top_per_ratio * ratio(g) > w_max) && p / w <= car.shift.max_load_fraction * e.max_torque(w))
            return g;
    }
    if (v_per_ratio * ratio(0) < w_shift) return 0;  // launch speeds
    int best = 0;
    double best_p = -1;
    for (int g = 0; g < gb.gears(); ++g) {
        const double w = v_per_ratio * ratio(g);
        if (w < e.idle_speed || top_per_ratio * ratio(g) > w_max) continue;
        const double p_max = e.max_torque(w) * w;
        if (p_max > best_p) best_p = p_max, best = g;
    }
    return best;
}

namespace {
constexpr int sweeps = 6;
constexpr double eps_start = 0.95;

double mesh_power(double p_gear, double eps) { return p_gear >= 0 ? p_gear / eps : p_gear * eps; }

/// The engine torque the mesh asks for at ε, and the input torque the drag sets.
double asked_engine_torque(double p_gear, double extra, double w_in, double eps, const OverrunDrag& d) {
    const double t_in = (mesh_power(p_gear, eps) + extra) / w_in;
    return (t_in * w_in * d.slip + d.p_engine_fixed) / d.w_e;
}
double drag_input_torque(double w_in, const OverrunDrag& d) { return (d.t_mot * d.w_e - d.p_engine_fixed) / (d.slip * w_in); }
}  // namespace

double gear_efficiency(const Table2D& map, double w_in, double p_gear, double extra_power) {
    double eps = eps_start;
    for (int it = 0; it < sweeps; ++it) eps = map(w_in, std::abs(mesh_power(p_gear, eps) + extra_power) / w_in);
    return eps;
}

double gear_efficiency(const Table2D& map, double w_in, double p_gear, double extra_power, const OverrunDrag& d) {
    const AxisPos speed = map.x().locate(w_in, OutOfRange::clamp);
    double eps = eps_start;
    for (int it = 0; it < sweeps; ++it) {
        double t_in = (mesh_power(p_gear, eps) + extra_power) / w_in;
        if ((t_in * w_in * d.slip + d.p_engine_fixed) / d.w_e < d.t_mot) t_in = drag_input_torque(w_in, d);
        eps = map.at(speed, map.y().locate(std::abs(t_in), OutOfRange::clamp));
    }
    return eps;
}

namespace {
using Chains = GearEfficiencies::Chains;
constexpr int block = GearEfficiencies::block;

// Fills the unused lanes of a block with its first chain's inputs, its results written nowhere.
void pad(Chains& c) {
    for (int j = c.pending; j < block; ++j) {
        c.eps[j] = c.eps[0], c.p_gear[j] = c.p_gear[0], c.extra[j] = c.extra[0], c.w_in[j] = c.w_in[0];
        c.x0[j] = c.x0[0], c.inv_step[j] = c.inv_step[0], c.last_cell[j] = c.last_cell[0], c.speed_w[j] = c.speed_w[0];
        c.slip[j] = c.slip[0], c.p_engine_fixed[j] = c.p_engine_fixed[0];
        c.w_e[j] = c.w_e[0], c.t_mot[j] = c.t_mot[0], c.t_drag[j] = c.t_drag[0];
        c.row[j] = c.row[0], c.ny[j] = c.ny[0], c.out[j] = nullptr;
    }
}

template <int W>
struct Vectors;  // W doubles, W 64-bit and W 32-bit integers (GCC vector extensions)
template <>
struct Vectors<2> {
    typedef double Doubles __attribute__((vector_size(16)));
    typedef std::int64_t Longs __attribute__((vector_size(16)));
    typedef std::int32_t Ints __attribute__((vector_size(8)));
};
template <>
struct Vectors<4> {
    typedef double Doubles __attribute__((vector_size(32)));
    typedef std::int64_t Longs __attribute__((vector_size(32)));
    typedef std::int32_t Ints __attribute__((vector_size(16)));
};

/// The four map nodes around each lane's place, (r0[0], r0[1]) and (r1[0], r1[1]) of its row
/// pair: each pair loaded as one two-double vector and the lanes interleaved, as few loads and
/// shuffles as the nodes allow (a lane-by-lane fill takes one load and one insert per node).
template <int W>
[[gnu::always_inline]] inline void nodes(const Chains& c, int j, const typename Vectors<W>::Ints& cell,
                                         typename Vectors<W>::Doubles& v00, typename Vectors<W>::Doubles& v01,
                                         typename Vectors<W>::Doubles& v10, typename Vectors<W>::Doubles& v11) {
    using Pair = Vectors<2>::Doubles;
    Pair lo[W], hi[W];  // per lane: the nodes at its row and at the next row
    for (int l = 0; l < W; ++l) {
        const double* r0 = c.row[j + l] + cell[l];
        std::memcpy(&lo[l], r0, sizeof(Pair));
        std::memcpy(&hi[l], r0 + c.ny[j + l], sizeof(Pair));
    }
    if constexpr (W == 2) {
        v00 = __builtin_shufflevector(lo[0], lo[1], 0, 2), v01 = __builtin_shufflevector(lo[0], lo[1], 1, 3);
        v10 = __builtin_shufflevector(hi[0], hi[1], 0, 2), v11 = __builtin_shufflevector(hi[0], hi[1], 1, 3);
    } else {
        // Lanes 0 and 2 in one vector, 1 and 3 in the other: unpacking within halves then
        // gives the lanes in order.
        using Doubles = typename Vectors<W>::Doubles;
        const Doubles a0 = __builtin_shufflevector(lo[0], lo[2], 0, 1, 2, 3), b0 = __builtin_shufflevector(lo[1], lo[3], 0, 1, 2, 3);
        const Doubles a1 = __builtin_shufflevector(hi[0], hi[2], 0, 1, 2, 3), b1 = __builtin_shufflevector(hi[1], hi[3], 0, 1, 2, 3);
        v00 = __builtin_shufflevector(a0, b0, 0, 4, 2, 6), v01 = __builtin_shufflevector(a0, b0, 1, 5, 3, 7);
        v10 = __builtin_shufflevector(a1, b1, 0, 4, 2, 6), v11 = __builtin_shufflevector(a1, b1, 1, 5, 3, 7);
    }
}

/// gear_efficiency's six sweeps over a full block, W chains per operation (element-wise IEEE
/// arithmetic, so the scalar code's results bit for bit): the input torque (under the drag
/// where Dragged), its place on the torque axis (Axis::locate's uniform path with the clamp),
/// the four map nodes, Table2D::at's blend. Inlined into one function per instruction set.
template <int W, bool Dragged, bool Forward>
[[gnu::always_inline]] inline void sweep_with(Chains& c) {
    using Doubles = typename Vectors<W>::Doubles;
    using Longs = typename Vectors<W>::Longs;
    using Ints = typename Vectors<W>::Ints;
    static_assert(block % W == 0);
    constexpr auto magnitude_bits = std::numeric_limits<std::int64_t>::max();  // all but the sign
#define HEV_LOAD(name, array) \
    Doubles name;             \
    std::memcpy(&name, c.array + j, sizeof name)
    // Every product rounded before it is added or subtracted, as the scalar code rounds it: no
    // fused multiply-add even where the instruction set has one (a build for the host's).
#define HEV_ROUNDED(x) asm("" : "+v"(x))
    for (int it = 0; it < sweeps; ++it)
        for (int j = 0; j < block; j += W) {
            HEV_LOAD(eps, eps);
            HEV_LOAD(p, p_gear);
            HEV_LOAD(extra, extra);
            HEV_LOAD(w_in, w_in);
            Doubles mesh = Forward ? p / eps : p * eps;
            HEV_ROUNDED(mesh);
            Doubles t_in = (mesh + extra) / w_in;
            if constexpr (Dragged) {
                HEV_LOAD(slip, slip);
                HEV_LOAD(p_fixed, p_engine_fixed);
                HEV_LOAD(w_e, w_e);
                HEV_LOAD(t_mot, t_mot);
                HEV_LOAD(t_drag, t_drag);
                Doubles asked = t_in * w_in * slip;
                HEV_ROUNDED(asked);
                t_in = (asked + p_fixed) / w_e < t_mot ? t_drag : t_in;
            }
            const Doubles t = reinterpret_cast<Doubles>(reinterpret_cast<Longs>(t_in) & magnitude_bits);  // |t_in|
            HEV_LOAD(x0, x0);
            HEV_LOAD(inv_step, inv_step);
            HEV_LOAD(last, last_cell);
            Doubles s = (t - x0) * inv_step;
            HEV_ROUNDED(s);
            const Doubles zero = {}, one = zero + 1.0;
            const Doubles clamped = s > 0.0 ? (s < last ? s : last) : zero;
            const Ints cell = __builtin_convertvector(clamped, Ints);
            const Doubles u = s - __builtin_convertvector(cell, Doubles);
            const Doubles w = u < 0.0 ? zero : (1.0 < u ? one : u);
            Doubles v00, v01, v10, v11;
            nodes<W>(c, j, cell, v00, v01, v10, v11);
            HEV_LOAD(speed_w, speed_w);
            Doubles da = w * (v01 - v00), db = w * (v11 - v10);
            HEV_ROUNDED(da);
            HEV_ROUNDED(db);
            const Doubles a = v00 + da, b = v10 + db;
            Doubles dab = speed_w * (b - a);
            HEV_ROUNDED(dab);
            eps = a + dab;
            std::memcpy(c.eps + j, &eps, sizeof eps);
        }
#undef HEV_LOAD
#undef HEV_ROUNDED
    for (int j = 0; j < block; ++j)
        if (c.out[j]) *c.out[j] = c.eps[j];
    c.pending = 0;
}

// One function per instruction set; the widest the processor has runs (the results are the
// same). AVX-512 measured no faster than AVX2 here.
template <bool Dragged, bool Forward>
void sweep_sse2(Chains& c) { sweep_with<2, Dragged, Forward>(c); }
template <bool Dragged, bool Forward>
[[gnu::target("avx2")]] void sweep_avx2(Chains& c) { sweep_with<4, Dragged, Forward>(c); }

std::atomic<int> forced_width{0};
}  // namespace

int GearEfficiencies::vector_width() {
    static const int widest = __builtin_cpu_supports("avx2") ? 4 : 2;
    const int forced = forced_width.load(std::memory_order_relaxed);
    return forced == 2 || (forced == 4 && widest == 4) ? forced : widest;
}

void GearEfficiencies::force_vector_width(int width) { forced_width.store(width, std::memory_order_relaxed); }

namespace {

template <bool Dragged, bool Forward>
void sweep(Chains& c) {
    switch (GearEfficiencies::vector_width()) {
        case 4: sweep_avx2<Dragged, Forward>(c); break;
        default: sweep_sse2<Dragged, Forward>(c); break;
    }
}

void sweep(Chains& c, bool dragged, bool forward) {
    if (dragged) forward ? sweep<true, true>(c) : sweep<true, false>(c);
    else forward ? sweep<false, true>(c) : sweep<false, false>(c);
}

/// ε stays within the map's values (a rounding beyond them) and its start.
double least_efficiency(const Table2D& map) { return std::min(map.min_value() * (1 - 1e-9), eps_start); }
double greatest_efficiency(const Table2D& map) { return std::max(map.max_value() * (1 + 1e-9), eps_start); }

/// The speed positions on both maps: one location where they share the axis.
[[gnu::always_inline]] inline std::pair<AxisPos, AxisPos> speed_positions(const Table2D& map_1, const Table2D& map_2, double w_in) {
    const AxisPos p1 = map_1.x().locate(w_in, OutOfRange::clamp);
    return {p1, map_2.x().same_as(map_1.x()) ? p1 : map_2.x().locate(w_in, OutOfRange::clamp)};
}
}  // namespace

// Inlined into add: a call per chain would cost as much as filling its lanes.
[[gnu::always_inline]] inline bool GearEfficiencies::queue(Chains& c, const Table2D& map, AxisPos speed, double w_in,
                                                           double p_gear, double extra_power, double* out) {
    // The block's arithmetic is the uniform axis' location and |x|/ω_in = |x/ω_in|, which
    // needs ω_in > 0: anything else takes the reference path.
    if (!map.y().uniform() || !(w_in > 0)) return false;
    const Axis::Grid g = map.y().grid();
    const int j = c.pending++;
    c.eps[j] = eps_start;
    c.p_gear[j] = p_gear;
    c.extra[j] = extra_power;
    c.w_in[j] = w_in;
    c.x0[j] = g.x0;
    c.inv_step[j] = g.inv_step;
    c.last_cell[j] = g.last_cell;
    c.speed_w[j] = speed.w;
    c.ny[j] = map.y().size();
    c.row[j] = map.data() + static_cast<std::ptrdiff_t>(speed.i) * c.ny[j];
    c.out[j] = out;
    return true;
}

void GearEfficiencies::add(const Table2D& map_1, const Table2D& map_2, double w_in, double p_gear, double extra_power,
                           double* out_1, double* out_2) {
    const bool forward = p_gear >= 0;
    Chains& c = chains_[0][forward];
    const auto [speed_1, speed_2] = speed_positions(map_1, map_2, w_in);
    auto one = [&](const Table2D& map, AxisPos speed, double* out) {
        if (!queue(c, map, speed, w_in, p_gear, extra_power, out)) *out = gear_efficiency(map, w_in, p_gear, extra_power);
        if (c.pending == block) sweep(c, false, forward);
    };
    one(map_1, speed_1, out_1);
    one(map_2, speed_2, out_2);
}

void GearEfficiencies::add(const Table2D& map_1, const Table2D& map_2, double w_in, double p_gear, double extra_power,
                           const OverrunDrag& d, double* out_1, double* out_2) {
    // Traction with every power into the engine's shaft and ε > 0: the asked torque is no less
    // than zero, above any drag (the motoring torque is negative).
    if (p_gear >= 0 && extra_power >= 0 && d.p_engine_fixed >= 0 && d.t_mot < 0 && w_in > 0 && d.slip > 0 && d.w_e > 0 &&
        map_1.min_value() > 0 && map_2.min_value() > 0) {
        add(map_1, map_2, w_in, p_gear, extra_power, out_1, out_2);
        return;
    }
    const double lo = std::min(least_efficiency(map_1), least_efficiency(map_2));
    const double hi = std::max(greatest_efficiency(map_1), greatest_efficiency(map_2));
    const bool bounded = lo > 0 && w_in > 0 && d.slip > 0 && d.w_e > 0;  // where the asked torque falls as ε rises
    if (bounded && !(asked_engine_torque(p_gear, extra_power, w_in, hi, d) < d.t_mot)) {
        add(map_1, map_2, w_in, p_gear, extra_power, out_1, out_2);  // the drag never holds
        return;
    }
    const auto [speed_1, speed_2] = speed_positions(map_1, map_2, w_in);
    if (bounded && asked_engine_torque(p_gear, extra_power, w_in, lo, d) < d.t_mot) {
        // It always does: every sweep gives the map at the drag's torque.
        const double t = std::abs(drag_input_torque(w_in, d));
        *out_1 = map_1.at(speed_1, map_1.y().locate(t, OutOfRange::clamp));
        *out_2 = map_2.at(speed_2, map_2.y().locate(t, OutOfRange::clamp));
        return;
    }
    const bool forward = p_gear >= 0;
    Chains& c = chains_[1][forward];
    const double t_drag = drag_input_torque(w_in, d);
    auto one = [&](const Table2D& map, AxisPos speed, double* out) {
        if (!queue(c, map, speed, w_in, p_gear, extra_power, out)) {
            *out = gear_efficiency(map, w_in, p_gear, extra_power, d);
            return;
        }
        const int j = c.pending - 1;
        c.slip[j] = d.slip;
        c.p_engine_fixed[j] = d.p_engine_fixed;
        c.w_e[j] = d.w_e;
        c.t_mot[j] = d.t_mot;
        c.t_drag[j] = t_drag;
        if (c.pending == block) sweep(c, true, forward);
    };
    one(map_1, speed_1, out_1);
    one(map_2, speed_2, out_2);
}

void GearEfficiencies::flush() {
    for (int dragged = 0; dragged < 2; ++dragged)
        for (int forward = 0; forward < 2; ++forward) {
            Chains& c = chains_[dragged][forward];
            if (c.pending == 0) continue;
            pad(c);
            sweep(c, dragged, forward);
        }
}

namespace {

/// Tables by the exact bits of the values they are made of, the most recently used first.
class TableCache {
public:
    template <class Make>
    Table1D get(const std::vector<double>& inputs, Make make) {
        std::vector<std::uint64_t> key(inputs.size());
        std::transform(inputs.begin(), inputs.end(), key.begin(), [](double x) { return std::bit_cast<std::uint64_t>(x); });
        {
            const std::lock_guard lock(mutex_);
            for (auto it = entries_.begin(); it != entries_.end(); ++it)
                if (it->first == key) {
                    entries_.splice(entries_.begin(), entries_, it);
                    return *it->second;
                }
        }
        auto table = std::make_shared<const Table1D>(make());
        const std::lock_guard lock(mutex_);
        entries_.emplace_front(std::move(key), table);
        if (entries_.size() > capacity) entries_.pop_back();
        return *table;
    }

private:
    static constexpr std::size_t capacity = 32;
    std::mutex mutex_;
    std::list<std::pair<std::vector<std::uint64_t>, std::shared_ptr<const Table1D>>> entries_;
};

}  // namespace

Table1D cold_friction_table(const Engine& engine, double from) {
    static TableCache cache;
    const auto& wu = engine.warmup;
    return cache.get({from, wu.warm_temperature_k, wu.cold_temperature_k, wu.cold_friction_exponent}, [&] {
        return tabulate(from, wu.warm_temperature_k, [&](double th) { return engine.cold_friction_factor(th); });
    });
}

Table1D gearbox_weight_table(const Gearbox& gearbox) {
    static TableCache cache;
    return cache.get({gearbox.theta_1, gearbox.theta_2}, [&] {
        return tabulate(150.0, 500.0, [&](double th) { return gearbox.temperature_weight(th); });
    });
}

}  // namespace hev::detail
