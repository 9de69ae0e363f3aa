#include "hev/forward/cvode.hpp"

#include "integrator.hpp"

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "hev/units.hpp"

namespace hev {

void ForwardHistory::resize(std::size_t n) {
    for (auto* v : {&time_s, &target_speed_m_s, &speed_m_s, &accelerator, &brake, &engine_speed_rad_s,
                    &engine_torque_nm, &fuel_rate_kg_s, &nox_rate_kg_s, &engine_temperature_k,
                    &gearbox_temperature_k, &fuel_kg})
        v->assign(n, 0.0);
    gear.assign(n, 0);
    engine_mode.assign(n, 0);
}

namespace {

// ---------------------------------------------------------------------------------------------
// The model: right-hand side of the forward car, free of SUNDIALS.
// ---------------------------------------------------------------------------------------------

enum State : int {
    kSpeed, kIntegral, kEngineTemp, kGearboxTemp, kFuel, kNox, kDistance, kWork, kBrake, kGearboxLoss, kStates
};
using Vector = std::array<double, kStates>;

/// What holds over one cycle step [t_k, t_k+1].
struct StepSetup {
    int k = 0;
    double t0 = 0;
    double v0 = 0, accel = 0;      ///< trace: v*(t) = v0 + accel·(t − t0)
    double grade = 0;              ///< [rad]
    EngineMode mode = EngineMode::idle;
    int gear = -1;                 ///< from 0; −1 with the clutch open
    bool cutoff = false;           ///< overrun fuel cut-off allowed (the kernel's choice for the step)
    double p_fixed = 0;            ///< auxiliaries + speed-jump supply [W]
};

/// Shaft speeds for a vehicle speed in the step's gear and mode.
struct Shafts {
    double k = 0;                  ///< ω_in/v [1/m]
    double w_in = 0, w_e = 0;      ///< gearbox input, engine [rad/s]
    double w_map = 0;              ///< ω_e held within the engine map's speed range
    double j_engine = 0;           ///< engine inertia turning with the input shaft [kg·m²]
    double j_total = 0;            ///< J = I_in + j_engine
};

struct TorqueRange {
    double lo = 0, hi = 0;         ///< brake torque at APP = 0 and APP = 1 [N·m]
};

/// Vehicle acceleration with the clutch engaged and the torque at the gear mesh.
struct Motion {
    double accel = 0, t_mesh = 0, loss = 0;
    double mass = 0;  ///< M_eq + η·J·k²: what an extra force at the wheels accelerates [kg]
};

/// Everything the right-hand side evaluates at one instant.
struct Point {
    double target = 0, error = 0;
    Pedals pedals;
    double w_e = 0, torque = 0, fuel = 0, nox = 0, accel = 0, brake_force = 0, gb_loss = 0;
    Vector rate{};
};

bool engaged(EngineMode m) { return m == EngineMode::drive || m == EngineMode::slip; }

class ForwardModel {
public:
    ForwardModel(const ConventionalProblem& p, const ForwardOptions& o)
        : p_(p), car_(p.car()), o_(o), driver_(o.driver), m_eq_(car_.body.equivalent_mass()),
          brake_max_(o.max_brake_deceleration * car_.body.mass_kg) {}

    StepSetup setup(int k, double v, const StepSetup* previous) const;
    Point evaluate(const StepSetup& s, double t, const Vector& y) const;
    Vector initial_state() const;

private:
    Shafts shafts(const StepSetup& s, double v) const;
    double rotational_energy(const StepSetup& s, double v) const;
    TorqueRange torque_range(const StepSetup& s, const Shafts& sh, double theta_e) const;
    double efficiency(const StepSetup& s, const Shafts& sh, double t_clutch, double theta_gb) const;
    Motion solve_motion(const Shafts& sh, double t_avail, double f_ext, double eps) const;
    Motion engaged_motion(const StepSetup& s, const Shafts& sh, double t_avail, double f_ext,
                          double theta_gb) const;
    double wheel_force(const StepSetup& s, const Shafts& sh, double t_mesh, double accel, double theta_gb) const;
    double mesh_torque_for(const StepSetup& s, const Shafts& sh, double force, double accel,
                           double theta_gb) const;
    double feed_forward(const StepSetup& s, double t, double theta_e, double theta_gb) const;
    void powertrain(const StepSetup& s, double v, double theta_e, double theta_gb, Point& p) const;
    void hold(double v, double mass, Point& p) const;
    void rates(const Point& p, double v, double theta_e, double theta_gb, Vector& dy) const;
    double road_force(double v, double grade) const;
    double target(const StepSetup& s, double t) const { return std::max(0.0, s.v0 + s.accel * (t - s.t0)); }
    double friction_share(double v) const;

    const ConventionalProblem& p_;
    const ConventionalCar& car_;
    const ForwardOptions& o_;
    VirtualDriver driver_;
    double m_eq_, brake_max_;
};

Vector ForwardModel::initial_state() const {
    const auto& so = p_.options();
    Vector y{};
    y[kSpeed] = p_.cycle().speed.front();
    y[kEngineTemp] = so.hot_start ? car_.engine.warmup.warm_temperature_k : so.ambient_k;
    y[kGearboxTemp] = so.hot_start ? car_.gearbox.theta_2 : so.ambient_k;
    return y;
}

/// Gear and mode of the kernel's demand for step k; P_fixed = P_aux + max(0, ΔE_rot)/dt, where
/// ΔE_rot is the jump of ½·(I_ICE·ω_ICE² + I_in·ω_in²) at t_k from the previous step's kinematics.
StepSetup ForwardModel::setup(int k, double v, const StepSetup* previous) const {
    const auto& d = p_.demand()[static_cast<std::size_t>(k)];
    const Cycle& c = p_.cycle();
    StepSetup s;
    s.k = k;
    s.t0 = k * c.dt;
    s.v0 = c.speed[static_cast<std::size_t>(k)];
    s.accel = c.step_acceleration(k);
    s.grade = c.step_grade(k);
    s.mode = d.mode;
    s.gear = d.gear - 1;
    if (o_.clutch_open && engaged(s.mode)) s.mode = EngineMode::idle;
    if (!engaged(s.mode)) s.gear = -1;
    s.cutoff = s.mode == EngineMode::drive && d.cutoff;
    if (s.mode == EngineMode::off) return s;
    s.p_fixed = car_.auxiliary_power;
    if (previous) s.p_fixed += std::max(0.0, rotational_energy(s, v) - rotational_energy(*previous, v)) / c.dt;
    return s;
}

/// ω_in = k·v; ω_ICE = ω_in (drive), max(ω_in, ω_engage) (slip), ω_idle (idle), 0 (off).
Shafts ForwardModel::shafts(const StepSetup& s, double v) const {
    const auto& e = car_.engine;
    Shafts sh;
    if (s.mode == EngineMode::idle) sh.w_e = sh.w_in = e.idle_speed;  // as the kernel: the input shaft idles too
    if (engaged(s.mode)) {
        sh.k = car_.overall_ratio(s.gear) / car_.wheel.dynamic_radius;
        sh.w_in = sh.k * std::max(v, 0.0);
        const bool follows = s.mode == EngineMode::drive || sh.w_in >= car_.clutch_engage_speed;
        sh.w_e = follows ? sh.w_in : car_.clutch_engage_speed;
        sh.j_engine = follows ? e.inertia : 0.0;
        sh.j_total = sh.j_engine + car_.gearbox.input_inertia;
    }
    sh.w_map = std::clamp(sh.w_e, e.min_speed(), e.max_speed());
    return sh;
}

double ForwardModel::rotational_energy(const StepSetup& s, double v) const {
    if (s.mode == EngineMode::off) return 0.0;
    const Shafts sh = shafts(s, v);
    return 0.5 * (car_.engine.inertia * sh.w_e * sh.w_e + car_.gearbox.input_inertia * sh.w_in * sh.w_in);
}

/// T_lo = T_mot(ω) − ΔT_fr(ω, θ) where the fuel may be cut off, else 0 (the engine keeps running
/// fuelled); T_hi = T_max(ω). The cut-off permission is the kernel's for the whole step (drive
/// with the step's mean engine speed above the cut-off speed), so both modes cut off alike and
/// the right-hand side does not switch inside the step.
TorqueRange ForwardModel::torque_range(const StepSetup& s, const Shafts& sh, double theta_e) const {
    const auto& e = car_.engine;
    TorqueRange r;
    r.lo = s.cutoff ? e.motoring_torque(sh.w_map) - e.cold_friction(sh.w_map, theta_e) : 0.0;
    r.hi = e.max_torque(sh.w_map);
    return r;
}

/// ε_gb(gear, |T_clutch|, ω_in, θ_gb), Eq. 3.9 (the kernel's map argument: the input-shaft torque).
double ForwardModel::efficiency(const StepSetup& s, const Shafts& sh, double t_clutch, double theta_gb) const {
    return car_.gearbox.efficiency(s.gear, t_clutch, sh.w_in, theta_gb);
}

/// M_eq·a = η·k·(T_avail − J·k·a) − F_ext solved for a, with η by the sign of T_mesh (Eq. 3.7, 3.10).
/// F_w = η·k·T_mesh is increasing in T_mesh, so exactly one branch is consistent.
Motion ForwardModel::solve_motion(const Shafts& sh, double t_avail, double f_ext, double eps) const {
    const double eta_fd = car_.final_drive_efficiency;
    auto branch = [&](double eta) {
        Motion m;
        m.accel = (eta * sh.k * t_avail - f_ext) / (m_eq_ + eta * sh.j_total * sh.k * sh.k);
        m.t_mesh = t_avail - sh.j_total * sh.k * m.accel;
        m.mass = m_eq_ + eta * sh.j_total * sh.k * sh.k;
        return m;
    };
    Motion m = branch(eps * eta_fd);
    if (m.t_mesh < 0) m = branch(1.0 / (eps * eta_fd));
    const double p_mesh = std::abs(m.t_mesh * sh.w_in);
    m.loss = m.t_mesh >= 0 ? p_mesh * (1.0 - eps) : p_mesh * (1.0 / eps - 1.0);
    return m;
}

/// The efficiency depends on the clutch torque T_avail − I_ICE·k·a, which depends on a: four
/// fixed-point sweeps (a contraction: the inertia terms are small against M_eq).
Motion ForwardModel::engaged_motion(const StepSetup& s, const Shafts& sh, double t_avail, double f_ext,
                                    double theta_gb) const {
    double eps = efficiency(s, sh, t_avail, theta_gb);
    Motion m;
    for (int it = 0; it < 4; ++it) {
        m = solve_motion(sh, t_avail, f_ext, eps);
        eps = efficiency(s, sh, t_avail - sh.j_engine * sh.k * m.accel, theta_gb);
    }
    return solve_motion(sh, t_avail, f_ext, eps);
}

/// F_w = η·k·T_mesh at acceleration a, with ε at the clutch torque T_mesh + I_in·k·a.
double ForwardModel::wheel_force(const StepSetup& s, const Shafts& sh, double t_mesh, double accel,
                                 double theta_gb) const {
    const double eps = efficiency(s, sh, t_mesh + car_.gearbox.input_inertia * sh.k * accel, theta_gb);
    const double eta = car_.final_drive_efficiency * eps;
    return sh.k * t_mesh * (t_mesh >= 0 ? eta : 1.0 / eta);
}

/// Inverse of wheel_force: T_mesh = F_w/(k·η) with ε at the resulting clutch torque (six sweeps,
/// as the kernel's fixed point).
double ForwardModel::mesh_torque_for(const StepSetup& s, const Shafts& sh, double force, double accel,
                                     double theta_gb) const {
    const double eta_fd = car_.final_drive_efficiency;
    double t_mesh = force / sh.k;
    for (int it = 0; it < 6; ++it) {
        const double eps = efficiency(s, sh, t_mesh + car_.gearbox.input_inertia * sh.k * accel, theta_gb);
        t_mesh = force >= 0 ? force / (sh.k * eps * eta_fd) : force * eps * eta_fd / sh.k;
    }
    return t_mesh;
}

/// u_ff: the pedal that holds the trace. F_need = M_eq·a* + F_road(v*, α) at the target;
/// clutch engaged: T_ICE* = T_mesh(F_need) + J·k·a* + P_fixed/ω, u_ff = (T_ICE* − T_lo)/(T_hi − T_lo)
/// when T_ICE* ≥ T_lo, else −(F_w(T_lo) − F_need)/F_brake,max; clutch open: min(F_need, 0)/F_brake,max.
double ForwardModel::feed_forward(const StepSetup& s, double t, double theta_e, double theta_gb) const {
    const double v = target(s, t);
    const double need = m_eq_ * s.accel + road_force(v, s.grade);
    if (!engaged(s.mode)) return std::min(need, 0.0) / brake_max_;
    const Shafts sh = shafts(s, v);
    const TorqueRange r = torque_range(s, sh, theta_e);
    const double t_fixed = s.p_fixed / sh.w_map + sh.j_total * sh.k * s.accel;
    const double t_engine = mesh_torque_for(s, sh, need, s.accel, theta_gb) + t_fixed;
    if (t_engine >= r.lo) return (t_engine - r.lo) / (r.hi - r.lo);
    const double f_lo = wheel_force(s, sh, r.lo - t_fixed, s.accel, theta_gb);
    return -std::max(f_lo - need, 0.0) / brake_max_;
}

/// σ(v) = clamp(v/v_ε, −1, 1): rolling resistance and brakes, which oppose motion, build up
/// linearly below the standstill speed v_ε (regularized Coulomb friction). This keeps the
/// right-hand side Lipschitz at v = 0, where a switch would give CVODE an unbounded Jacobian.
double ForwardModel::friction_share(double v) const { return std::clamp(v / o_.standstill_speed_m_s, -1.0, 1.0); }

/// F_road(v, α) of Eq. 3.10 without the inertia term: k_R·M·g·cos α·σ(v) + ½·ρ·c_W·A·v·|v| + M·g·sin α.
double ForwardModel::road_force(double v, double grade) const {
    const RoadLoad f = car_.body.road_load(std::abs(v), 0.0, grade);
    return f.rolling * friction_share(v) + std::copysign(f.aero, v) + f.grade;
}

/// Engine operating point, fuel and NOx rates, and the vehicle acceleration for the pedals.
void ForwardModel::powertrain(const StepSetup& s, double v, double theta_e, double theta_gb, Point& p) const {
    const auto& e = car_.engine;
    p.brake_force = p.pedals.brake * brake_max_ * friction_share(v);
    const double f_ext = road_force(v, s.grade) + p.brake_force;
    if (!engaged(s.mode)) {
        p.accel = -f_ext / m_eq_;
        hold(v, m_eq_, p);
        if (s.mode == EngineMode::off) return;
        p.w_e = e.idle_speed;
        p.torque = s.p_fixed / e.idle_speed;
    } else {
        const Shafts sh = shafts(s, v);
        const TorqueRange r = torque_range(s, sh, theta_e);
        p.w_e = sh.w_e;
        p.torque = r.lo + p.pedals.accelerator * (r.hi - r.lo);
        const Motion m = engaged_motion(s, sh, p.torque - s.p_fixed / sh.w_map, f_ext, theta_gb);
        p.accel = m.accel;
        p.gb_loss = m.loss;
        hold(v, m.mass, p);
    }
    const double w = std::clamp(p.w_e, e.min_speed(), e.max_speed());
    p.fuel = e.fuel_rate(w, p.torque, theta_e);
    p.nox = e.nox_rate(w, p.torque, theta_e);
}

/// The driver's brake hold (driver.hpp): the brakes keep the car from rolling backwards, within
/// the brake force the pedal leaves. Near rest the shafts barely turn, so the gearbox loss and
/// mesh torque of the free motion stand.
void ForwardModel::hold(double v, double mass, Point& p) const {
    const double f = VirtualDriver::hold_force(v, p.accel, mass, o_.standstill_speed_m_s,
                                               brake_max_ - std::abs(p.brake_force));
    p.accel += f / mass;
    p.brake_force -= f;  // forward: against rolling back
}

/// Thermal states (SPEC §2.1, §2.4) and the quadratures.
void ForwardModel::rates(const Point& p, double v, double theta_e, double theta_gb, Vector& dy) const {
    const auto& wu = car_.engine.warmup;
    const auto& th = car_.gearbox.thermal;
    const double amb = p_.options().ambient_k;
    const double power = p.torque * p.w_e;
    const double heat = wu.heat_fraction * (p.fuel * car_.engine.lhv_j_per_kg - power);
    double de = (heat - wu.heat_loss_w_per_k * (theta_e - amb)) / wu.thermal_capacity_j_per_k;
    if (theta_e >= wu.warm_temperature_k) de = std::min(de, 0.0);  // thermostat open
    const double k1 = th.engine_conductance_w_per_k;
    const double g = car_.gearbox.conductance(std::max(v, 0.0));
    dy[kSpeed] = p.accel;
    dy[kEngineTemp] = de;
    dy[kGearboxTemp] =
        (k1 * (theta_e - theta_gb) + p.gb_loss - (g - k1) * (theta_gb - amb)) / th.thermal_capacity_j_per_k;
    dy[kFuel] = p.fuel;
    dy[kNox] = p.nox;
    dy[kDistance] = v;
    dy[kWork] = power;
    dy[kBrake] = p.brake_force * v;
    dy[kGearboxLoss] = p.gb_loss;
}

/// Driver (Eq. 3.11 with feed-forward and anti-windup), powertrain, thermal and quadrature rates.
Point ForwardModel::evaluate(const StepSetup& s, double t, const Vector& y) const {
    Point p;
    const double v = y[kSpeed], theta_e = y[kEngineTemp], theta_gb = y[kGearboxTemp];
    p.target = target(s, t);
    p.error = p.target - v;
    if (o_.fixed_pedals) {
        p.pedals = *o_.fixed_pedals;
        p.rate[kIntegral] = p.error;
    } else if (s.v0 == 0.0 && s.accel == 0.0 && !engaged(s.mode)) {
        p.pedals = Pedals{0.0, 1.0};  // the trace stands still: the driver holds the brake, the integral rests
    } else {
        const double ff = o_.driver.feed_forward ? feed_forward(s, t, theta_e, theta_gb) : 0.0;
        const double u = driver_.command(p.error, y[kIntegral], ff);
        const double u_sat = VirtualDriver::saturate(u, engaged(s.mode) ? 1.0 : 0.0);
        p.pedals = VirtualDriver::pedals(u_sat);
        p.rate[kIntegral] = driver_.integral_rate(p.error, u, u_sat);
    }
    powertrain(s, v, theta_e, theta_gb, p);
    rates(p, v, theta_e, theta_gb, p.rate);
    return p;
}

/// Absolute tolerance per state = ForwardOptions::absolute_tolerance × this: the states' natural
/// units (m/s, m, K, K, g, mg, m, kJ, kJ, kJ), so that one number means the same for all of them.
Vector tolerance_scale() {
    Vector s{};
    s[kSpeed] = s[kIntegral] = s[kEngineTemp] = s[kGearboxTemp] = s[kDistance] = 1.0;
    s[kFuel] = 1e-3;
    s[kNox] = 1e-6;
    s[kWork] = s[kBrake] = s[kGearboxLoss] = 1e3;
    return s;
}

// ---------------------------------------------------------------------------------------------
// The cycle loop and the result.
// ---------------------------------------------------------------------------------------------

void validate(const ForwardOptions& o) { detail::validate_forward_options(o); }

void record(ForwardHistory& h, std::size_t i, const StepSetup& s, double t, const Vector& y, const Point& p) {
    h.time_s[i] = t;
    h.target_speed_m_s[i] = p.target;
    h.speed_m_s[i] = y[kSpeed];
    h.accelerator[i] = p.pedals.accelerator;
    h.brake[i] = p.pedals.brake;
    h.engine_speed_rad_s[i] = p.w_e;
    h.engine_torque_nm[i] = p.torque;
    h.fuel_rate_kg_s[i] = p.fuel;
    h.nox_rate_kg_s[i] = p.nox;
    h.engine_temperature_k[i] = y[kEngineTemp];
    h.gearbox_temperature_k[i] = y[kGearboxTemp];
    h.fuel_kg[i] = y[kFuel];
    h.gear[i] = s.gear + 1;
    h.engine_mode[i] = static_cast<int>(s.mode);
}

void finish(ForwardResult& r, const ConventionalProblem& problem, const Vector& y) {
    const auto& e = problem.car().engine;
    auto& t = r.totals;
    t.fuel_kg = y[kFuel];
    t.nox_kg = y[kNox];
    t.distance_m = y[kDistance];
    t.duration_s = problem.cycle().duration();
    t.final_engine_temperature_k = y[kEngineTemp];
    t.final_gearbox_temperature_k = y[kGearboxTemp];
    finish_totals(t, e.density_kg_per_m3, e.fuel_type == FuelType::diesel ? 2640.0 : 2340.0);  // SPEC §7 [g/l]
    r.fuel_chemical_j = y[kFuel] * e.lhv_j_per_kg;
    r.engine_work_j = y[kWork];
    r.brake_energy_j = y[kBrake];
    r.gearbox_loss_j = y[kGearboxLoss];
    double sum = 0;
    for (std::size_t i = 0; i < r.history.time_s.size(); ++i) {
        const double err = r.history.target_speed_m_s[i] - r.history.speed_m_s[i];
        r.max_speed_error_m_s = std::max(r.max_speed_error_m_s, std::abs(err));
        sum += err * err;
    }
    r.rms_speed_error_m_s = std::sqrt(sum / static_cast<double>(r.history.time_s.size()));
}

}  // namespace

ForwardResult simulate_forward(const ConventionalProblem& problem, const ForwardOptions& options) {
    validate(options);
    const ForwardModel model(problem, options);
    const int n = problem.steps();
    const double dt = problem.cycle().dt;
    StepSetup step;
    detail::CvodeSession session;
    session.rhs = [&](double t, const double* state, double* dy) {
        Vector v;
        std::copy_n(state, kStates, v.begin());
        const Point p = model.evaluate(step, t, v);
        std::copy(p.rate.begin(), p.rate.end(), dy);
    };
    const Vector y0 = model.initial_state(), scale = tolerance_scale();
    detail::CvodeIntegrator cv(session, options, y0, scale);

    ForwardResult r;
    r.history.resize(static_cast<std::size_t>(n) + 1);
    Vector y = y0;
    auto sample = [&](int k) {
        const double t = k * dt;
        record(r.history, static_cast<std::size_t>(k), step, t, y, model.evaluate(step, t, y));
    };
    for (int k = 0; k < n; ++k) {
        const StepSetup previous = step;
        step = model.setup(k, y[kSpeed], k > 0 ? &previous : nullptr);
        session.step = k;
        sample(k);
        if (k > 0) cv.restart(k * dt);
        cv.advance((k + 1) * dt);
        std::copy_n(cv.state(), kStates, y.begin());
    }
    sample(n);  // the end of the last step
    r.internal_steps = cv.steps;
    r.rhs_evaluations = cv.rhs_evaluations;
    finish(r, problem, y);
    return r;
}

}  // namespace hev
