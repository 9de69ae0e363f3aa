#pragma once
// What the forward cars share (SPEC §4): the road with the friction regularization, and a
// driveline engaged in one gear (Eq. 3.7, 3.9, 3.10), solved for the vehicle's acceleration.
// The conventional car (cvode.cpp) and the parallel hybrid (hybrid.cpp) drive through it; the
// series hybrid, without a gearbox, uses the road only. Internal.
#include <algorithm>
#include <cmath>

#include "hev/components/gearbox.hpp"
#include "hev/components/vehicle.hpp"

namespace hev::detail {

/// Road load and the regularized friction of a forward car.
class ForwardRoad {
public:
    ForwardRoad(const Body& body, double standstill_speed) : body_(body), v_eps_(standstill_speed) {}

    /// σ(v) = clamp(v/v_ε, −1, 1): rolling resistance and brakes, which oppose motion, build up
    /// linearly below the standstill speed v_ε (regularized Coulomb friction). This keeps the
    /// right-hand side Lipschitz at v = 0, where a switch would give CVODE an unbounded Jacobian.
    double friction_share(double v) const { return std::clamp(v / v_eps_, -1.0, 1.0); }
    /// F_road(v, α) of Eq. 3.10 without the inertia term: k_R·M·g·cos α·σ(v) + ½·ρ·c_W·A·v·|v| + M·g·sin α.
    double force(double v, double grade) const {
        const RoadLoad f = body_.road_load(std::abs(v), 0.0, grade);
        return f.rolling * friction_share(v) + std::copysign(f.aero, v) + f.grade;
    }
    double standstill_speed() const { return v_eps_; }

private:
    const Body& body_;
    double v_eps_;
};

/// Shaft speeds for a vehicle speed in a step's gear and mode.
struct ForwardShafts {
    double k = 0;         ///< ω_in/v [1/m]
    double w_in = 0;      ///< gearbox input [rad/s]
    double w_e = 0;       ///< engine [rad/s]
    double w_map = 0;     ///< ω_e held within the engine map's speed range
    double j_engine = 0;  ///< engine inertia turning with the input shaft [kg·m²]
    double j_total = 0;   ///< J: everything turning with the input shaft [kg·m²]
};

/// Vehicle acceleration with the clutch engaged and the torque at the gear mesh.
struct ForwardMotion {
    double accel = 0, t_mesh = 0, loss = 0;
    double mass = 0;  ///< M_eq + η·J·k²: what an extra force at the wheels accelerates [kg]
};

/// Gearbox and final drive engaged in one gear. `map_inertia` is the input-shaft inertia in the
/// gearbox map's torque argument (the kernels' T_in): I_in, plus I_EM for the P2 machine.
class ForwardDriveline {
public:
    ForwardDriveline(const Gearbox& gearbox, double final_drive_efficiency, double equivalent_mass,
                     double map_inertia)
        : gb_(gearbox), eta_fd_(final_drive_efficiency), m_eq_(equivalent_mass), j_map_(map_inertia) {}

    /// ε_gb(gear, |T_in|, ω_in, θ_gb), Eq. 3.9; gear from 0.
    double efficiency(int gear, const ForwardShafts& sh, double t_in, double theta_gb) const {
        return gb_.efficiency(gear, t_in, sh.w_in, theta_gb);
    }

    /// M_eq·a = η·k·(T_avail − J·k·a) − F_ext solved for a, with η by the sign of T_mesh (Eq. 3.7,
    /// 3.10). F_w = η·k·T_mesh is increasing in T_mesh, so exactly one branch is consistent.
    ForwardMotion solve(const ForwardShafts& sh, double t_avail, double f_ext, double eps) const {
        auto branch = [&](double eta) {
            ForwardMotion m;
            m.accel = (eta * sh.k * t_avail - f_ext) / (m_eq_ + eta * sh.j_total * sh.k * sh.k);
            m.t_mesh = t_avail - sh.j_total * sh.k * m.accel;
            m.mass = m_eq_ + eta * sh.j_total * sh.k * sh.k;
            return m;
        };
        ForwardMotion m = branch(eps * eta_fd_);
        if (m.t_mesh < 0) m = branch(1.0 / (eps * eta_fd_));
        const double p_mesh = std::abs(m.t_mesh * sh.w_in);
        m.loss = m.t_mesh >= 0 ? p_mesh * (1.0 - eps) : p_mesh * (1.0 / eps - 1.0);
        return m;
    }

    /// The efficiency depends on the clutch torque T_avail − I_ICE·k·a, which depends on a: four
    /// fixed-point sweeps (a contraction: the inertia terms are small against M_eq).
    ForwardMotion engaged(int gear, const ForwardShafts& sh, double t_avail, double f_ext, double theta_gb) const {
        double eps = efficiency(gear, sh, t_avail, theta_gb);
        for (int it = 0; it < 4; ++it) {
            const ForwardMotion m = solve(sh, t_avail, f_ext, eps);
            eps = efficiency(gear, sh, t_avail - sh.j_engine * sh.k * m.accel, theta_gb);
        }
        return solve(sh, t_avail, f_ext, eps);
    }

    /// F_w = η^±1·k·T_mesh at acceleration a, with ε at the map torque T_mesh + J_map·k·a.
    double wheel_force(int gear, const ForwardShafts& sh, double t_mesh, double accel, double theta_gb) const {
        const double eta = eta_fd_ * efficiency(gear, sh, t_mesh + j_map_ * sh.k * accel, theta_gb);
        return sh.k * t_mesh * (t_mesh >= 0 ? eta : 1.0 / eta);
    }

    /// Inverse of wheel_force: T_mesh = F_w/(k·η) with ε at the resulting map torque (six sweeps,
    /// as the kernel's fixed point).
    double mesh_torque_for(int gear, const ForwardShafts& sh, double force, double accel, double theta_gb) const {
        double t_mesh = force / sh.k;
        for (int it = 0; it < 6; ++it) {
            const double eps = efficiency(gear, sh, t_mesh + j_map_ * sh.k * accel, theta_gb);
            t_mesh = force >= 0 ? force / (sh.k * eps * eta_fd_) : force * eps * eta_fd_ / sh.k;
        }
        return t_mesh;
    }

    double final_drive_efficiency() const { return eta_fd_; }
    double map_inertia() const { return j_map_; }

private:
    const Gearbox& gb_;
    double eta_fd_, m_eq_, j_map_;
};

}  // namespace hev::detail
