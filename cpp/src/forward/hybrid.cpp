#include "hev/forward/hybrid.hpp"

#include "driveline.hpp"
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
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "hev/errors.hpp"

namespace hev {

void HybridForwardHistory::resize(std::size_t n) {
    for (auto* v : {&soc, &v_ct_v, &battery_temperature_k, &battery_current_a, &battery_power_w, &machine_power_w,
                    &machine_electric_power_w, &generator_electric_power_w})
        v->assign(n, 0.0);
}

// ---------------------------------------------------------------------------------------------
// The battery as an ODE (SPEC §2.3).
// ---------------------------------------------------------------------------------------------

BatteryOde::BatteryOde(const Battery& battery, double ambient_k) : battery_(battery), ambient_(ambient_k) {}

BatteryOde::Point BatteryOde::at_current(const Battery::State& s, double current, bool fan) const {
    const Battery& b = battery_;
    const double r = b.r_ohm(s.soc, s.temperature), r_ct = b.r_ct(s.soc, s.temperature);
    Point p;
    p.current = current;
    p.ocv = b.ocv(s.soc, s.temperature);
    p.voltage = p.ocv - r * current - s.v_ct;
    p.heat = r * current * current + s.v_ct * s.v_ct / r_ct;  // R_ohm·i² + R_ct·i_ct², i_ct = v_ct/R_ct
    p.d_soc = -current / b.capacity_c();                                         // Eq. 3.4
    p.d_v_ct = (current - s.v_ct / r_ct) / b.c_dl(s.soc, s.temperature);        // C_dl·dv_ct/dt = i − v_ct/R_ct
    const auto& l = b.layout();
    const double h = fan ? l.fan_conductance_w_per_k : l.passive_conductance_w_per_k;
    // c_p·M·dθ/dt = R_ohm·i² + R_ct·i_ct² − H·(θ − θ_air)   Eq. 3.5/3.6
    p.d_temperature = (p.heat - h * (s.temperature - ambient_)) / (b.mass_kg() * b.cell().specific_heat);
    return p;
}

BatteryOde::Point BatteryOde::at_power(const Battery::State& s, double power, bool fan) const {
    // The current of the pack's own quadratic solve (beyond the circuit's limit: at e²/(4R)).
    const Battery::Step step = battery_.solve(s, power);
    Point p = at_current(s, step.current, fan);
    p.feasible = step.feasible;
    return p;
}

namespace {

void validate(const ForwardOptions& o) {
    detail::validate_forward_options(o);
    if (o.clutch_open)
        throw std::invalid_argument("ForwardOptions: clutch_open applies to the conventional car only");
}


// ---------------------------------------------------------------------------------------------
// The models: right-hand sides of the forward hybrids, free of SUNDIALS.
// ---------------------------------------------------------------------------------------------

enum State : int {
    kSpeed, kIntegral, kEngineTemp, kGearboxTemp, kSoc, kVct, kBatteryTemp,
    kFuel, kNox, kDistance, kWork, kBrake, kGearboxLoss, kBatteryChem, kBatteryLoss, kMachineElec, kGeneratorElec,
    kStates
};
using Vector = std::array<double, kStates>;

/// Absolute tolerance per state = ForwardOptions::absolute_tolerance × this: the states' natural
/// units (m/s, m, K, K, 1, V, K, g, mg, m, kJ, kJ, kJ, kJ, kJ, kJ, kJ).
Vector tolerance_scale() {
    Vector s{};
    s.fill(1.0);
    s[kFuel] = 1e-3;
    s[kNox] = 1e-6;
    for (int i : {kWork, kBrake, kGearboxLoss, kBatteryChem, kBatteryLoss, kMachineElec, kGeneratorElec}) s[i] = 1e3;
    return s;
}

Battery::State battery_state(const Vector& y) {
    Battery::State b;
    b.soc = y[kSoc];
    b.v_ct = y[kVct];
    b.temperature = y[kBatteryTemp];
    return b;
}

/// What holds over one cycle step [t_k, t_k+1] for either hybrid.
struct StepBase {
    int k = 0;
    double t0 = 0;
    double v0 = 0, accel = 0;     ///< trace: v*(t) = v0 + accel·(t − t0)
    double grade = 0;             ///< [rad]
    bool standstill = false;      ///< the trace stands still: the driver holds the brake
    bool on = false;              ///< the engine runs
    bool fan = false;             ///< battery fan, latched at the step's start
    double discharge = 0, charge = 0;  ///< battery power limits at the step's start [W]
};

/// Everything the right-hand side evaluates at one instant.
struct Point {
    double target = 0, error = 0;
    Pedals pedals;
    double w_e = 0, torque = 0, fuel = 0, nox = 0, accel = 0, brake_force = 0, gb_loss = 0;
    double p_machine = 0, p_machine_el = 0, p_generator_el = 0, p_batt = 0;
    BatteryOde::Point battery;
    Vector rate{};
};

/// The parts both hybrids share: driver, road load, friction regularization, the engine's
/// warm-up balance, the battery ODE and the quadratures.
class Common {
public:
    Common(const Body& body, const Engine& engine, const Battery& battery, double aux, const SimOptions& sim,
           const ForwardOptions& o)
        : engine_(engine), o_(o), driver_(o.driver), ode_(battery, sim.ambient_k), road_(body, o.standstill_speed_m_s),
          ambient_(sim.ambient_k), aux_(aux), m_eq_(body.equivalent_mass()),
          brake_max_(o.max_brake_deceleration * body.mass_kg) {}

    const BatteryOde& ode() const { return ode_; }
    double m_eq() const { return m_eq_; }
    double brake_max() const { return brake_max_; }
    double aux() const { return aux_; }
    double ambient() const { return ambient_; }

    double target(const StepBase& s, double t) const { return std::max(0.0, s.v0 + s.accel * (t - s.t0)); }
    double friction_share(double v) const { return road_.friction_share(v); }
    double road_force(double v, double grade) const { return road_.force(v, grade); }
    /// The driver's road-load need on the trace: M_eq·a* + F_road(v*, α).
    double need(const StepBase& s, double t) const { return m_eq_ * s.accel + road_force(target(s, t), s.grade); }

    /// Driver (Eq. 3.11 with feed-forward and anti-windup): pedals and the integral's rate.
    template <class FeedForward>
    void drive(const StepBase& s, double t, const Vector& y, FeedForward ff, Point& p) const {
        p.target = target(s, t);
        p.error = p.target - y[kSpeed];
        if (o_.fixed_pedals) {
            p.pedals = *o_.fixed_pedals;
            p.rate[kIntegral] = p.error;
        } else if (s.standstill) {
            p.pedals = Pedals{0.0, 1.0};  // the trace stands still: the driver holds the brake, the integral rests
        } else {
            const double u = driver_.command(p.error, y[kIntegral], o_.driver.feed_forward ? ff() : 0.0);
            const double u_sat = VirtualDriver::saturate(u, 1.0);
            p.pedals = VirtualDriver::pedals(u_sat);
            p.rate[kIntegral] = driver_.integral_rate(p.error, u, u_sat);
        }
    }

    /// The driver's brake hold (driver.hpp): the brakes keep the car from rolling backwards,
    /// within the brake force the pedal leaves; `mass` is what a force at the wheels accelerates.
    void hold(double v, double mass, Point& p) const {
        const double f = VirtualDriver::hold_force(v, p.accel, mass, o_.standstill_speed_m_s,
                                                   brake_max_ - std::abs(p.brake_force));
        p.accel += f / mass;
        p.brake_force -= f;  // forward: against rolling back
    }

    /// Battery at P_batt, engine warm-up (SPEC §2.1), vehicle speed and the quadratures.
    void rates(const StepBase& s, const Vector& y, Point& p) const {
        const double power = p.torque * p.w_e;
        const double de = engine_.temperature_rate(y[kEngineTemp], p.fuel * engine_.lhv_j_per_kg, power, ambient_);
        p.battery = ode_.at_power(battery_state(y), p.p_batt, s.fan);
        const auto& b = p.battery;
        auto& dy = p.rate;
        dy[kSpeed] = p.accel;
        dy[kEngineTemp] = de;
        dy[kSoc] = b.d_soc;
        dy[kVct] = b.d_v_ct;
        dy[kBatteryTemp] = b.d_temperature;
        dy[kFuel] = p.fuel;
        dy[kNox] = p.nox;
        dy[kDistance] = y[kSpeed];
        dy[kWork] = power;
        dy[kBrake] = p.brake_force * y[kSpeed];
        dy[kGearboxLoss] = p.gb_loss;
        dy[kBatteryChem] = b.ocv * b.current;
        dy[kBatteryLoss] = (b.ocv - b.voltage) * b.current;
        dy[kMachineElec] = p.p_machine_el;
        dy[kGeneratorElec] = p.p_generator_el;
    }

    /// Battery limits and fan at the step's start, as the kernels take them.
    void limits(StepBase& s, const Vector& y) const {
        const Battery::State b = battery_state(y);
        s.fan = ode_.fan(b);
        s.discharge = ode_.battery().max_discharge_power(b);
        s.charge = ode_.battery().max_charge_power(b);
    }

    Vector initial_state(double v0, double soc, double theta_gb, bool hot) const {
        Vector y{};
        y[kSpeed] = v0;
        y[kEngineTemp] = hot ? engine_.warmup.warm_temperature_k : ambient_;
        y[kGearboxTemp] = theta_gb;
        y[kSoc] = soc;
        y[kBatteryTemp] = ambient_;
        return y;
    }

private:
    const Engine& engine_;
    const ForwardOptions& o_;
    VirtualDriver driver_;
    BatteryOde ode_;
    detail::ForwardRoad road_;
    double ambient_, aux_, m_eq_, brake_max_;
};

/// Mechanical power [W] at which machine `m` at speed w draws (or, negative, delivers) the
/// electric power p_el (Eq. 3.1/3.2): a fixed point on the efficiency.
double mechanical_for_electric(const Machine& m, double w, double p_el) {
    if (!(w > 0)) return 0.0;
    double eta = 0.9;
    double p = 0;
    for (int it = 0; it < 5; ++it) {
        p = p_el >= 0 ? p_el * eta : p_el / eta;
        eta = m.efficiency(w, p / w);
    }
    return p_el >= 0 ? p_el * eta : p_el / eta;
}

/// T ≤ min(T_limit(ω), P/ω) with T_limit from `curve`, zero beyond the machine's top speed.
double torque_cap(const Machine& m, const Table1D& curve, double w, double power_cap) {
    if (w > m.max_speed()) return 0.0;
    const double t = curve(std::max(w, 0.0));
    return w > 0 ? std::min(t, power_cap / w) : t;
}

// ---------------------------------------------------------------------------------------------
// Parallel hybrid (P2).
// ---------------------------------------------------------------------------------------------

class ParallelModel {
public:
    struct Step : StepBase {
        ParallelProblem::Kind kind = ParallelProblem::Kind::standstill;
        int gear = -1;              ///< from 0; −1 at standstill
        bool slip = false;          ///< a running engine couples through a slipping clutch 1
        double k_ratio = 0;         ///< ω_in/v [1/m]
        double inv_w_m = 0;         ///< 1/ω̄ of the kernel's step
        double t_em_on = 0;         ///< machine torque while the engine runs [N·m]
        double p_dis = 0, p_chg = 0;///< machine powers at the battery's discharge and charge limits [W], ≥ 0
        double p_start = 0;         ///< engine spin-up supply [W]
        double t_jump = 0;          ///< torque supplying a rise of the shaft's rotational energy [N·m]
    };
    using Shafts = detail::ForwardShafts;  ///< J = I_in + I_EM + j_engine
    using Motion = detail::ForwardMotion;

    ParallelModel(const ParallelProblem& p, std::span<const double> controls, const ForwardOptions& o)
        : p_(p), car_(p.car()), d_(p.car().drivetrain), m_(p.car().machine),
          c_(d_.body, d_.engine, p.car().battery, d_.auxiliary_power, p.options().sim, o),
          j_map_(d_.gearbox.input_inertia + p.car().machine.inertia),
          line_(d_.gearbox, d_.final_drive_efficiency, c_.m_eq(), j_map_) {
        if (d_.gearbox.gearless())  // its shaft dynamics follow the wheels through gear ratios
            throw InputError(d_.name, "gearbox", "the forward mode models geared gearboxes only (this one is gearless)");
        detail::check_controls(controls, p.dimension());
        u_ = p.genome().expand(controls);
        // The engine's on/off decisions: the kernel's, for the same controls.
        History h;
        p.simulate(controls, h);
        on_.resize(h.engine_mode.size());
        for (std::size_t k = 0; k < on_.size(); ++k) on_[k] = h.engine_mode[k] != static_cast<int>(EngineMode::off);
    }

    const Common& common() const { return c_; }
    Vector initial_state() const {
        const auto& so = p_.options().sim;
        const double theta_gb = so.hot_start ? d_.gearbox.theta_2 : so.ambient_k;
        return c_.initial_state(p_.cycle().speed.front(), p_.soc_start(), theta_gb, so.hot_start);
    }
    double final_gearbox_temperature(const Vector& y) const { return y[kGearboxTemp]; }
    int gear(const Step& s) const { return s.gear + 1; }
    int mode(const Step& s) const {
        return static_cast<int>(s.on ? (s.slip ? EngineMode::slip : EngineMode::drive) : EngineMode::off);
    }

    Step setup(int k, const Vector& y, const Step* previous) const;
    Point evaluate(const Step& s, double t, const Vector& y) const;

private:
    Shafts shafts(const Step& s, double v) const;
    double efficiency(const Step& s, const Shafts& sh, double t_in, double theta_gb) const {
        return line_.efficiency(s.gear, sh, t_in, theta_gb);
    }
    double feed_forward(const Step& s, double t, const Vector& y) const;
    void powertrain(const Step& s, const Vector& y, Point& p) const;
    double shaft_energy(const Step& s, double v) const {
        const double w = s.k_ratio * std::max(v, 0.0);
        return 0.5 * j_map_ * w * w;
    }
    double engine_energy(const Step& s, double v) const {
        if (!s.on) return 0.0;
        const double w = shafts(s, v).w_e;
        return 0.5 * d_.engine.inertia * w * w;
    }

    const ParallelProblem& p_;
    const ParallelCar& car_;
    const ConventionalCar& d_;
    const Machine& m_;
    Common c_;
    double j_map_;  ///< I_in + I_EM: the shaft inertia in the gearbox map's argument (as the kernel)
    detail::ForwardDriveline line_;
    std::vector<double> u_;
    std::vector<bool> on_;
};

ParallelModel::Step ParallelModel::setup(int k, const Vector& y, const Step* previous) const {
    const auto i = static_cast<std::size_t>(k);
    const auto& d = p_.demand()[i];
    const Cycle& cy = p_.cycle();
    const double dt = cy.dt;
    const double v = y[kSpeed];
    Step s;
    s.k = k;
    s.t0 = k * dt;
    s.v0 = cy.speed[i];
    s.accel = cy.step_acceleration(k);
    s.grade = cy.step_grade(k);
    s.kind = d.kind;
    s.standstill = d.kind == ParallelProblem::Kind::standstill;
    s.on = on_[i];
    s.slip = d.slip;
    c_.limits(s, y);
    if (s.standstill) return s;
    s.gear = d.gear - 1;
    s.k_ratio = d_.overall_ratio(s.gear) / d_.wheel.dynamic_radius;
    s.inv_w_m = d.inv_w_m;
    // The machine's powers at the battery's limits (auxiliaries on the battery too).
    const double aux = c_.aux();
    s.p_dis = std::max(0.0, mechanical_for_electric(m_, d.w_m, std::max(s.discharge - aux, 0.0)));
    s.p_chg = std::max(0.0, -mechanical_for_electric(m_, d.w_m, -(s.charge + aux)));
    if (s.on) {
        // The control as the kernel reads it: clamped to the step's bounds, then scaled into the
        // battery's limits (the machine's efficiency barely moves).
        double p_em = std::clamp(u_[i], d.lo, std::max(d.hi, d.lo));
        auto electric = [&](double pm) { return m_.electric_power(d.w_m, pm * d.inv_w_m); };
        double p_el = electric(p_em);
        for (int it = 0; it < 2; ++it) {
            const double p_batt = p_el + aux;
            double limit_el;
            if (p_batt > s.discharge) limit_el = s.discharge - aux;
            else if (p_batt < -s.charge) limit_el = -s.charge - aux;
            else break;
            p_em = (p_el != 0 && limit_el * p_el > 0) ? p_em * (limit_el / p_el) * 0.999 : 0.0;
            p_el = electric(p_em);
        }
        s.t_em_on = p_em * d.inv_w_m;
    }
    // Rises of rotational energy at t_k against the previous step's kinematics, supplied over the step.
    const double shaft_prev = previous ? shaft_energy(*previous, v) : shaft_energy(s, v);
    s.t_jump = std::max(0.0, shaft_energy(s, v) - shaft_prev) / dt * d.inv_w_m;
    if (s.on) {
        const double e_now = engine_energy(s, v);
        const bool was_on = previous && previous->on;
        s.p_start = (was_on ? std::max(0.0, e_now - engine_energy(*previous, v)) : e_now) / dt;
    }
    return s;
}

/// ω_in = k·v; ω_ICE = ω_in, or ω_engage while the launch clutch slips below it; 0 when off.
ParallelModel::Shafts ParallelModel::shafts(const Step& s, double v) const {
    const auto& e = d_.engine;
    Shafts sh;
    sh.k = s.k_ratio;
    sh.w_in = sh.k * std::max(v, 0.0);
    if (s.on) {
        const bool follows = !s.slip || sh.w_in >= d_.clutch_engage_speed;
        sh.w_e = follows ? sh.w_in : d_.clutch_engage_speed;
        sh.j_engine = follows ? e.inertia : 0.0;
    }
    sh.j_total = j_map_ + sh.j_engine;
    sh.w_map = std::clamp(sh.w_e, e.min_speed(), e.max_speed());
    return sh;
}

/// u_ff: the pedal that holds the trace, from F_need = M_eq·a* + F_road(v*, α).
/// Engine on:  T_ICE* = T_mesh(F_need) + J·k·a* + P_start/ω_ICE + T_jump − T_EM, u_ff = T_ICE*/T_max,
///             or the friction brake for what T_ICE = 0 leaves over.
/// Engine off: T_EM* = T_mesh(F_need) + J·k·a* + T_jump, u_ff = T_EM*/T_EM,max when ≥ 0, else the
///             brake demand F_dem = −F_need − (T_jump + J·k·a*)·k/η, u_ff = −F_dem/F_brake,max.
double ParallelModel::feed_forward(const Step& s, double t, const Vector& y) const {
    const double need = c_.need(s, t);
    const double theta_gb = y[kGearboxTemp];
    const Shafts sh = shafts(s, c_.target(s, t));
    const double t_mesh = line_.mesh_torque_for(s.gear, sh, need, s.accel, theta_gb);
    if (s.on) {
        const double t_fixed = s.p_start / sh.w_map + s.t_jump - s.t_em_on + sh.j_total * sh.k * s.accel;
        const double t_engine = t_mesh + t_fixed;
        if (t_engine >= 0) return t_engine / d_.engine.max_torque(sh.w_map);
        const double f_lo = line_.wheel_force(s.gear, sh, -t_fixed, s.accel, theta_gb);
        return -std::max(f_lo - need, 0.0) / c_.brake_max();
    }
    const double t_em = t_mesh + sh.j_total * sh.k * s.accel + s.t_jump;
    if (t_em >= 0) {
        const double cap = torque_cap(m_, m_.max_motoring_torque, sh.w_in, s.p_dis);
        return cap > 0 ? t_em / cap : (t_em > 0 ? 1.0 : 0.0);
    }
    const double eta = d_.final_drive_efficiency * efficiency(s, sh, t_em, theta_gb);
    const double f_dem = -need - (s.t_jump + sh.j_total * sh.k * s.accel) * sh.k / eta;
    return -std::max(f_dem, 0.0) / c_.brake_max();
}

void ParallelModel::powertrain(const Step& s, const Vector& y, Point& p) const {
    const auto& e = d_.engine;
    const double v = y[kSpeed], theta_e = y[kEngineTemp], theta_gb = y[kGearboxTemp];
    const double f_road = c_.road_force(v, s.grade);
    const double f_pedal = p.pedals.brake * c_.brake_max() * c_.friction_share(v);  // F_dem
    p.p_batt = c_.aux();
    if (s.standstill) {
        p.brake_force = f_pedal;
        p.accel = -(f_road + f_pedal) / c_.m_eq();
        c_.hold(v, c_.m_eq(), p);
        return;
    }
    const Shafts sh = shafts(s, v);
    double t_em = 0;
    Motion mo;
    if (s.on) {
        // Eq. 3.12: the engine covers the driver's demand less the machine's torque.
        p.w_e = sh.w_e;
        p.torque = p.pedals.accelerator * e.max_torque(sh.w_map);
        p.fuel = e.fuel_rate(sh.w_map, p.torque, theta_e);
        p.nox = e.nox_rate(sh.w_map, p.torque, theta_e);
        p.brake_force = f_pedal;
        t_em = s.t_em_on;
        const double t_avail = p.torque - s.p_start / sh.w_map + t_em - s.t_jump;
        mo = line_.engaged(s.gear, sh, t_avail, f_road + f_pedal, theta_gb);
    } else if (p.pedals.brake <= 0) {
        // Electric: the machine alone answers the accelerator.
        t_em = p.pedals.accelerator * torque_cap(m_, m_.max_motoring_torque, sh.w_in, s.p_dis);
        mo = line_.engaged(s.gear, sh, t_em - s.t_jump, f_road, theta_gb);
    } else {
        // Braking: the machine regenerates the share ρ of the demand within its and the battery's
        // limits; the friction brakes take the rest.
        const double rho = car_.regen_share;
        const double t_lim = -torque_cap(m_, m_.max_generating_torque, sh.w_in, s.p_chg);
        double eps = efficiency(s, sh, -rho * f_pedal / sh.k, theta_gb);
        for (int it = 0; it < 4; ++it) {
            t_em = std::max(-rho * f_pedal * eps * d_.final_drive_efficiency / sh.k, t_lim);
            eps = efficiency(s, sh, t_em - s.t_jump, theta_gb);
        }
        const double eta = eps * d_.final_drive_efficiency;
        t_em = std::max(-rho * f_pedal * eta / sh.k, t_lim);
        p.brake_force = f_pedal + t_em * sh.k / eta;
        mo = line_.solve(sh, t_em - s.t_jump, f_road + p.brake_force, eps);
    }
    p.accel = mo.accel;
    p.gb_loss = mo.loss;
    c_.hold(v, mo.mass, p);
    p.p_machine = t_em * sh.w_in;
    p.p_machine_el = m_.electric_power(sh.w_in, t_em);  // Eq. 3.1/3.2
    p.p_batt += p.p_machine_el;
}

Point ParallelModel::evaluate(const Step& s, double t, const Vector& y) const {
    Point p;
    c_.drive(s, t, y, [&] { return feed_forward(s, t, y); }, p);
    powertrain(s, y, p);
    c_.rates(s, y, p);
    // Gearbox 0-D thermal model (Fig. 3.6).
    p.rate[kGearboxTemp] = d_.gearbox.temperature_rate(y[kGearboxTemp], y[kEngineTemp], p.gb_loss,
                                                       std::max(y[kSpeed], 0.0), c_.ambient());
    return p;
}

// ---------------------------------------------------------------------------------------------
// Series hybrid.
// ---------------------------------------------------------------------------------------------

class SeriesModel {
public:
    struct Step : StepBase {
        double w = 0;          ///< engine–generator speed [rad/s], 0 when off
        double dw = 0;         ///< (ω_k − ω_{k−1})/dt for the OOP cube [rad/s²]
        double e_end = 0;      ///< ½·(I_ICE + I_EM2)·ω_k² [J] (0 when off)
        double p_rot = 0;      ///< (E_k − E_{k−1})/dt [W]
        double p_dis = 0, p_chg = 0;  ///< EM1 powers at the battery's discharge and charge limits [W], ≥ 0
    };

    SeriesModel(const SeriesProblem& p, std::span<const double> controls, const ForwardOptions& o)
        : p_(p), car_(p.car()), c_(car_.body, car_.engine, car_.battery, car_.auxiliary_power, p.options().sim, o),
          k1_(car_.final_drive_ratio / car_.wheel.dynamic_radius) {
        detail::check_controls(controls, p.dimension());
        u_ = p.genome().expand(controls);
    }

    const Common& common() const { return c_; }
    Vector initial_state() const {
        const auto& so = p_.options().sim;
        return c_.initial_state(p_.cycle().speed.front(), p_.soc_start(), so.ambient_k, so.hot_start);
    }
    double final_gearbox_temperature(const Vector&) const { return std::numeric_limits<double>::quiet_NaN(); }
    int gear(const Step&) const { return 0; }
    int mode(const Step& s) const { return static_cast<int>(s.on ? EngineMode::drive : EngineMode::off); }

    Step setup(int k, const Vector& y, const Step* previous) const;
    Point evaluate(const Step& s, double t, const Vector& y) const;

private:
    /// The engine–generator pair on its OOP at the step's speed (Eq. 3.13), before curtailment.
    void generator(const Step& s, double theta_e, Point& p) const;
    double feed_forward(const Step& s, double t) const;

    const SeriesProblem& p_;
    const SeriesCar& car_;
    Common c_;
    double k1_;  ///< ω_1/v = r_fd/r_wheel [1/m]
    std::vector<double> u_;
};

SeriesModel::Step SeriesModel::setup(int k, const Vector& y, const Step* previous) const {
    const auto i = static_cast<std::size_t>(k);
    const auto& d = p_.demand()[i];
    const Cycle& cy = p_.cycle();
    const double dt = cy.dt;
    Step s;
    s.k = k;
    s.t0 = k * dt;
    s.v0 = cy.speed[i];
    s.accel = cy.step_acceleration(k);
    s.grade = cy.step_grade(k);
    s.standstill = d.kind == SeriesProblem::Kind::standstill;
    c_.limits(s, y);
    // The control as the kernel reads it: clamped to [0, ω_max], off below idle.
    const double w = std::clamp(u_[i], 0.0, p_.max_engine_speed());
    s.on = w >= car_.engine.idle_speed;
    const bool was_on = previous && previous->on;
    if (s.on) {
        s.w = w;
        s.dw = (w - (was_on ? previous->w : 0.0)) / dt;
        s.e_end = 0.5 * (car_.engine.inertia + car_.generator.inertia) * w * w;
        s.p_rot = (s.e_end - (previous ? previous->e_end : 0.0)) / dt;
    }
    // EM1's powers at the battery's limits, at the step's mean speed; the generator's output at
    // the step's start counts towards the discharge limit.
    const double aux = c_.aux();
    const auto& m1 = car_.traction;
    double p2e = 0;
    if (s.on) {
        Point g;
        generator(s, y[kEngineTemp], g);
        p2e = g.p_generator_el;
    }
    s.p_dis = std::max(0.0, mechanical_for_electric(m1, d.w_m, std::max(s.discharge - aux - p2e, 0.0)));
    s.p_chg = std::max(0.0, -mechanical_for_electric(m1, d.w_m, std::min(0.0, -s.charge - aux)));
    return s;
}

void SeriesModel::generator(const Step& s, double theta_e, Point& p) const {
    if (!s.on) return;
    const auto& e = car_.engine;
    const auto& m2 = car_.generator;
    const double w = s.w;
    double torque = std::min(p_.oop().torque(w, s.dw, theta_e), e.max_torque(w));
    const double t_cap = m2.max_generator_torque(w) + s.p_rot / w;  // −T_EM2 = T − p_rot/ω ≤ T_gen,max(ω)
    if (torque > t_cap) torque = std::max(t_cap, 0.0);
    p.w_e = w;
    p.torque = torque;
    p.p_generator_el = m2.electric_power(w, (s.p_rot - torque * w) / w);  // Eq. 3.13, motoring positive
}

/// u_ff: F_need = M_eq·a* + F_road(v*, α); T_EM1* = F_need/(k_1·ε_fd), u_ff = T_EM1*/T_EM1,max when
/// F_need ≥ 0, else u_ff = F_need/F_brake,max (the machine's share and the friction brakes together
/// give F_dem).
double SeriesModel::feed_forward(const Step& s, double t) const {
    const double need = c_.need(s, t);
    if (need < 0) return need / c_.brake_max();
    const auto& m1 = car_.traction;
    const double w1 = k1_ * c_.target(s, t);
    const double t1 = need / (k1_ * car_.final_drive_efficiency);
    const double cap = torque_cap(m1, m1.max_motoring_torque, w1, s.p_dis);
    return cap > 0 ? t1 / cap : (t1 > 0 ? 1.0 : 0.0);
}

Point SeriesModel::evaluate(const Step& s, double t, const Vector& y) const {
    const auto& e = car_.engine;
    const auto& m1 = car_.traction;
    const auto& m2 = car_.generator;
    const double eta_fd = car_.final_drive_efficiency;
    Point p;
    c_.drive(s, t, y, [&] { return feed_forward(s, t); }, p);
    const double v = y[kSpeed], theta_e = y[kEngineTemp];
    const double f_road = c_.road_force(v, s.grade);
    const double f_pedal = p.pedals.brake * c_.brake_max() * c_.friction_share(v);

    // EM1 and the car.
    const double w1 = k1_ * std::max(v, 0.0);
    double t1 = 0;
    if (s.standstill) {
        p.brake_force = f_pedal;
    } else if (p.pedals.brake <= 0) {
        t1 = p.pedals.accelerator * torque_cap(m1, m1.max_motoring_torque, w1, s.p_dis);
    } else {
        const double t_lim = -torque_cap(m1, m1.max_generating_torque, w1, s.p_chg);
        t1 = std::max(-car_.regen_share * f_pedal * eta_fd / k1_, t_lim);
        p.brake_force = f_pedal + t1 * k1_ / eta_fd;
    }
    const double f_wheel = k1_ * t1 * (t1 >= 0 ? eta_fd : 1.0 / eta_fd);
    p.accel = (f_wheel - f_road - p.brake_force) / c_.m_eq();
    c_.hold(v, c_.m_eq(), p);
    p.p_machine = t1 * w1;
    p.p_machine_el = m1.electric_power(w1, t1);  // Eq. 3.1/3.2

    // The engine–generator pair, curtailed at the battery's charge limit as in the kernel.
    generator(s, theta_e, p);
    if (s.on) {
        const double w = s.w;
        const double fr = e.cold_friction(w, theta_e);
        const double t_overrun = e.motoring_torque(w) - fr;
        const double floor = std::min(0.0, -s.charge - c_.aux() - p.p_machine_el);
        if (p.p_generator_el < floor) {
            const double p2m = s.p_rot - p.torque * w;
            double eta = p.p_generator_el / p2m;
            for (int it = 0; it < 2; ++it) eta = m2.efficiency(w, floor / eta / w);
            const double p2m_c = floor / eta;
            p.torque = std::max((s.p_rot - p2m_c) / w, t_overrun);
            p.p_generator_el = floor;
        }
        p.fuel = e.fuel_rate(w, p.torque, theta_e);
        p.nox = e.nox_rate(w, p.torque, theta_e);
    }
    p.p_batt = p.p_machine_el + p.p_generator_el + c_.aux();  // Eq. 3.15
    c_.rates(s, y, p);
    p.rate[kGearboxTemp] = 0.0;  // no gearbox
    return p;
}

// ---------------------------------------------------------------------------------------------
// BAS mild hybrid: the conventional car's engine and driveline with the belt machine on the crank.
// ---------------------------------------------------------------------------------------------

class BasModel {
public:
    struct Step : StepBase {
        EngineMode mode = EngineMode::off;
        int gear = -1;              ///< from 0; −1 at standstill
        bool cutoff = false;        ///< overrun fuel cut-off allowed (the kernel's choice for the step)
        double k_ratio = 0;         ///< ω_in/v [1/m]
        double t_machine = 0;       ///< the machine's torque over the step, the kernel's [N·m]
        double t_belt = 0;          ///< what it gives the crank through the belt [N·m]
        double p_fixed = 0;         ///< rises of rotational energy at t_k (a restart's spin-up included) [W]
    };
    using Shafts = detail::ForwardShafts;  ///< J = I_in + I_crank while the clutch is closed
    using Motion = detail::ForwardMotion;
    struct TorqueRange {
        double lo = 0, hi = 0;  ///< engine brake torque at APP = 0 and APP = 1 [N·m]
    };

    BasModel(const BasProblem& p, std::span<const double> controls, const ForwardOptions& o)
        : p_(p), car_(p.car()), d_(p.car().drivetrain), m_(p.car().machine),
          c_(d_.body, d_.engine, p.car().battery, d_.auxiliary_power, p.options().sim, o),
          i_crank_(d_.engine.inertia + car_.belt_ratio * car_.belt_ratio * m_.inertia),
          line_(d_.gearbox, d_.final_drive_efficiency, c_.m_eq(), d_.gearbox.input_inertia) {
        detail::check_controls(controls, p.dimension());
        // The machine's power of each step as the kernel applies it for these controls (its
        // control, its braking share, a restart), held as a constant torque over the step.
        History h;
        p.simulate(controls, h);
        p_em_ = h.machine_power_w;
    }

    const Common& common() const { return c_; }
    Vector initial_state() const {
        const auto& so = p_.options().sim;
        return c_.initial_state(p_.cycle().speed.front(), p_.soc_start(), so.hot_start ? d_.gearbox.theta_2 : so.ambient_k,
                                so.hot_start);
    }
    double final_gearbox_temperature(const Vector& y) const { return y[kGearboxTemp]; }
    int gear(const Step& s) const { return s.gear + 1; }
    int mode(const Step& s) const { return static_cast<int>(s.mode); }

    Step setup(int k, const Vector& y, const Step* previous) const {
        const auto i = static_cast<std::size_t>(k);
        const auto& d = p_.demand()[i];
        const Cycle& cy = p_.cycle();
        Step s;
        s.k = k;
        s.t0 = k * cy.dt;
        s.v0 = cy.speed[i];
        s.accel = cy.step_acceleration(k);
        s.grade = cy.step_grade(k);
        s.mode = d.mode;
        s.standstill = d.mode == EngineMode::off;
        s.on = !s.standstill;
        s.cutoff = d.cutoff;
        c_.limits(s, y);
        if (s.standstill) return s;
        s.gear = d.gear - 1;
        s.k_ratio = d_.overall_ratio(s.gear) / d_.wheel.dynamic_radius;
        s.t_machine = p_em_[i] * d.inv_w_m;
        s.t_belt = car_.belt_ratio * (p_em_[i] >= 0 ? s.t_machine * car_.belt_efficiency : s.t_machine / car_.belt_efficiency);
        const double v = y[kSpeed];
        s.p_fixed = std::max(0.0, energy(s, v) - (previous ? energy(*previous, v) : energy(s, v))) / cy.dt;
        return s;
    }

    Point evaluate(const Step& s, double t, const Vector& y) const {
        Point p;
        c_.drive(s, t, y, [&] { return feed_forward(s, t, y); }, p);
        powertrain(s, y, p);
        c_.rates(s, y, p);
        p.rate[kGearboxTemp] = d_.gearbox.temperature_rate(y[kGearboxTemp], y[kEngineTemp], p.gb_loss,
                                                           std::max(y[kSpeed], 0.0), c_.ambient());
        return p;
    }

private:
    static bool engaged(EngineMode m) { return m == EngineMode::drive || m == EngineMode::slip; }

    /// ω_in = k·v; ω_ICE = ω_in (drive), max(ω_in, ω_engage) (slip), ω_idle with the clutch open.
    Shafts shafts(const Step& s, double v) const {
        const auto& e = d_.engine;
        Shafts sh;
        sh.k = s.k_ratio;
        sh.w_in = sh.k * std::max(v, 0.0);
        if (s.mode == EngineMode::idle) sh.w_e = e.idle_speed;
        if (engaged(s.mode)) {
            const bool follows = s.mode == EngineMode::drive || sh.w_in >= d_.clutch_engage_speed;
            sh.w_e = follows ? sh.w_in : d_.clutch_engage_speed;
            sh.j_engine = follows ? i_crank_ : 0.0;
        }
        sh.j_total = sh.j_engine + d_.gearbox.input_inertia;
        sh.w_map = std::clamp(sh.w_e, e.min_speed(), e.max_speed());
        return sh;
    }
    double energy(const Step& s, double v) const {
        if (s.standstill) return 0.0;
        const Shafts sh = shafts(s, v);
        return 0.5 * (i_crank_ * sh.w_e * sh.w_e + d_.gearbox.input_inertia * sh.w_in * sh.w_in);
    }
    /// Brake torque at APP = 0 (the motoring torque in cut-off, else zero) and APP = 1 (full load).
    TorqueRange torque_range(const Step& s, const Shafts& sh, double theta_e) const {
        const auto& e = d_.engine;
        return {s.cutoff ? e.motoring_torque(sh.w_map) - e.cold_friction(sh.w_map, theta_e) : 0.0, e.max_torque(sh.w_map)};
    }
    /// u_ff as the conventional car's, with the machine's torque at the crank.
    double feed_forward(const Step& s, double t, const Vector& y) const {
        const double need = c_.need(s, t);
        if (!engaged(s.mode)) return std::min(need, 0.0) / c_.brake_max();
        const double theta_gb = y[kGearboxTemp];
        const Shafts sh = shafts(s, c_.target(s, t));
        const TorqueRange r = torque_range(s, sh, y[kEngineTemp]);
        const double t_fixed = s.p_fixed / sh.w_map - s.t_belt + sh.j_total * sh.k * s.accel;
        const double t_engine = line_.mesh_torque_for(s.gear, sh, need, s.accel, theta_gb) + t_fixed;
        if (t_engine >= r.lo) return (t_engine - r.lo) / (r.hi - r.lo);
        const double f_lo = line_.wheel_force(s.gear, sh, r.lo - t_fixed, s.accel, theta_gb);
        return -std::max(f_lo - need, 0.0) / c_.brake_max();
    }
    void powertrain(const Step& s, const Vector& y, Point& p) const {
        const auto& e = d_.engine;
        const double v = y[kSpeed], theta_e = y[kEngineTemp];
        const double f_road = c_.road_force(v, s.grade);
        p.brake_force = p.pedals.brake * c_.brake_max() * c_.friction_share(v);
        p.p_batt = c_.aux();
        if (s.standstill) {
            p.accel = -(f_road + p.brake_force) / c_.m_eq();
            c_.hold(v, c_.m_eq(), p);
            return;
        }
        const Shafts sh = shafts(s, v);
        p.w_e = sh.w_e;
        if (engaged(s.mode)) {
            const TorqueRange r = torque_range(s, sh, theta_e);
            p.torque = r.lo + p.pedals.accelerator * (r.hi - r.lo);
            const Motion mo = line_.engaged(s.gear, sh, p.torque + s.t_belt - s.p_fixed / sh.w_map, f_road + p.brake_force,
                                            y[kGearboxTemp]);
            p.accel = mo.accel;
            p.gb_loss = mo.loss;
            c_.hold(v, mo.mass, p);
        } else {  // clutch open: the engine idles, the car rolls on its brakes
            p.torque = std::max(0.0, s.p_fixed / sh.w_map - s.t_belt);
            p.accel = -(f_road + p.brake_force) / c_.m_eq();
            c_.hold(v, c_.m_eq(), p);
        }
        p.fuel = e.fuel_rate(sh.w_map, p.torque, theta_e);
        p.nox = e.nox_rate(sh.w_map, p.torque, theta_e);
        const double w_m = std::min(car_.belt_ratio * sh.w_map, m_.max_speed());
        p.p_machine = s.t_machine * w_m;
        p.p_machine_el = m_.electric_power(w_m, s.t_machine);  // Eq. 3.1/3.2
        p.p_batt += p.p_machine_el;
    }

    const BasProblem& p_;
    const BasCar& car_;
    const ConventionalCar& d_;
    const Machine& m_;
    Common c_;
    double i_crank_;  ///< I_ICE + r_belt²·I_EM
    detail::ForwardDriveline line_;
    std::vector<double> p_em_;
};

// ---------------------------------------------------------------------------------------------
// The cycle loop and the result.
// ---------------------------------------------------------------------------------------------

void record(ForwardHistory& h, HybridForwardHistory* hh, std::size_t i, int gear, int mode, double t, const Vector& y,
            const Point& p, double theta_gb) {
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
    h.gearbox_temperature_k[i] = theta_gb;
    h.fuel_kg[i] = y[kFuel];
    h.gear[i] = gear;
    h.engine_mode[i] = mode;
    if (!hh) return;
    hh->soc[i] = y[kSoc];
    hh->v_ct_v[i] = y[kVct];
    hh->battery_temperature_k[i] = y[kBatteryTemp];
    hh->battery_current_a[i] = p.battery.current;
    hh->battery_power_w[i] = p.p_batt;
    hh->machine_power_w[i] = p.p_machine;
    hh->machine_electric_power_w[i] = p.p_machine_el;
    hh->generator_electric_power_w[i] = p.p_generator_el;
}

template <class Model, class Problem>
ForwardResult drive(const Model& model, const Problem& problem, const Engine& e, bool plug_in,
                    const ForwardOptions& options, HybridForwardDetail* detail) {
    using Step = typename Model::Step;
    const int n = problem.steps();
    const double dt = problem.cycle().dt;
    ForwardResult r;
    const auto samples = static_cast<std::size_t>(n) + 1;
    r.history.resize(samples);
    HybridForwardHistory* hh = detail ? &detail->history : nullptr;
    if (hh) hh->resize(samples);
    const Vector y = detail::integrate_cycle<Step>(
        options, model.initial_state(), tolerance_scale(), n, dt,
        [&](const Step& s, double t, const Vector& v) { return model.evaluate(s, t, v).rate; },
        [&](int k, const Vector& v, const Step* previous) { return model.setup(k, v, previous); },
        [&](int k, const Step& s, const Vector& v) {
            const double t = k * dt;
            record(r.history, hh, static_cast<std::size_t>(k), model.gear(s), model.mode(s), t, v,
                   model.evaluate(s, t, v), model.final_gearbox_temperature(v));
        },
        r);

    auto& t = r.totals;
    t.fuel_kg = y[kFuel];
    t.nox_kg = y[kNox];
    t.distance_m = y[kDistance];
    t.duration_s = problem.cycle().duration();
    t.final_soc = y[kSoc];
    t.final_engine_temperature_k = y[kEngineTemp];
    t.final_gearbox_temperature_k = model.final_gearbox_temperature(y);
    finish_totals(t, e.density_kg_per_m3, e.fuel_type == FuelType::diesel ? 2640.0 : 2340.0);  // SPEC §7 [g/l]
    if (plug_in && t.distance_km > 0)  // Eq. 4.4: net battery energy from the grid
        t.co2_wtw_g_per_km += std::max(y[kBatteryChem], 0.0) / 3.6e6 * 400.0 / (0.93 * t.distance_km);
    r.fuel_chemical_j = y[kFuel] * e.lhv_j_per_kg;
    r.engine_work_j = y[kWork];
    r.brake_energy_j = y[kBrake];
    r.gearbox_loss_j = y[kGearboxLoss];
    detail::set_tracking_errors(r);
    if (detail) {
        detail->final_v_ct_v = y[kVct];
        detail->final_battery_temperature_k = y[kBatteryTemp];
        detail->battery_chemical_j = y[kBatteryChem];
        detail->battery_loss_j = y[kBatteryLoss];
        detail->machine_electric_j = y[kMachineElec];
        detail->generator_electric_j = y[kGeneratorElec];
    }
    return r;
}

}  // namespace

std::vector<Battery::State> integrate_battery(const BatteryOde& ode, Battery::State start, double current_a, double dt,
                                              int steps, const ForwardOptions& options) {
    validate(options);
    if (!(std::isfinite(dt) && dt > 0) || steps < 0)
        throw std::invalid_argument("integrate_battery: dt must be > 0 and steps >= 0");
    if (!std::isfinite(current_a)) throw std::invalid_argument("integrate_battery: the current must be finite");
    using Vector3 = std::array<double, 3>;
    const auto state = [](const Vector3& y) { return Battery::State{y[0], y[1], y[2]}; };
    std::vector<Battery::State> out;
    ForwardResult counts;
    detail::integrate_cycle<bool>(
        options, Vector3{start.soc, start.v_ct, start.temperature}, Vector3{1.0, 1.0, 1.0}, steps, dt,
        [&](bool fan, double, const Vector3& y) {
            const BatteryOde::Point p = ode.at_current(state(y), current_a, fan);
            return Vector3{p.d_soc, p.d_v_ct, p.d_temperature};
        },
        [&](int, const Vector3& y, const bool*) { return ode.fan(state(y)); },  // latched as in the hybrids
        [&](int, bool, const Vector3& y) { out.push_back(state(y)); }, counts);
    return out;
}

ForwardResult simulate_forward(const ParallelProblem& problem, std::span<const double> controls,
                               const ForwardOptions& options, HybridForwardDetail* detail) {
    validate(options);
    const ParallelModel model(problem, controls, options);
    return drive(model, problem, problem.car().drivetrain.engine, problem.car().plug_in, options, detail);
}

ForwardResult simulate_forward(const SeriesProblem& problem, std::span<const double> controls,
                               const ForwardOptions& options, HybridForwardDetail* detail) {
    validate(options);
    const SeriesModel model(problem, controls, options);
    return drive(model, problem, problem.car().engine, problem.car().plug_in, options, detail);
}

ForwardResult simulate_forward(const BasProblem& problem, std::span<const double> controls, const ForwardOptions& options,
                               HybridForwardDetail* detail) {
    validate(options);
    const BasModel model(problem, controls, options);
    return drive(model, problem, problem.car().drivetrain.engine, problem.car().plug_in, options, detail);
}

ForwardComparison compare_forward(const ConventionalProblem& problem, const ForwardOptions& options) {
    ForwardComparison c;
    c.forward = simulate_forward(problem, options);
    c.kernel = problem.evaluate();
    return c;
}

template <class Topology>
ForwardComparison compare_forward(const HybridProblem<Topology>& problem, std::span<const double> controls,
                                  const ForwardOptions& options) {
    ForwardComparison c;
    c.forward = simulate_forward(problem, controls, options, &c.detail);  // checks the controls first
    History h;
    c.kernel = problem.simulate(controls, h);
    c.controls.assign(controls.begin(), controls.end());
    return c;
}

template ForwardComparison compare_forward(const HybridProblem<P2Topology>&, std::span<const double>,
                                           const ForwardOptions&);
template ForwardComparison compare_forward(const HybridProblem<SeriesTopology>&, std::span<const double>,
                                           const ForwardOptions&);
template ForwardComparison compare_forward(const HybridProblem<BasTopology>&, std::span<const double>,
                                           const ForwardOptions&);

}  // namespace hev
