#include "vehicle_reader.hpp"

#include <limits>
#include <string>

#include "hev/units.hpp"

namespace hev::io {

void read_body(const JsonReader& r, Body& body) {
    body.mass_kg = r.in_range("mass_kg", vehicle_range::mass_kg);
    body.cw_a_m2 = r.in_range("cw_a_m2", vehicle_range::cw_a_m2);
    body.rolling_resistance = r.in_range("rolling_resistance", vehicle_range::rolling_resistance);
    body.air_density = r.in_range("air_density_kg_per_m3", vehicle_range::air_density_kg_per_m3);
    // Optional: another convention's g (FASTSim uses 9.8 m/s²) reproduces its road load exactly.
    if (r.has("gravity_m_per_s2")) body.gravity = r.in_range("gravity_m_per_s2", Range::closed(9.7, 9.9));
}

namespace {

// `auxiliary_load`: "mechanical" (the default, a load on the crankshaft) or "electrical", drawn
// through an alternator of `alternator_efficiency`, so that the engine carries P/η_alt.
void read_accessory_load(const JsonReader& r, ConventionalCar& c) {
    const bool electrical = r.has("auxiliary_load") && r.choice("auxiliary_load", {"mechanical", "electrical"}) == "electrical";
    if (!electrical) {
        if (r.has("alternator_efficiency"))
            r.fail("alternator_efficiency", "goes with \"auxiliary_load\": \"electrical\" only");
        return;
    }
    c.auxiliary_power /= r.in_range("alternator_efficiency", Range::left_open(0, 1));
}

// A gearless box has no gears to shift and no launch clutch to slip: both objects would be ignored.
void read_gearless_driver(const JsonReader& r, ConventionalCar& c) {
    for (const char* key : {"shift_schedule", "launch"})
        if (r.has(key)) r.fail(key, "has no meaning with a gearless gearbox; remove it");
    const double w = c.gearbox.fixed_input_speed;
    if (w < c.engine.min_speed() || w > c.engine.max_speed())
        r.fail("gearbox", "fixed_input_speed_rpm (" + show(units::rad_s_to_rpm(w)) +
                              " rpm) must lie within the engine's speed range");
    c.clutch_engage_speed = 0;
}

// `fuel_cutoff` (default true): overrun fuel cut-off above `fuel_cutoff_min_speed_rpm`; false
// keeps the engine fuelled in overrun (it then delivers no less than zero brake torque).
void read_fuel_cutoff(const JsonReader& r, ConventionalCar& c) {
    const bool on = r.has("fuel_cutoff") ? r.boolean("fuel_cutoff") : true;
    if (!on) {
        if (r.has("fuel_cutoff_min_speed_rpm"))
            r.fail("fuel_cutoff_min_speed_rpm", "goes with \"fuel_cutoff\": true only; remove it");
        c.fuel_cutoff_min_speed = std::numeric_limits<double>::infinity();
        return;
    }
    c.fuel_cutoff_min_speed =
        units::rpm_to_rad_s(r.in_range("fuel_cutoff_min_speed_rpm", vehicle_range::engine_speed_rpm));
}

}  // namespace

ConventionalCar read_drivetrain(const JsonReader& r, const std::filesystem::path& path) {
    ConventionalCar c;
    c.name = r.has("name") ? r.text("name") : path.stem().string();
    read_body(r, c.body);
    c.engine = load_component<Engine>(r, "engine");
    c.gearbox = load_component<Gearbox>(r, "gearbox");
    c.wheel = load_component<Wheel>(r, "wheel");
    c.wheel_count = r.integer_in("wheel_count", 1, vehicle_range::max_wheels);
    c.final_drive_ratio = r.in_range("final_drive_ratio", vehicle_range::final_drive_ratio);
    c.final_drive_efficiency = r.in_range("final_drive_efficiency", vehicle_range::final_drive_efficiency);
    c.auxiliary_power = r.in_range("auxiliary_power_w", vehicle_range::auxiliary_power_w);
    read_accessory_load(r, c);
    c.stop_start = r.has("stop_start") ? r.boolean("stop_start") : false;
    if (c.gearbox.gearless()) {
        read_gearless_driver(r, c);
    } else {
        const auto s = r.object("shift_schedule");
        c.shift.min_engine_speed = units::rpm_to_rad_s(s.in_range("min_engine_speed_rpm", vehicle_range::engine_speed_rpm));
        c.shift.max_load_fraction = s.in_range("max_load_fraction", Range::left_open(0, 1));
        s.finish();
        const auto l = r.object("launch");
        c.clutch_engage_speed = units::rpm_to_rad_s(l.in_range("clutch_engage_speed_rpm", vehicle_range::engine_speed_rpm));
        if (c.clutch_engage_speed < c.engine.idle_speed || c.clutch_engage_speed > c.engine.max_speed())
            l.fail("clutch_engage_speed_rpm", "must lie within the engine's speed range, from its idle speed up");
        l.finish();
    }
    read_fuel_cutoff(r, c);
    // Gearbox output and final drive always turn with the wheels: lumped into M_eq.
    const double radius = c.wheel.dynamic_radius;
    c.body.wheel_inertia_mass =
        (c.wheel_count * c.wheel.inertia + c.gearbox.output_inertia * c.final_drive_ratio * c.final_drive_ratio) /
        (radius * radius);
    return c;
}

Battery read_battery(const JsonReader& r) {
    const auto b = r.object("battery");
    const auto cell_path = b.path("cell");
    if (!path_exists(cell_path)) b.fail("cell", "refers to a file that does not exist: " + cell_path.string());
    PackLayout l;
    l.series = b.integer_in("cells_in_series", 1, 10000);
    l.parallel = b.integer_in("strings_in_parallel", 1, 10000);
    l.soc_min = b.in_range("soc_min", Range::right_open(0, 1));
    l.soc_max = b.in_range("soc_max", Range::left_open(0, 1));
    if (!(l.soc_min < l.soc_max)) b.fail("soc_max", "must be above soc_min");
    l.soc_derating_band = b.in_range("soc_derating_band", Range::closed(0, 0.5));
    l.temperature_max_k = b.in_range("temperature_max_k", Range::kelvin_closed(250, 400));
    l.temperature_derating_k = b.in_range("temperature_derating_band_k", Range::closed(0, 100));
    l.fan_on_temperature_k = b.in_range("fan_on_temperature_k", Range::kelvin_closed(200, 400));
    l.fan_conductance_w_per_k = b.in_range("fan_conductance_w_per_k", Range::closed(0, 10000));
    l.passive_conductance_w_per_k = b.in_range("passive_conductance_w_per_k", Range::closed(0, 10000));
    // The derating ramps at both SOC bounds must not overlap (Battery's own rule, named here by key).
    if (!(2 * l.soc_derating_band < l.soc_max - l.soc_min))
        b.fail("soc_derating_band", "must fit twice inside the SOC window soc_max - soc_min");
    b.finish();
    return Battery(load_cached<Cell>(cell_path), l);
}

double read_soc_start(const JsonReader& r, const Battery& battery) {
    const double soc = r.in_range("soc_start", vehicle_range::soc_start);
    const auto& l = battery.layout();
    if (soc < l.soc_min || soc > l.soc_max) r.fail("soc_start", "must lie within battery.soc_min..soc_max");
    return soc;
}

bool read_plug_in(const JsonReader& r, const Battery& battery) {
    const bool plug_in = r.boolean("plug_in");
    if (plug_in && battery.nominal_energy_j() < 3.0 * 3.6e6)
        r.fail("plug_in", "needs a battery of at least 3 kWh nominal (this one holds " +
                              show(battery.nominal_energy_j() / 3.6e6) + " kWh)");
    return plug_in;
}

}  // namespace hev::io
