#include "hev/forward/cvode.hpp"

#include "driveline.hpp"
#include "integrator.hpp"
#include "hev/errors.hpp"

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

using Shafts = detail::ForwardShafts;  ///< J = I_in + j_engine
using Motion = detail::ForwardMotion;

struct TorqueRange {
    double lo = 0, hi = 0;         ///< brake torque at APP = 0 and APP = 1 [N·m]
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
          brake_max_(o.max_brake_deceleration * car_.body.mass_kg), road_(car_.body, o.standstill_speed_m_s),
          line_(car_.gearbox, car_.final_drive_efficiency, m_eq_, car_.gearbox.input_inertia) {
        // Its driver and shaft dynamics follow the wheels through gear ratios.
        if (car_.gearbox.gearless())
            throw InputError(car_.name, "gearbox", "the forward mode models geared gearboxes only (this one is gearless)");
    }

    StepSetup setup(int k, double v, const StepSetup* previous) const;
    Point evaluate(const StepSetup& s, double t, const Vector& y) const;
    Vector initial_state() const;

private:
    Shafts shafts(const StepSetup& s, double v) const;
    double rotational_energy(const StepSetup& s, double v) const;
    TorqueRange torque_range(const StepSetup& s, const Shafts& sh, double theta_e) const;
    double feed_forward(const StepSetup& s, double t, double theta_e, double theta_gb) const;
    void powertrain(const StepSetup& s, double v, double theta_e, double theta_gb, Point& p) const;
    void hold(double v, double mass, Point& p) const;
    void rates(const Point& p, double v, double theta_e, double theta_gb, Vector& dy) const;
    double target(const StepSetup& s, double t) const { return std::max(0.0, s.v0 + s.accel * (t - s.t0)); }

    const ConventionalProblem& p_;
    const ConventionalCar& car_;
    const ForwardOptions& o_;
    VirtualDriver driver_;
    double m_eq_, brake_max_;
    detail::ForwardRoad road_;
    detail::ForwardDriveline line_;  ///< the gearbox map's torque argument: T_mesh + I_in·k·a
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

/// u_ff: the pedal that holds the trace. F_need = M_eq·a* + F_road(v*, α) at the target;
/// clutch engaged: T_ICE* = T_mesh(F_need) + J·k·a* + P_fixed/ω, u_ff = (T_ICE* − T_lo)/(T_hi − T_lo)
/// when T_ICE* ≥ T_lo, else −(F_w(T_lo) − F_need)/F_brake,max; clutch open: min(F_need, 0)/F_brake,max.
double ForwardModel::feed_forward(const StepSetup& s, double t, double theta_e, double theta_gb) const {
    const double v = target(s, t);
    const double need = m_eq_ * s.accel + road_.force(v, s.grade);
    if (!engaged(s.mode)) return std::min(need, 0.0) / brake_max_;
    const Shafts sh = shafts(s, v);
    const TorqueRange r = torque_range(s, sh, theta_e);
    const double t_fixed = s.p_fixed / sh.w_map + sh.j_total * sh.k * s.accel;
    const double t_engine = line_.mesh_torque_for(s.gear, sh, need, s.accel, theta_gb) + t_fixed;
    if (t_engine >= r.lo) return (t_engine - r.lo) / (r.hi - r.lo);
    const double f_lo = line_.wheel_force(s.gear, sh, r.lo - t_fixed, s.accel, theta_gb);
    return -std::max(f_lo - need, 0.0) / brake_max_;
}

/// Engine operating point, fuel and NOx rates, and the vehicle acceleration for the pedals.
void ForwardModel::powertrain(const StepSetup& s, double v, double theta_e, double theta_gb, Point& p) const {
    const auto& e = car_.engine;
    p.brake_force = p.pedals.brake * brake_max_ * road_.friction_share(v);
    const double f_ext = road_.force(v, s.grade) + p.brake_force;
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
        const Motion m = line_.engaged(s.gear, sh, p.torque - s.p_fixed / sh.w_map, f_ext, theta_gb);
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
    const double amb = p_.options().ambient_k;
    const double power = p.torque * p.w_e;
    dy[kSpeed] = p.accel;
    dy[kEngineTemp] = car_.engine.temperature_rate(theta_e, p.fuel * car_.engine.lhv_j_per_kg, power, amb);
    dy[kGearboxTemp] = car_.gearbox.temperature_rate(theta_gb, theta_e, p.gb_loss, std::max(v, 0.0), amb);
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
    detail::set_tracking_errors(r);
}

}  // namespace

ForwardResult simulate_forward(const ConventionalProblem& problem, const ForwardOptions& options) {
    validate(options);
    const ForwardModel model(problem, options);
    const int n = problem.steps();
    const double dt = problem.cycle().dt;
    ForwardResult r;
    r.history.resize(static_cast<std::size_t>(n) + 1);
    const Vector y = detail::integrate_cycle<StepSetup>(
        options, model.initial_state(), tolerance_scale(), n, dt,
        [&](const StepSetup& s, double t, const Vector& v) { return model.evaluate(s, t, v).rate; },
        [&](int k, const Vector& v, const StepSetup* previous) { return model.setup(k, v[kSpeed], previous); },
        [&](int k, const StepSetup& s, const Vector& v) {
            const double t = k * dt;
            record(r.history, static_cast<std::size_t>(k), s, t, v, model.evaluate(s, t, v));
        },
        r);
    finish(r, problem, y);
    return r;
}

}  // namespace hev
