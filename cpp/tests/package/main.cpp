// Runs a car over a cycle through the installed package: prints the fuel [g] and the distance
// [km], and exits 0 when both are plausible.
#include <cstdio>

#include "hev/data.hpp"
#include "hev/io/vehicle.hpp"
#include "hev/powertrains/conventional.hpp"

int main() {
    const auto car = hev::io::load_conventional_car(hev::data::vehicle_path("conventional-ci"));
    const hev::ConventionalProblem problem(car, hev::Cycle::load(hev::data::cycle_path("nedc")));
    const auto totals = problem.evaluate().totals;
    std::printf("fuel_g %.3f distance_km %.3f\n", totals.fuel_kg * 1e3, totals.distance_km);
    return totals.fuel_kg > 0.2 && totals.fuel_kg < 1.0 && totals.distance_km > 10.9 && totals.distance_km < 11.1 ? 0 : 1;
}
