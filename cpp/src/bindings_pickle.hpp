#pragma once
// Pickling of the cars, cycles, options and problems, so that a problem can be sent to a worker
// process (a spawned ProcessPoolExecutor, Dask) and evaluate there bit for bit as here.
//
// A car pickles as its full parameter state: every field of every component (maps as their
// axes and values), not as the vehicle file it was read from. The state is self-contained (a
// worker needs no files, and a vehicle or map file changed after loading cannot change the
// car), and it is exact: doubles travel as IEEE bytes and every table is rebuilt by its own
// constructor from the same axes and values, so lookups give the same bits. The derived parts
// (the engine's interleaved fuel/NOx map, the battery's scaling, the axes' fast-path constants)
// are recomputed from the stored ones as the loaders compute them. A problem pickles as
// (car, cycle, options), a series problem with its OOP cube's options too: the cube is
// regenerated (deterministically) in the receiving process rather than shipped.
//
// Every state carries `state_version`; a state of another version, a missing field or a value
// of the wrong type is an InputError `pickle: TYPE.FIELD: RULE`, and the tables' own checks
// refuse bad maps, so a corrupt state never reaches the kernels.
//
// Adding a field to a car or component: add it to its HEV_*_STATE list below. coverage() counts
// each struct's members against its list (tests/test_study_pickle.py asserts they match), and the
// test round-trips every preset and compares the results bit for bit.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/components/machine.hpp"
#include "hev/components/vehicle.hpp"
#include "hev/cycle.hpp"
#include "hev/errors.hpp"
#include "hev/kernel.hpp"
#include "hev/powertrains/hybrid.hpp"
#include "hev/powertrains/oop.hpp"
#include "hev/vehicle/cars.hpp"

namespace hev::bindings::pickling {

namespace py = pybind11;

inline constexpr int state_version = 1;

/// Reads the fields of one pickled state; `where` names it in errors (e.g. "ParallelCar.machine").
class In {
public:
    In(const py::handle& state, std::string where) : where_(std::move(where)) {
        if (!py::isinstance<py::dict>(state))
            throw InputError("pickle", where_, "must be a dict of fields (got " + type_name(state) + ")");
        d_ = py::reinterpret_borrow<py::dict>(state);
    }
    const std::string& where() const { return where_; }
    std::string field(const char* key) const { return where_.empty() ? key : where_ + "." + key; }

    py::handle get(const char* key) const {
        if (!d_.contains(key)) throw InputError("pickle", field(key), "missing from the state");
        return d_[key];
    }
    In sub(const char* key) const { return In(get(key), field(key)); }

    template <class T>
    T as(const char* key, const char* kind) const {
        const py::handle value = get(key);
        try {
            return value.cast<T>();
        } catch (const py::cast_error&) {
            throw InputError("pickle", field(key), std::string("must be ") + kind + " (got " + type_name(value) + ")");
        }
    }

    static std::string type_name(const py::handle& h) {
        return py::str(py::type::handle_of(h).attr("__name__")).cast<std::string>();
    }

private:
    py::dict d_;
    std::string where_;
};

// ------------------------------------------------------------------ values

inline py::array_t<double> doubles(const std::vector<double>& v) {
    return py::array_t<double>(static_cast<py::ssize_t>(v.size()), v.data());
}

inline void put(py::dict& d, const char* key, double v) { d[key] = v; }
inline void put(py::dict& d, const char* key, int v) { d[key] = v; }
inline void put(py::dict& d, const char* key, bool v) { d[key] = v; }
inline void put(py::dict& d, const char* key, const std::string& v) { d[key] = v; }
inline void put(py::dict& d, const char* key, const std::vector<double>& v) { d[key] = doubles(v); }
inline void put(py::dict& d, const char* key, const std::vector<int>& v) {
    d[key] = py::array_t<int>(static_cast<py::ssize_t>(v.size()), v.data());
}
inline void put(py::dict& d, const char* key, const std::optional<double>& v) {
    d[key] = v ? py::object(py::float_(*v)) : py::object(py::none());
}

inline void take(const In& in, const char* key, double& v) {
    const py::handle h = in.get(key);
    if (!py::isinstance<py::float_>(h) && !py::isinstance<py::int_>(h))
        throw InputError("pickle", in.field(key), "must be a number (got " + In::type_name(h) + ")");
    v = h.cast<double>();
}
inline void take(const In& in, const char* key, int& v) {
    const py::handle h = in.get(key);
    if (!py::isinstance<py::int_>(h) || py::isinstance<py::bool_>(h))
        throw InputError("pickle", in.field(key), "must be an integer (got " + In::type_name(h) + ")");
    v = in.as<int>(key, "an integer within the C int range");
}
inline void take(const In& in, const char* key, bool& v) {
    if (!py::isinstance<py::bool_>(in.get(key)))
        throw InputError("pickle", in.field(key), "must be true or false (got " + In::type_name(in.get(key)) + ")");
    v = in.get(key).cast<bool>();
}
inline void take(const In& in, const char* key, std::string& v) {
    if (!py::isinstance<py::str>(in.get(key)))
        throw InputError("pickle", in.field(key), "must be a string (got " + In::type_name(in.get(key)) + ")");
    v = in.get(key).cast<std::string>();
}
template <class T>
std::vector<T> numbers(const In& in, const char* key, const char* kind) {
    auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(in.get(key));
    if (!a || a.ndim() != 1) {
        PyErr_Clear();
        throw InputError("pickle", in.field(key), std::string("must be a 1-D array of ") + kind);
    }
    return std::vector<T>(a.data(), a.data() + a.size());
}
inline void take(const In& in, const char* key, std::vector<double>& v) { v = numbers<double>(in, key, "numbers"); }
inline void take(const In& in, const char* key, std::vector<int>& v) { v = numbers<int>(in, key, "integers"); }
inline void take(const In& in, const char* key, std::optional<double>& v) {
    if (in.get(key).is_none()) {
        v.reset();
        return;
    }
    double x = 0;
    take(in, key, x);
    v = x;
}

/// An enum as its integer value, checked against its last enumerator on the way back.
template <class E>
    requires std::is_enum_v<E>
void put(py::dict& d, const char* key, E v) {
    d[key] = static_cast<int>(v);
}
template <class E>
void take_enum(const In& in, const char* key, E& v, E last) {
    int i = 0;
    take(in, key, i);
    if (i < 0 || i > static_cast<int>(last))
        throw InputError("pickle", in.field(key), "must be in [0, " + std::to_string(static_cast<int>(last)) + "]");
    v = static_cast<E>(i);
}
inline void take(const In& in, const char* key, FuelType& v) { take_enum(in, key, v, FuelType::gasoline); }
inline void take(const In& in, const char* key, OopTarget& v) { take_enum(in, key, v, OopTarget::nox); }

// ------------------------------------------------------------------ tables: axes and values
// An empty table (a map the file does not have, e.g. an engine without a noise map) travels as None.

inline void put(py::dict& d, const char* key, const Table1D& t) {
    if (t.axis().size() == 0) {
        d[key] = py::none();
        return;
    }
    py::dict s;
    s["x"] = doubles(t.axis().points());
    s["values"] = doubles(t.values());
    d[key] = s;
}
inline void put(py::dict& d, const char* key, const Table2D& t) {
    if (t.x().size() == 0) {
        d[key] = py::none();
        return;
    }
    py::dict s;
    s["x"] = doubles(t.x().points());
    s["y"] = doubles(t.y().points());
    s["values"] = doubles(t.values());
    d[key] = s;
}
inline void take(const In& in, const char* key, Table1D& t) {
    if (in.get(key).is_none()) {
        t = Table1D{};
        return;
    }
    const In s = in.sub(key);
    t = Table1D(Axis(numbers<double>(s, "x", "numbers"), "pickle: " + s.field("x")),
                numbers<double>(s, "values", "numbers"), "pickle: " + s.where());
}
inline void take(const In& in, const char* key, Table2D& t) {
    if (in.get(key).is_none()) {
        t = Table2D{};
        return;
    }
    const In s = in.sub(key);
    t = Table2D(Axis(numbers<double>(s, "x", "numbers"), "pickle: " + s.field("x")),
                Axis(numbers<double>(s, "y", "numbers"), "pickle: " + s.field("y")),
                numbers<double>(s, "values", "numbers"), "pickle: " + s.where());
}
/// A list of tables (a gearbox's maps per gear, a BAS car's braking torque per gear).
template <class Table>
void put(py::dict& d, const char* key, const std::vector<Table>& tables)
    requires std::is_same_v<Table, Table1D> || std::is_same_v<Table, Table2D>
{
    py::list out;
    for (const auto& t : tables) {
        py::dict one;
        put(one, "table", t);
        out.append(one["table"]);
    }
    d[key] = out;
}
template <class Table>
void take(const In& in, const char* key, std::vector<Table>& tables)
    requires std::is_same_v<Table, Table1D> || std::is_same_v<Table, Table2D>
{
    const py::handle h = in.get(key);
    if (!py::isinstance<py::list>(h))
        throw InputError("pickle", in.field(key), "must be a list of tables (got " + In::type_name(h) + ")");
    tables.clear();
    const auto list = py::reinterpret_borrow<py::list>(h);
    for (std::size_t i = 0; i < list.size(); ++i) {
        py::dict one;
        one["table"] = list[i];
        Table t;
        take(In(one, in.field(key) + "[" + std::to_string(i) + "]"), "table", t);
        tables.push_back(std::move(t));
    }
}

// ------------------------------------------------------------------ structs: each field list once
// X(field) for every member the struct has; a struct's state is the dict of its fields.

#define HEV_WARMUP_STATE(X)                                                                          \
    X(thermal_capacity_j_per_k) X(heat_fraction) X(heat_loss_w_per_k) X(warm_temperature_k)        \
    X(cold_temperature_k) X(cold_friction_exponent) X(cold_friction_torque)
#define HEV_EFFICIENCY_CURVE_STATE(X) X(rated_power_w) X(efficiency) X(idle_fuel_power_w)
#define HEV_ENGINE_STATE(X)                                                                             \
    X(name) X(fuel_type) X(lhv_j_per_kg) X(density_kg_per_m3) X(displacement_m3) X(idle_speed) X(inertia) \
    X(fuel) X(nox) X(combustion_noise) X(full_load) X(motoring) X(warmup) X(efficiency_curve)
#define HEV_GEARBOX_THERMAL_STATE(X)                                                                  \
    X(thermal_capacity_j_per_k) X(engine_conductance_w_per_k) X(body_conductance_w_per_k)           \
    X(air_conductance_w_per_k) X(air_conductance_per_speed)
#define HEV_GEARBOX_STATE(X) \
    X(name) X(ratios) X(input_inertia) X(output_inertia) X(theta_1) X(theta_2) X(efficiency_1) X(efficiency_2) X(thermal) X(fixed_input_speed)
#define HEV_MACHINE_STATE(X) X(name) X(inertia) X(efficiency) X(max_motoring_torque) X(max_generating_torque)
#define HEV_CELL_STATE(X)                                                                                  \
    X(name) X(capacity_c) X(nominal_voltage) X(mass_kg) X(specific_heat) X(max_discharge_power)          \
    X(max_charge_power) X(ocv) X(r_ohm) X(r_ct) X(c_dl)
#define HEV_PACK_STATE(X)                                                                                  \
    X(series) X(parallel) X(soc_min) X(soc_max) X(soc_derating_band) X(temperature_max_k)                \
    X(temperature_derating_k) X(fan_on_temperature_k) X(fan_conductance_w_per_k) X(passive_conductance_w_per_k)
#define HEV_BODY_STATE(X) X(mass_kg) X(cw_a_m2) X(rolling_resistance) X(air_density) X(wheel_inertia_mass) X(gravity)
#define HEV_WHEEL_STATE(X) X(tyre) X(dynamic_radius) X(inertia)
#define HEV_SHIFT_STATE(X) X(min_engine_speed) X(max_load_fraction)
#define HEV_CONVENTIONAL_STATE(X)                                                                          \
    X(name) X(body) X(wheel) X(wheel_count) X(engine) X(gearbox) X(final_drive_ratio) X(final_drive_efficiency) \
    X(auxiliary_power) X(stop_start) X(shift) X(clutch_engage_speed) X(fuel_cutoff_min_speed)
#define HEV_PARALLEL_STATE(X) X(drivetrain) X(machine) X(battery) X(soc_start) X(plug_in) X(regen_share)
#define HEV_SERIES_STATE(X)                                                                                 \
    X(name) X(body) X(wheel) X(wheel_count) X(engine) X(traction) X(generator) X(final_drive_ratio)       \
    X(final_drive_efficiency) X(auxiliary_power) X(battery) X(soc_start) X(plug_in) X(regen_share)       \
    X(oop_blend_speed) X(oop_nox_blend_speed)
#define HEV_BAS_STATE(X)                                                                                     \
    X(drivetrain) X(machine) X(belt_ratio) X(belt_efficiency) X(battery) X(soc_start) X(plug_in)           \
    X(release_braking_torque) X(brake_share) X(max_braking_deceleration)
#define HEV_CYCLE_STATE(X) X(name) X(dt) X(speed) X(grade) X(gear) X(file) X(line)
#define HEV_SIM_OPTIONS_STATE(X) X(hot_start) X(ambient_k)
#define HEV_OBJECTIVE_STATE(X) \
    X(fuel_weight) X(nox_weight) X(soc_weight) X(not_supplied_weight) X(noise_weight) X(soc_target) X(soc_tolerance)
#define HEV_HYBRID_OPTIONS_STATE(X) X(sim) X(objective) X(soc_start) X(hold_steps) X(quasi_static)
#define HEV_OOP_OPTIONS_STATE(X)                                                                            \
    X(target) X(system) X(warmup) X(transient) X(linear_transition) X(blend_speed) X(min_speed) X(max_speed) \
    X(speed_step) X(max_acceleration) X(acceleration_points) X(cold_temperature) X(temperature_points)     \
    X(min_torque) X(torque_step) X(nox_heating_value)

// The nested structs: put() writes the dict of the fields, take() reads it (then `finish` for
// what the struct derives from them).
#define HEV_PUT_FIELD(f) put(s, #f, v.f);
#define HEV_TAKE_FIELD(f) take(s, #f, v.f);
#define HEV_STATE_OF(Type, FIELDS)                                                 \
    inline void put(py::dict& d, const char* key, const Type& v) {                \
        py::dict s;                                                                 \
        FIELDS(HEV_PUT_FIELD)                                                       \
        d[key] = s;                                                                 \
    }                                                                               \
    inline void take(const In& in, const char* key, Type& v) {                    \
        const In s = in.sub(key);                                                   \
        FIELDS(HEV_TAKE_FIELD)                                                      \
        finish(s, v);                                                               \
    }

// What a struct derives from its fields, and the shapes the kernels index by without checks:
// a state whose parts do not fit together is refused here rather than read out of bounds.
template <class T>
void finish(const In&, T&) {}
inline bool same_grid(const Table2D& a, const Table2D& b) {
    return a.x().points() == b.x().points() && a.y().points() == b.y().points();
}
inline void finish(const In& in, Engine& e) {
    if (e.fuel.x().size() == 0) throw InputError("pickle", in.field("fuel"), "must be a map (got none)");
    if (!same_grid(e.fuel, e.nox)) throw InputError("pickle", in.field("nox"), "must be on the fuel map's grid");
    if (e.has_combustion_noise() && !same_grid(e.fuel, e.combustion_noise))
        throw InputError("pickle", in.field("combustion_noise"), "must be on the fuel map's grid");
    for (const auto* t : {&e.full_load, &e.motoring})
        if (t->axis().size() == 0)
            throw InputError("pickle", in.field(t == &e.full_load ? "full_load" : "motoring"), "must be a curve (got none)");
    e.fuel_nox = Table2DSet<2>({&e.fuel, &e.nox});  // as Engine::load builds it
}
inline void finish(const In& in, Gearbox& g) {
    if (g.ratios.empty() || g.efficiency_1.size() != g.ratios.size() || g.efficiency_2.size() != g.ratios.size())
        throw InputError("pickle", in.field("efficiency_1"), "must hold one map per gear at each temperature");
    for (const auto* maps : {&g.efficiency_1, &g.efficiency_2})
        for (const auto& t : *maps)
            if (t.x().size() == 0) throw InputError("pickle", in.field("efficiency_1"), "must hold a map for every gear");
}
inline void finish(const In& in, Machine& m) {
    if (m.efficiency.x().size() == 0 || m.max_motoring_torque.axis().size() == 0 ||
        m.max_generating_torque.axis().size() == 0)
        throw InputError("pickle", in.field("efficiency"), "must be a map with both torque limits");
}
inline void finish(const In& in, Cell& c) {
    for (const auto* t : {&c.ocv, &c.r_ohm, &c.r_ct, &c.c_dl})
        if (!same_grid(c.ocv, *t) || t->x().size() == 0)
            throw InputError("pickle", in.field("ocv"), "must be four maps on one grid (ocv, r_ohm, r_ct, c_dl)");
}
inline void finish(const In& in, BasCar& c) {
    if (c.release_braking_torque.size() != c.drivetrain.gearbox.ratios.size() || c.brake_share.x().size() == 0)
        throw InputError("pickle", in.field("release_braking_torque"),
                         "must hold one curve per gear, with the brake-share map beside it");
}
inline void finish(const In& in, Cycle& c) {
    // The checks of a cycle built from arrays; the stored fields themselves are kept as they are.
    (void)Cycle::from_speeds(c.name, c.dt, c.speed, c.grade, c.gear);
    if (c.grade.size() != c.speed.size()) throw InputError("pickle", in.field("grade"), "must have one value per sample");
    if (!c.line.empty() && c.line.size() != c.speed.size())
        throw InputError("pickle", in.field("line"), "must have one value per sample or none");
}

HEV_STATE_OF(EngineWarmup, HEV_WARMUP_STATE)
HEV_STATE_OF(EngineEfficiencyCurve, HEV_EFFICIENCY_CURVE_STATE)

/// An optional part (an engine's efficiency curve): its state, or None without one.
template <class T>
void put(py::dict& d, const char* key, const std::optional<T>& v)
    requires std::is_class_v<T>
{
    if (v)
        put(d, key, *v);
    else
        d[key] = py::none();
}
template <class T>
void take(const In& in, const char* key, std::optional<T>& v)
    requires std::is_class_v<T>
{
    if (in.get(key).is_none()) {
        v.reset();
        return;
    }
    T value;
    take(in, key, value);
    v = std::move(value);
}

HEV_STATE_OF(Engine, HEV_ENGINE_STATE)
HEV_STATE_OF(GearboxThermal, HEV_GEARBOX_THERMAL_STATE)
HEV_STATE_OF(Gearbox, HEV_GEARBOX_STATE)
HEV_STATE_OF(Machine, HEV_MACHINE_STATE)
HEV_STATE_OF(Cell, HEV_CELL_STATE)
HEV_STATE_OF(PackLayout, HEV_PACK_STATE)
HEV_STATE_OF(Body, HEV_BODY_STATE)
HEV_STATE_OF(Wheel, HEV_WHEEL_STATE)
HEV_STATE_OF(ShiftSchedule, HEV_SHIFT_STATE)

// The battery keeps its cell and layout private: it travels as them and is rebuilt from them.
inline void put(py::dict& d, const char* key, const Battery& b) {
    py::dict s;
    put(s, "cell", b.cell());
    put(s, "layout", b.layout());
    d[key] = s;
}
inline void take(const In& in, const char* key, Battery& b) {
    const In s = in.sub(key);
    Cell cell;
    PackLayout layout;
    take(s, "cell", cell);
    take(s, "layout", layout);
    b = Battery(std::move(cell), layout);
}

HEV_STATE_OF(ConventionalCar, HEV_CONVENTIONAL_STATE)
HEV_STATE_OF(ParallelCar, HEV_PARALLEL_STATE)
HEV_STATE_OF(SeriesCar, HEV_SERIES_STATE)
HEV_STATE_OF(BasCar, HEV_BAS_STATE)
HEV_STATE_OF(Cycle, HEV_CYCLE_STATE)
HEV_STATE_OF(SimOptions, HEV_SIM_OPTIONS_STATE)
HEV_STATE_OF(Objective, HEV_OBJECTIVE_STATE)
HEV_STATE_OF(HybridOptions, HEV_HYBRID_OPTIONS_STATE)
HEV_STATE_OF(OopOptions, HEV_OOP_OPTIONS_STATE)

#undef HEV_STATE_OF
#undef HEV_TAKE_FIELD
#undef HEV_PUT_FIELD

// ------------------------------------------------------------------ the top-level states

/// The pickled state of a value: {"state_version": 1, "<Type>": its fields}.
template <class T>
py::dict state_of(const T& value, const char* type) {
    py::dict d;
    d["state_version"] = state_version;
    put(d, type, value);
    return d;
}

/// The value a pickled state describes (InputError naming the field when it is not one).
template <class T>
T from_state(const py::handle& state, const char* type) {
    const In top(state, "");
    int version = 0;
    take(top, "state_version", version);
    if (version != state_version)
        throw InputError("pickle", std::string(type) + ".state_version",
                         "must be " + std::to_string(state_version) + " (got " + std::to_string(version) +
                             ": pickled by another version of hevcpp)");
    T value;
    take(top, type, value);
    return value;
}

// ------------------------------------------------------------------ coverage: no field left behind
// The number of members of an aggregate, counted by brace-initializing it from ever more
// placeholders that convert to anything; against the fields its state lists (plus those it
// derives). A member added to a car or component but not to its list shows here (and in the
// Python test), instead of silently travelling as its default.

struct AnyField {
    template <class T>
    operator T() const;  // never called: only overload resolution sees it
};
template <class T, class... Fields>
consteval std::size_t member_count() {
    if constexpr (requires { T{Fields{}..., AnyField{}}; })
        return member_count<T, Fields..., AnyField>();
    else
        return sizeof...(Fields);
}

#define HEV_COUNT_FIELD(f) +1
#define HEV_COVERAGE(Type, FIELDS, derived) \
    out[#Type] = py::make_tuple(member_count<Type>(), 0 FIELDS(HEV_COUNT_FIELD) + (derived));
/// {type: (members of the struct, members its state carries or derives)}; equal when none is missing.
inline py::dict coverage() {
    py::dict out;
    HEV_COVERAGE(EngineWarmup, HEV_WARMUP_STATE, 0)
    HEV_COVERAGE(EngineEfficiencyCurve, HEV_EFFICIENCY_CURVE_STATE, 0)
    HEV_COVERAGE(Engine, HEV_ENGINE_STATE, 1)  // fuel_nox: interleaved from fuel and nox
    HEV_COVERAGE(GearboxThermal, HEV_GEARBOX_THERMAL_STATE, 0)
    HEV_COVERAGE(Gearbox, HEV_GEARBOX_STATE, 0)
    HEV_COVERAGE(Machine, HEV_MACHINE_STATE, 0)
    HEV_COVERAGE(Cell, HEV_CELL_STATE, 0)
    HEV_COVERAGE(PackLayout, HEV_PACK_STATE, 0)
    HEV_COVERAGE(Body, HEV_BODY_STATE, 0)
    HEV_COVERAGE(Wheel, HEV_WHEEL_STATE, 0)
    HEV_COVERAGE(ShiftSchedule, HEV_SHIFT_STATE, 0)
    HEV_COVERAGE(ConventionalCar, HEV_CONVENTIONAL_STATE, 0)
    HEV_COVERAGE(ParallelCar, HEV_PARALLEL_STATE, 0)
    HEV_COVERAGE(SeriesCar, HEV_SERIES_STATE, 0)
    HEV_COVERAGE(BasCar, HEV_BAS_STATE, 0)
    HEV_COVERAGE(Cycle, HEV_CYCLE_STATE, 0)
    HEV_COVERAGE(SimOptions, HEV_SIM_OPTIONS_STATE, 0)
    HEV_COVERAGE(Objective, HEV_OBJECTIVE_STATE, 0)
    HEV_COVERAGE(HybridOptions, HEV_HYBRID_OPTIONS_STATE, 0)
    HEV_COVERAGE(OopOptions, HEV_OOP_OPTIONS_STATE, 0)
    return out;
}
#undef HEV_COVERAGE
#undef HEV_COUNT_FIELD

/// A problem's state is a tuple of its parts (car, cycle, options, ...).
inline void expect_size(const py::tuple& t, std::size_t n, const char* type) {
    if (t.size() != n)
        throw InputError("pickle", type, "must be a tuple of " + std::to_string(n) + " parts (got " +
                                             std::to_string(t.size()) + ")");
}
template <class T>
T element(const py::tuple& t, std::size_t i, const char* type, const char* part) {
    try {
        return t[i].cast<T>();
    } catch (const py::cast_error&) {
        throw InputError("pickle", std::string(type) + "." + part,
                         "has the wrong type (got " + In::type_name(t[i]) + ")");
    }
}

/// py::pickle for a plain value type: its state dict out, the value back.
template <class T>
auto value_pickle(const char* type) {
    return py::pickle([type](const T& v) { return state_of(v, type); },
                      [type](const py::dict& state) { return from_state<T>(state, type); });
}

}  // namespace hev::bindings::pickling
