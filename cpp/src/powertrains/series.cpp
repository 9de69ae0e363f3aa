#include "hev/powertrains/series.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <list>
#include <memory>
#include <mutex>
#include <utility>

#include "driveline.hpp"
#include "hev/errors.hpp"
#include "hev/units.hpp"
#include "hybrid_problem.ipp"

namespace hev {

namespace detail {

GeneratorInverse::GeneratorInverse(const Table2D& efficiency) {
    const Axis& sa = efficiency.x();
    const Axis& ta = efficiency.y();
    const int ns = sa.size(), ny = ta.size();
    const std::vector<double>& eta = efficiency.values();
    Nodes n;
    std::vector<double>& torque = n.torque;
    std::vector<double>& coef = n.coef;
    std::vector<std::uint16_t>& cell = n.cell;
    torque = ta.points();
    last_cell_ = 0;  // the last cell that starts below zero torque
    while (last_cell_ + 1 < ny - 1 && torque[static_cast<std::size_t>(last_cell_) + 1] < 0) ++last_cell_;
    cells_ = last_cell_ + 1;
    auto at = [&](int i, int j) { return eta[static_cast<std::size_t>(i) * ny + j]; };
    auto q = [&](int i, int j) { return torque[static_cast<std::size_t>(j)] * at(i, j); };  // T·ε at a node [N·m]
    coef.resize(static_cast<std::size_t>(ns) * cells_ * 2);
    for (int i = 0; i < ns; ++i)
        for (int j = 0; j < cells_; ++j) {
            const double t0 = torque[static_cast<std::size_t>(j)], t1 = torque[static_cast<std::size_t>(j) + 1];
            const double beta = (at(i, j + 1) - at(i, j)) / (t1 - t0);
            coef[(static_cast<std::size_t>(i) * cells_ + j) * 2] = at(i, j) - beta * t0;
            coef[(static_cast<std::size_t>(i) * cells_ + j) * 2 + 1] = beta;
        }
    q_lo_ = 0;
    double width = std::numeric_limits<double>::infinity();
    for (int i = 0; i < ns; ++i) {
        q_lo_ = std::min(q_lo_, q(i, 0));
        for (int j = 0; j <= last_cell_; ++j) width = std::min(width, q(i, j + 1) - q(i, j));
    }
    const double bin = std::max(0.5 * width, -q_lo_ / 4096.0);
    inv_bin_ = 1.0 / bin;
    bins_ = static_cast<int>(std::ceil(-q_lo_ * inv_bin_)) + 1;
    cell.assign(static_cast<std::size_t>(ns - 1) * bins_, 0);
    for (int i = 0; i + 1 < ns; ++i)
        for (int b = 0; b < bins_; ++b) {
            const double qb = q_lo_ + (b + 0.5) * bin;
            int j = 0;
            while (j < last_cell_ && 0.5 * (q(i, j + 1) + q(i + 1, j + 1)) <= qb) ++j;
            cell[static_cast<std::size_t>(i) * bins_ + b] = static_cast<std::uint16_t>(j);
        }
    nodes_ = std::make_shared<const Nodes>(std::move(n));
    coef_ = nodes_->coef.data();
    torque_ = nodes_->torque.data();
    cell_ = nodes_->cell.data();
}

[[gnu::always_inline]] inline double GeneratorInverse::torque(AxisPos gp, double p_el, double inv_w) const noexcept {
    const double q = p_el * inv_w;  // T·ε [N·m]
    const double bf = (q - q_lo_) * inv_bin_;
    const int b = static_cast<int>(bf > 0.0 ? (bf < bins_ - 1 ? bf : bins_ - 1.0) : 0.0);  // NaN: bin 0
    int j = cell_[static_cast<std::size_t>(gp.i) * bins_ + b];  // gp.i is a cell: at most the last one
    const double* c0 = coef_ + static_cast<std::ptrdiff_t>(gp.i) * cells_ * 2;
    const std::ptrdiff_t next = static_cast<std::ptrdiff_t>(cells_) * 2;
    auto solve = [&](int jj) {  // ε = α + β·T over cell jj: β·T² + α·T − q = 0, the root near q/α
        const double* c = c0 + jj * 2;
        const double alpha = c[0] + gp.w * (c[next] - c[0]);
        const double beta = c[1] + gp.w * (c[next + 1] - c[1]);
        const double disc = alpha * alpha + 4.0 * beta * q;
        return 2.0 * q / (alpha + std::sqrt(disc > 0.0 ? disc : 0.0));
    };
    const double* t = torque_;
    double tq = solve(j);
    if (!(tq >= t[j] && tq <= t[j + 1])) [[unlikely]] {  // the table's guess is one cell off (rare)
        j = tq < t[j] ? (j > 0 ? j - 1 : j) : (j < last_cell_ ? j + 1 : j);
        tq = solve(j);
        tq = tq < t[j] ? t[j] : (tq > t[j + 1] ? t[j + 1] : tq);
    }
    return tq;
}

}  // namespace detail

OopOptions oop_options(const SeriesCar& car, OopTarget target) {
    OopOptions o;
    o.target = target;
    o.blend_speed = target == OopTarget::fuel ? car.oop_blend_speed : car.oop_nox_blend_speed;
    return o;
}

namespace {

inline double lo(double a, double b) { return a < b ? a : b; }
inline double hi(double a, double b) { return a > b ? a : b; }
inline double lerp(double a, double b, double w) { return a + w * (b - a); }

/// The speed of a rising line of electric powers `p` at speeds `w` for power `x`, held within its ends.
double line_speed_at(const double* p, const double* w, int n, double x) {
    if (x <= p[0]) return w[0];
    if (x >= p[n - 1]) return w[n - 1];
    const int i = static_cast<int>(std::upper_bound(p, p + n, x) - p) - 1;
    const double f = (x - p[i]) / (p[i + 1] - p[i]);
    return w[i] + f * (w[i + 1] - w[i]);
}

}  // namespace

/// SeriesRule with its hysteresis state; one copy per run.
struct SeriesTopology::RuleControl {
    SeriesRule rule;
    double sustain = 0;          ///< SOC to sustain
    double inv_energy = 0;       ///< 1/E_batt [1/J]
    double p_aux = 0;
    const double* line_p = nullptr;  ///< electric power along the line, rising [W]
    const double* line_w = nullptr;  ///< the speeds [rad/s]
    int line_n = 0;
    bool on = false;

    double operator()(const SeriesNow& now, const Step& s) {
        const double soc = now.soc;
        const double ref = sustain - rule.regen_credit * s.kinetic_credit * inv_energy;  // Eq. 3.28
        const double demand = s.p_el + p_aux;
        // What the generator should give to steer the SOC to its reference.
        const double need = demand + rule.soc_gain_w * (ref - soc);
        if (on) {
            // Stop once the SOC has passed the band, or when the battery can steer it alone
            // (braking, or a SOC just above its reference): the engine's least power would
            // otherwise charge on top of the regeneration and overshoot.
            if (demand < rule.start_above_w && (soc > ref + rule.soc_band || need <= 0)) on = false;
        } else if (soc < ref - rule.soc_band || demand > rule.start_above_w) {
            on = true;
        }
        if (!on) return 0.0;
        const double p = std::max(need, rule.min_power_w);
        return line_speed_at(line_p, line_w, line_n, p);
    }
};

/// The maps the kernel reads at the control's speed, resampled onto one speed grid so that one
/// location serves them (exact where the maps' speed nodes lie on that grid, see
/// resampling_exact()). A function of the engine's and the generator's maps and the OOP cube
/// alone, so problems over one car and cube share them (speed_maps()): immutable once built.
struct SeriesTopology::SpeedMaps {
    Axis speed_grid;                       ///< the OOP cube's speed axis, refined to hold the maps' nodes
    bool resampling_exact = false;
    std::vector<double> oop_torque;        ///< OOP torque [ω][dω/dt][θ]
    int oop_na = 0, oop_nt = 0;
    std::vector<double> oop_warm;          ///< its slice at θ_warm [ω][dω/dt]
    std::vector<double> speed_curves;      ///< per node: T_max, T_mot, T_fr,extra, T_EM2,gen,max
    Table2DSet<2> fuel_nox;                ///< engine fuel and NOx [ω][T]
    Table2D generator_efficiency;          ///< EM2 ε [ω][T_EM2]
    detail::GeneratorInverse generator_inverse;  ///< EM2 curtailed to the battery's charge limit
    std::vector<double> line_power, line_speed;  ///< optimal operating line, power rising (rule)
    LineBest line_best;

    SpeedMaps(const SeriesCar& car, const OopCube& cube);
};

/// The kernel's locators and constants, built once per problem.
struct SeriesTopology::Lookups {
    // Copies of the axes the kernel locates on (clamped): no pointer into the problem, which may be moved.
    Axis speed, engine_torque, m1_torque, m2_torque, oop_acc, oop_temp, friction;
    double inv_dt = 1, half_inertia = 0, rot_half_inertia = 0, idle = 0, w_max = 0, th_warm = 0, p_aux = 0;
    bool qs = false;
    // The shared speed maps, held by the problem (maps_): their arrays, and the tables as copies
    // (which share their values), read here rather than through a further pointer.
    const double* oop_torque = nullptr;
    const double* oop_warm = nullptr;
    const double* curves = nullptr;
    int oop_na = 0, oop_nt = 0;
    Table2DSet<2> fuel_nox;
    Table2D generator_efficiency;
    detail::GeneratorInverse generator_inverse;  // a copy: its tables one load away
};

/// One step's engine–generator pair and bus, as apply() leaves them.
struct SeriesTopology::Applied {
    double w = 0;                ///< the speed clamped into [0, ω_max]
    double torque = 0, fuel = 0, nox = 0;
    double p2m = 0, p2e = 0;     ///< EM2 mechanical and electric power, motoring positive [W]
    double p_rot = 0, e_now = 0; ///< shaft power into its rotational energy [W], that energy at the step's end [J]
    double p_batt = 0;           ///< battery terminal power, within the discharge limit [W]
    double short_w = 0;          ///< bus power beyond the discharge limit [W]
    bool on = false;
};

SeriesTopology::SeriesTopology(SeriesCar car, Cycle cycle, HybridOptions options, Extra oop)
    : HybridCore(std::move(car), std::move(cycle), options), oop_(std::move(oop)) {
    const auto& e = car_.engine;
    if (!oop_) {
        const auto& obj = options_.objective;
        const OopTarget target = obj.nox_weight > 0 && obj.fuel_weight == 0 ? OopTarget::nox : OopTarget::fuel;
        oop_ = OopCube::cached(e, car_.generator, oop_options(car_, target));  // a second problem over the car reuses it
    } else {
        const double inertia = e.inertia + car_.generator.inertia;
        if (std::abs(oop_->inertia() - inertia) > 1e-12 * std::max(1.0, inertia) ||
            std::abs(oop_->idle_speed() - e.idle_speed) > 1e-9 ||
            oop_->speed_axis().back() > std::min(e.max_speed(), car_.generator.max_speed()) + 1e-9)
            throw InputError("oop", "cube", "was generated for another engine–generator pair than the car's");
    }
    w_max_ = oop_->speed_axis().back();
    build();
}

SeriesTopology::SpeedMaps::SpeedMaps(const SeriesCar& car, const OopCube& cube) {
    const auto& e = car.engine;
    const auto& m2 = car.generator;
    // The kernel's speed grid: the cube's speed axis, refined by the least factor (up to 16)
    // that puts every speed node of the engine's and the generator's maps on it; the maps
    // resampled there are then the same piecewise-linear functions of speed.
    const Axis& cs = cube.speed_axis();
    auto on_grid = [&](const std::vector<double>& nodes, double h) {
        for (double x : nodes) {
            if (x < cs.front() - 1e-9 || x > cs.back() + 1e-9) continue;
            const double r = (x - cs.front()) / h;
            if (std::abs(r - std::round(r)) > 1e-6) return false;
        }
        return true;
    };
    std::vector<double> grid = cs.points();
    resampling_exact = false;
    if (cs.uniform()) {
        const double h = (cs.back() - cs.front()) / (cs.size() - 1);
        for (int m = 1; m <= 16 && !resampling_exact; ++m)
            if (on_grid(e.fuel.x().points(), h / m) && on_grid(m2.efficiency.x().points(), h / m)) {
                resampling_exact = true;
                const int nodes = (cs.size() - 1) * m + 1;
                grid.resize(static_cast<std::size_t>(nodes));
                for (int k = 0; k < nodes; ++k)
                    grid[static_cast<std::size_t>(k)] = k == nodes - 1 ? cs.back() : cs.front() + h / m * k;
            }
    } else {
        auto member = [&](const std::vector<double>& nodes) {
            return std::all_of(nodes.begin(), nodes.end(), [&](double x) {
                return x < cs.front() - 1e-9 || x > cs.back() + 1e-9 ||
                       std::any_of(grid.begin(), grid.end(), [&](double g) { return std::abs(g - x) <= 1e-9 * std::max(1.0, x); });
            });
        };
        resampling_exact = member(e.fuel.x().points()) && member(m2.efficiency.x().points());
    }
    speed_grid = Axis(grid, "series kernel speed grid");
    const int nw = speed_grid.size();
    oop_na = cube.acceleration_axis().size();
    oop_nt = cube.temperature_axis().size();
    oop_torque.resize(static_cast<std::size_t>(nw) * oop_na * oop_nt);
    speed_curves.resize(static_cast<std::size_t>(nw) * 4);
    const Axis& et = e.fuel.y();
    const Axis& gt = m2.efficiency.y();
    std::vector<double> fuel(static_cast<std::size_t>(nw) * et.size()), nox(fuel.size());
    std::vector<double> eta(static_cast<std::size_t>(nw) * gt.size());
    for (int i = 0; i < nw; ++i) {
        const double w = speed_grid[i];
        // The cube's nodes in dω/dt and θ, interpolated in ω only (a table position must not sit
        // on an axis' last node: its cell's far side would be read).
        const AxisPos cp = cs.locate(w, OutOfRange::clamp);
        const Table3D& cube_t = cube.torque_table();
        for (int j = 0; j < oop_na; ++j)
            for (int t = 0; t < oop_nt; ++t)
                oop_torque[(static_cast<std::size_t>(i) * oop_na + j) * oop_nt + t] =
                    lerp(cube_t.value(cp.i, j, t), cube_t.value(cp.i + 1, j, t), cp.w);
        double* c = speed_curves.data() + static_cast<std::size_t>(i) * 4;
        c[0] = e.max_torque(w);
        c[1] = e.motoring_torque(w);
        c[2] = e.warmup.cold_friction_torque(w);
        c[3] = m2.max_generator_torque(w);
        for (int j = 0; j < et.size(); ++j) {
            fuel[static_cast<std::size_t>(i) * et.size() + j] = e.fuel(w, et[j]);
            nox[static_cast<std::size_t>(i) * et.size() + j] = e.nox(w, et[j]);
        }
        for (int j = 0; j < gt.size(); ++j) eta[static_cast<std::size_t>(i) * gt.size() + j] = m2.efficiency(w, gt[j]);
    }
    const Table2D fuel_map(speed_grid, et, std::move(fuel)), nox_map(speed_grid, et, std::move(nox));
    fuel_nox = Table2DSet<2>({&fuel_map, &nox_map});
    generator_efficiency = Table2D(speed_grid, gt, std::move(eta));
    const AxisPos warm = cube.temperature_axis().locate(e.warmup.warm_temperature_k, OutOfRange::clamp);
    oop_warm.resize(static_cast<std::size_t>(nw) * oop_na);
    for (int i = 0; i < nw; ++i) {
        const AxisPos cp = cs.locate(speed_grid[i], OutOfRange::clamp);
        const Table3D& cube_t = cube.torque_table();
        for (int j = 0; j < oop_na; ++j) {
            auto at_warm = [&](int si) { return lerp(cube_t.value(si, j, warm.i), cube_t.value(si, j, warm.i + 1), warm.w); };
            oop_warm[static_cast<std::size_t>(i) * oop_na + j] = lerp(at_warm(cp.i), at_warm(cp.i + 1), cp.w);
        }
    }
    generator_inverse = detail::GeneratorInverse(generator_efficiency);

    // The optimal operating line for the rule, kept where its electric power rises.
    line_power.clear();
    line_speed.clear();
    for (const auto& p : cube.line()) {
        if (!line_power.empty() && !(p.electric_power > line_power.back())) continue;
        line_power.push_back(p.electric_power);
        line_speed.push_back(p.speed);
    }
    // The line's best points for the strategies (SPEC §6.2–6.3).
    line_best = {};
    for (const auto& p : cube.line()) {
        if (p.electric_power <= 0) continue;
        if (p.fuel_rate > 0 && p.electric_power / (p.fuel_rate * e.lhv_j_per_kg) > line_best.best_efficiency) {
            line_best.best_efficiency = p.electric_power / (p.fuel_rate * e.lhv_j_per_kg);
            line_best.best_power = p.electric_power;
        }
        if (p.nox_rate > 0 && p.electric_power / p.nox_rate > line_best.best_power_per_nox) {
            line_best.best_power_per_nox = p.electric_power / p.nox_rate;
            line_best.best_nox_power = p.electric_power;
        }
    }
}

namespace {
/// The speed maps of recent (car maps, cube) pairs, the most recently used first. An entry holds
/// the cube and copies of the tables it was made from, so that their storage outlives it and
/// the identity of that storage names the same values for as long as the entry lives.
class SpeedMapsCache {
public:
    using Maps = SeriesTopology::SpeedMaps;
    std::shared_ptr<const Maps> get(const SeriesCar& car, const std::shared_ptr<const OopCube>& cube) {
        Key key{car, cube};
        {
            const std::lock_guard lock(mutex_);
            for (auto it = entries_.begin(); it != entries_.end(); ++it)
                if (it->first.same(key)) {
                    entries_.splice(entries_.begin(), entries_, it);
                    return entries_.front().second;
                }
        }
        auto maps = std::make_shared<const Maps>(car, *cube);
        const std::lock_guard lock(mutex_);
        entries_.emplace_front(std::move(key), maps);
        if (entries_.size() > capacity) entries_.pop_back();
        return maps;
    }

private:
    /// What the speed maps read: the engine's and the generator's maps, the engine's heating
    /// value (the line's best points) and warm temperature (the cube's warm slice), the cube.
    struct Key {
        std::shared_ptr<const OopCube> cube;
        Table2D fuel, nox, generator_efficiency;
        Table1D full_load, motoring, cold_friction, generator_limit;
        double lhv, warm;
        Key(const SeriesCar& car, std::shared_ptr<const OopCube> c)
            : cube(std::move(c)), fuel(car.engine.fuel), nox(car.engine.nox), generator_efficiency(car.generator.efficiency),
              full_load(car.engine.full_load), motoring(car.engine.motoring),
              cold_friction(car.engine.warmup.cold_friction_torque), generator_limit(car.generator.max_generating_torque),
              lhv(car.engine.lhv_j_per_kg), warm(car.engine.warmup.warm_temperature_k) {}
        bool same(const Key& o) const {
            auto values = [](const auto& t) { return t.values().data(); };
            return cube == o.cube && values(fuel) == values(o.fuel) && values(nox) == values(o.nox) &&
                   values(generator_efficiency) == values(o.generator_efficiency) &&
                   values(full_load) == values(o.full_load) && values(motoring) == values(o.motoring) &&
                   values(cold_friction) == values(o.cold_friction) &&
                   values(generator_limit) == values(o.generator_limit) &&
                   std::bit_cast<std::uint64_t>(lhv) == std::bit_cast<std::uint64_t>(o.lhv) &&
                   std::bit_cast<std::uint64_t>(warm) == std::bit_cast<std::uint64_t>(o.warm);
        }
    };
    static constexpr std::size_t capacity = 8;
    std::mutex mutex_;
    std::list<std::pair<Key, std::shared_ptr<const Maps>>> entries_;
};
}  // namespace

std::shared_ptr<const SeriesTopology::SpeedMaps> SeriesTopology::speed_maps(const SeriesCar& car,
                                                                            const std::shared_ptr<const OopCube>& cube) {
    static SpeedMapsCache cache;
    return cache.get(car, cube);
}

void SeriesTopology::build() {
    const auto& e = car_.engine;
    const auto& m = car_.traction;
    const auto& body = car_.body;
    const double dt = cycle_.dt;
    const double radius = car_.wheel.dynamic_radius;
    const double ratio = car_.final_drive_ratio;
    const double eps_fd = car_.final_drive_efficiency;
    const double regen = car_.regen_share;
    const int n = cycle_.steps();
    steps_.assign(static_cast<std::size_t>(n), Step{});
    const auto road = road_demand();
    fixed_not_supplied_ = 0;
    fixed_traction_short_ = 0;

    const Axis& machine_torque_axis = m.efficiency.y();
    for (int k = 0; k < n; ++k) {
        Step& s = steps_[static_cast<std::size_t>(k)];
        const auto& r = road[static_cast<std::size_t>(k)];
        s.v = r.v;
        s.p_wheel = r.p_wheel;
        s.hi = w_max_;  // from 0 (engine off) to the cube's top speed
        s.kinetic_credit = 0.5 * body.equivalent_mass() * s.v * s.v;
        if (r.standstill) continue;

        s.w_m = s.v / radius * ratio;
        s.inv_w_m = s.w_m > 0 ? 1.0 / s.w_m : 0.0;
        const bool in_range = s.w_m <= m.max_speed();
        const double w_m_clamped = std::min(s.w_m, m.max_speed());
        const detail::MachineAt at = detail::machine_at(m, w_m_clamped);
        s.machine_speed_pos = at.speed_pos;
        const double t_motor = in_range ? at.t_motor : 0.0;
        const double t_generator = in_range ? at.t_generator : 0.0;
        auto electric = [&](double p) {
            const double eta =
                m.efficiency.at(s.machine_speed_pos, machine_torque_axis.locate(p * s.inv_w_m, OutOfRange::clamp));
            return p >= 0 ? p / eta : p * eta;  // Eq. 3.1/3.2
        };
        if (s.p_wheel >= 0) {
            s.kind = Kind::traction;
            const double p_need = s.p_wheel / eps_fd;
            s.p_mech = std::min(p_need, t_motor * s.w_m);
            s.p_short = p_need - s.p_mech;
            fixed_not_supplied_ += s.p_short * dt;
            fixed_traction_short_ += std::min(s.p_short, s.p_wheel) * dt;
            fixed_audit_.final_drive_losses += (p_need - s.p_wheel) * dt;
        } else {
            s.kind = Kind::braking;
            s.p_mech = std::max(regen * s.p_wheel * eps_fd, -t_generator * s.w_m);
            s.p_brake = s.p_mech / eps_fd - s.p_wheel;
            fixed_audit_.friction_brakes += s.p_brake * dt;
            fixed_audit_.final_drive_losses += (s.p_mech - s.p_mech / eps_fd) * dt;
        }
        s.p_el = electric(s.p_mech);
        fixed_audit_.machine_losses += std::abs(s.p_el - s.p_mech) * dt;
    }

    maps_ = speed_maps(car_, oop_);
    const SpeedMaps& maps = *maps_;
    const OopCube& cube = *oop_;
    const auto& m2 = car_.generator;

    auto l = std::make_shared<Lookups>();
    l->speed = maps.speed_grid;
    l->engine_torque = e.fuel.y();
    l->m1_torque = m.efficiency.y();
    l->m2_torque = m2.efficiency.y();
    l->oop_acc = cube.acceleration_axis();
    l->oop_temp = cube.temperature_axis();
    l->friction = friction_factor_.axis();
    l->inv_dt = 1.0 / dt;
    l->half_inertia = 0.5 * (e.inertia + m2.inertia);
    l->qs = options_.quasi_static;
    l->rot_half_inertia = l->qs ? 0.0 : l->half_inertia;  // quasi-static: no shaft energy
    l->idle = e.idle_speed;
    l->w_max = w_max_;
    l->th_warm = e.warmup.warm_temperature_k;
    l->p_aux = car_.auxiliary_power;
    l->oop_torque = maps.oop_torque.data();
    l->oop_warm = maps.oop_warm.data();
    l->curves = maps.speed_curves.data();
    l->oop_na = maps.oop_na;
    l->oop_nt = maps.oop_nt;
    l->fuel_nox = maps.fuel_nox;
    l->generator_efficiency = maps.generator_efficiency;
    l->generator_inverse = maps.generator_inverse;
    lookups_ = std::move(l);
}

bool SeriesTopology::resampling_exact() const { return maps_->resampling_exact; }
const SeriesTopology::LineBest& SeriesTopology::line_best() const { return maps_->line_best; }

double SeriesTopology::line_speed(double p_el) const {
    return line_speed_at(maps_->line_power.data(), maps_->line_speed.data(), static_cast<int>(maps_->line_power.size()), p_el);
}

SeriesTopology::State SeriesTopology::initial_state() const {
    const double amb = options_.sim.ambient_k;
    State st{options_.sim.hot_start || options_.quasi_static ? car_.engine.warmup.warm_temperature_k : amb, {}, false, 0.0, 0.0};
    st.battery.soc = soc_start_;
    st.battery.temperature = amb;
    return st;
}

auto SeriesTopology::make_rule(const SeriesRule& rule) const -> RuleControl {
    RuleControl c;
    c.rule = rule;
    const auto& l = car_.battery.layout();
    // Never sustain inside the lower derating band, where the battery gives no power (a car
    // started at its SOC floor would otherwise never charge).
    c.sustain = !std::isnan(rule.sustain_soc) ? rule.sustain_soc : std::max(soc_target_, l.soc_min + l.soc_derating_band);
    c.inv_energy = 1.0 / car_.battery.nominal_energy_j();
    c.p_aux = car_.auxiliary_power;
    c.line_p = maps_->line_power.data();
    c.line_w = maps_->line_speed.data();
    c.line_n = static_cast<int>(maps_->line_power.size());
    return c;
}

// The engine–generator pair at the asked speed, then the bus: the arithmetic every step of the
// kernel runs and candidate() repeats, so that a strategy weighs exactly what will happen.
[[gnu::always_inline]] inline SeriesTopology::Applied SeriesTopology::apply(const Lookups& l, double w_req, double th_e,
                                                                          double w_prev, double e_prev,
                                                                          const PackKernel::Point& lim, double p_el1,
                                                                          double& saturated, double& released) const {
    const double dt = cycle_.dt;
    const double* oop_t = l.oop_torque;
    const double* oop_warm = l.oop_warm;
    const double* curves = l.curves;
    const int oop_na = l.oop_na;
    const std::ptrdiff_t oop_sj = l.oop_nt, oop_si = static_cast<std::ptrdiff_t>(oop_na) * l.oop_nt;
    Applied a;
    const double w = lo(hi(w_req, 0.0), l.w_max);
    if (w != w_req) [[unlikely]]
        saturated += l.half_inertia * std::abs(w_req * w_req - w * w);
    a.w = w;
    a.on = w >= l.idle;
    if (a.on) {  // the operating point the OOP asks for: independent of the battery's state
        const double inv_w = 1.0 / w;
        a.e_now = l.rot_half_inertia * w * w;
        a.p_rot = (a.e_now - e_prev) * l.inv_dt;  // spin-up from rest after a start (0 when quasi-static)
        // One location on the kernel's speed grid serves every map read at ω.
        const AxisPos pw = l.speed.locate(w, OutOfRange::clamp);
        const double* sc = curves + static_cast<std::ptrdiff_t>(pw.i) * 4;  // T_max, T_mot, T_fr,extra, T_gen,max
        // OOP torque (trilinear over ω, dω/dt, θ; clamped at the cube's edges), within full
        // load. Once warm the cube's warm slice (bilinear) serves, and there is no cold friction.
        const AxisPos pa = l.oop_acc.locate(l.qs ? 0.0 : (w - w_prev) * l.inv_dt, OutOfRange::clamp);
        double t_oop, fr = 0;
        if (th_e < l.th_warm) {
            const AxisPos pt = l.oop_temp.locate(th_e, OutOfRange::clamp);
            fr = lerp(sc[2], sc[6], pw.w) * friction_factor_.at(l.friction.locate(th_e, OutOfRange::clamp));
            const double* c = oop_t + pw.i * oop_si + pa.i * oop_sj + pt.i;
            const double c0 = lerp(lerp(c[0], c[oop_si], pw.w), lerp(c[oop_sj], c[oop_si + oop_sj], pw.w), pa.w);
            const double c1 =
                lerp(lerp(c[1], c[oop_si + 1], pw.w), lerp(c[oop_sj + 1], c[oop_si + oop_sj + 1], pw.w), pa.w);
            t_oop = lerp(c0, c1, pt.w);
        } else {
            const double* c = oop_warm + pw.i * oop_na + pa.i;
            t_oop = lerp(lerp(c[0], c[oop_na], pw.w), lerp(c[1], c[oop_na + 1], pw.w), pa.w);
        }
        double torque = lo(t_oop, lerp(sc[0], sc[4], pw.w));
        // The generator's torque limit: −T_EM2 = T − p_rot/ω ≤ T_gen,max(ω).
        const double t_cap = lerp(sc[3], sc[7], pw.w) + a.p_rot * inv_w;
        if (torque > t_cap) [[unlikely]] {
            const double cut = hi(t_cap, 0.0);
            saturated += (torque - cut) * w * dt;
            torque = cut;
        }
        double p2m = a.p_rot - torque * w;
        const double t_overrun = lerp(sc[1], sc[5], pw.w) - fr;  // at or below: fuel cut off

        // Curtail the generator to the battery's charge limit: the bus takes exactly the limit
        // (EM2's torque for it from its map), the engine torque at this speed follows, down to
        // the engine's drag in overrun; rotational energy released beyond what the drag and the
        // battery take is dissipated. The engine power cut counts as saturated.
        // (P_EM2,mech ≥ P_floor already keeps P_EM2,el = ε·P_EM2,mech ≥ P_floor.)
        const double p2e_floor = lo(-lim.charge - l.p_aux - p_el1, 0.0);
        bool curtailed = false;
        double p2e = 0;
        if (p2m < p2e_floor) [[unlikely]] {
            const double t2 = l.generator_inverse.torque(pw, p2e_floor, inv_w);
            if (p2m * inv_w < t2) {
                curtailed = true;
                const double t_cut = hi(a.p_rot * inv_w - t2, t_overrun);
                saturated += (torque - t_cut) * w * dt;
                torque = t_cut;
                const double p2m_c = t2 * w;
                released += hi(p2m_c - (a.p_rot - torque * w), 0.0) * dt;
                p2m = p2m_c;
                p2e = p2e_floor;
            }
        }
        if (!curtailed) {
            const double eta = l.generator_efficiency.at(pw, l.m2_torque.locate(p2m * inv_w, OutOfRange::clamp));
            p2e = p2m * eta;  // EM2 electric, motoring positive (Eq. 3.13, generating: Eq. 3.2)
            if (p2m > 0) [[unlikely]]
                p2e = p2m / eta;  // the spin-up beyond the engine's work: EM2 motors (Eq. 3.1)
        }
        const auto fn = l.fuel_nox.at(pw, l.engine_torque.locate(torque + fr, OutOfRange::clamp));
        const bool firing = torque > t_overrun;
        a.fuel = firing ? hi(fn[0], 0.0) : 0.0;
        a.nox = firing ? hi(fn[1], 0.0) : 0.0;
        a.torque = torque;
        a.p2m = p2m;
        a.p2e = p2e;
    }
    // DC bus (Eq. 3.15): traction machine, generator, auxiliaries; the battery within its limit.
    const double p_batt = p_el1 + a.p2e + l.p_aux;
    a.short_w = hi(p_batt - lim.discharge, 0.0);
    a.p_batt = p_batt - a.short_w;
    return a;
}

SeriesCandidate SeriesTopology::candidate(const SeriesNow& now, double w) const {
    if (now.k < 0 || now.k >= steps()) throw InputError("candidate", "k", "must be a step of the cycle");
    const Lookups& l = *lookups_;
    double saturated = 0, released = 0;
    const double e_prev = l.rot_half_inertia * now.engine_speed * now.engine_speed;  // as the kernel keeps it
    const Applied a = apply(l, w, now.engine_temperature, now.engine_speed, e_prev, now.battery, now.p_traction,
                            saturated, released);
    SeriesCandidate c;
    c.engine_on = a.on;
    c.w = a.on ? a.w : 0.0;
    c.fuel = a.fuel;
    c.nox = a.nox;
    c.p_ice = a.torque * a.w;
    c.p_gen = -a.p2e;
    c.p_inertia = a.on ? a.p_rot : 0.0;
    c.p_batt = a.p_batt;
    c.not_supplied = a.short_w;
    c.p_chem = detail::candidate_chemical_power(now.battery, now.v_ct, a.p_batt, c.not_supplied);
    return c;
}

template <bool Full, class Control>
[[gnu::always_inline]] inline SeriesTopology::Flows SeriesTopology::step(int k, const Step& s, State& st, const Battery::State& batt,
                                                                         const PackKernel::Point& lim, Control& control,
                                                                         Scratch& sc, double& saturated) const {
    const double dt = sc.dt, p_aux = sc.p_aux;
    const Lookups& l = *lookups_;
    Flows f;

    // EM1: the precomputed demand; regeneration within the battery's charge limit.
    double p_m1 = s.p_mech, p_el1 = s.p_el, p_brake = s.p_brake;
    if (s.kind == Kind::braking && p_el1 + p_aux < -lim.charge) [[unlikely]] {
        // The battery takes exactly its limit; EM1's shaft power follows from its efficiency
        // there (a fixed point on ε_EM1, off the SOC's dependency chain).
        const double inv_eps_fd = 1.0 / car_.final_drive_efficiency;
        const double el_new = lo(-lim.charge - p_aux, 0.0);
        double eta = p_el1 / p_m1;
        for (int it = 0; it < 2; ++it)
            eta = car_.traction.efficiency.at(s.machine_speed_pos, l.m1_torque.locate(el_new / eta * s.inv_w_m, OutOfRange::clamp));
        const double p_new = el_new / eta;
        const double dp = p_new - p_m1;
        if constexpr (Full) {
            sc.em1_loss_delta += (std::abs(el_new - p_new) - std::abs(p_el1 - p_m1)) * dt;
            sc.brake_delta += dp * inv_eps_fd * dt;
            sc.final_drive_delta += dp * (1.0 - inv_eps_fd) * dt;
        }
        p_brake += dp * inv_eps_fd;
        p_m1 = p_new;
        p_el1 = el_new;
    }

    // The engine–generator pair at the requested speed, and the bus.
    const double w_req =
        control(SeriesNow{k, batt.soc, st.engine_temperature, batt.v_ct, st.shaft_speed, lim, p_el1, p_el1 + p_aux}, s);
    const Applied a = apply(l, w_req, st.engine_temperature, st.shaft_speed, st.shaft_energy, lim, p_el1, saturated, sc.speed_j);
    if constexpr (Full)
        if (!a.on && st.engine_on) sc.speed_j += st.shaft_energy;  // the stopping engine's rotational energy is dissipated
    st.shaft_energy = a.on ? a.e_now : 0.0;
    st.shaft_speed = a.on ? a.w : 0.0;
    st.engine_on = a.on;
    if constexpr (Full) sc.generator_loss_j += (a.p2e - a.p2m) * dt;
    f.fuel = a.fuel;
    f.nox = a.nox;
    f.p_ice = a.torque * a.w;
    f.p_batt = a.p_batt;
    f.short_w = a.short_w;
    f.w = a.w;
    f.torque = a.torque;
    f.p_m1 = p_m1;
    f.p_el1 = p_el1;
    f.p_brake = p_brake;
    f.on = a.on;
    return f;
}

[[gnu::always_inline]] inline void SeriesTopology::record(History& h, std::size_t i, const Step& /*s*/,
                                                          const Flows& f, const State& /*st*/) const {
    constexpr double nan = std::numeric_limits<double>::quiet_NaN();
    h.brake_power_w[i] = f.p_brake;
    h.engine_speed_rad_s[i] = f.on ? f.w : 0.0;
    h.engine_torque_nm[i] = f.torque;
    h.gearbox_temperature_k[i] = nan;
    h.gearbox_efficiency[i] = nan;
    h.gear[i] = 0;
    h.engine_mode[i] = static_cast<int>(f.on ? EngineMode::drive : EngineMode::off);
    h.machine_power_w[i] = f.p_m1;
    h.machine_electric_power_w[i] = f.p_el1;
}

void SeriesTopology::finish(EnergyAudit& a, Totals& t, const Scratch& sc, const State& st) const {
    a.speed_changes = sc.speed_j;
    a.rotational = st.shaft_energy;  // the shaft at the end, against a stopped engine at the start
    a.machine_losses += sc.em1_loss_delta + sc.generator_loss_j;
    a.friction_brakes += sc.brake_delta;
    a.final_drive_losses += sc.final_drive_delta;
    t.final_gearbox_temperature_k = std::numeric_limits<double>::quiet_NaN();  // no gearbox
}

template class HybridProblem<SeriesTopology>;

}  // namespace hev
