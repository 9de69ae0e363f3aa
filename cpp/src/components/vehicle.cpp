#include "hev/components/vehicle.hpp"

#include <cmath>

#include "../json_reader.hpp"
#include "hev/units.hpp"

namespace hev {

Wheel Wheel::load(const std::filesystem::path& path) {
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-wheel", 1);
    Wheel w;
    w.tyre = r.text("tyre");
    // Physical ranges: docs/file-formats.md lists the same numbers.
    w.dynamic_radius = r.in_range("dynamic_radius_m", io::Range::closed(0.1, 1.5));
    w.inertia = r.in_range("inertia_kg_m2", io::Range::closed(0, 50));
    r.finish();
    return w;
}

RoadLoad Body::road_load(double v, double a, double alpha) const {
    RoadLoad f;
    const double weight = mass_kg * gravity;
    // A level road (most steps of most cycles) without the library calls: cos(±0) = 1, sin(±0) = ±0.
    const bool level = alpha == 0.0;
    f.rolling = v > 0 ? rolling_resistance * weight * (level ? 1.0 : std::cos(alpha)) : 0.0;
    f.aero = 0.5 * air_density * cw_a_m2 * v * v;
    f.grade = weight * (level ? alpha : std::sin(alpha));
    f.inertia = equivalent_mass() * a;
    return f;
}

}  // namespace hev
