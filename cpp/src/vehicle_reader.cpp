#include "vehicle_reader.hpp"

#include "hev/units.hpp"

namespace hev::io {

ConventionalCar read_drivetrain(const JsonReader& r, const std::filesystem::path& path) {
    ConventionalCar c;
    c.name = r.has("name") ? r.text("name") : path.stem().string();
    c.body.mass_kg = r.positive("mass_kg");
    c.body.cw_a_m2 = r.positive("cw_a_m2");
    c.body.rolling_resistance = r.non_negative("rolling_resistance");
    c.body.air_density = r.positive("air_density_kg_per_m3");
    c.engine = load_component<Engine>(r, "engine");
    c.gearbox = load_component<Gearbox>(r, "gearbox");
    c.wheel = load_component<Wheel>(r, "wheel");
    c.wheel_count = r.integer("wheel_count", 1);
    c.final_drive_ratio = r.positive("final_drive_ratio");
    c.final_drive_efficiency = r.fraction("final_drive_efficiency");
    c.auxiliary_power = r.non_negative("auxiliary_power_w");
    c.stop_start = r.has("stop_start") ? r.boolean("stop_start") : false;
    const auto s = r.object("shift_schedule");
    c.shift.min_engine_speed = units::rpm_to_rad_s(s.positive("min_engine_speed_rpm"));
    c.shift.max_load_fraction = s.fraction("max_load_fraction");
    s.finish();
    const auto l = r.object("launch");
    c.clutch_engage_speed = units::rpm_to_rad_s(l.positive("clutch_engage_speed_rpm"));
    if (c.clutch_engage_speed < c.engine.idle_speed)
        l.fail("clutch_engage_speed_rpm", "must be at or above the engine's idle speed");
    l.finish();
    c.fuel_cutoff_min_speed = units::rpm_to_rad_s(r.non_negative("fuel_cutoff_min_speed_rpm"));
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
    if (!std::filesystem::exists(cell_path)) b.fail("cell", "refers to a file that does not exist: " + cell_path.string());
    PackLayout l;
    l.series = b.integer("cells_in_series", 1);
    l.parallel = b.integer("strings_in_parallel", 1);
    l.soc_min = b.fraction("soc_min");
    l.soc_max = b.fraction("soc_max");
    if (!(l.soc_min < l.soc_max)) b.fail("soc_max", "must be above soc_min");
    l.soc_derating_band = b.non_negative("soc_derating_band");
    l.temperature_max_k = b.positive("temperature_max_k");
    l.temperature_derating_k = b.non_negative("temperature_derating_band_k");
    l.fan_on_temperature_k = b.positive("fan_on_temperature_k");
    l.fan_conductance_w_per_k = b.non_negative("fan_conductance_w_per_k");
    l.passive_conductance_w_per_k = b.non_negative("passive_conductance_w_per_k");
    b.finish();
    try {
        return Battery(Cell::load(cell_path), l);
    } catch (const InputError& e) {
        b.fail("(layout)", e.what());
    }
}

}  // namespace hev::io
