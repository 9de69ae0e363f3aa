// The generic GA: settings validation, convergence on analytic functions, determinism for any
// thread count, checkpoint/resume, interruption, seeds, elitism and the operator-time report.
#include <doctest/doctest.h>
#include <omp.h>

#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <numbers>
#include <string>
#include <string_view>
#include <vector>

#include "hev/errors.hpp"
#include "hev/optim/ga.hpp"
#include "hev/optim/refine.hpp"
#include "test_util.hpp"

using namespace hev;
using namespace hev::optim;
namespace fs = std::filesystem;

namespace {

/// x* of the shifted test functions: gene j sits at 0.5·sin(j + 1).
double shift(int j) { return 0.5 * std::sin(j + 1.0); }

/// Σ (x_j − x*_j)², minimum 0 at x*.
BatchFitness sphere(int dim, int threads = 1) {
    return [dim, threads](std::span<const double> pop, std::span<double> f) {
        const auto n = static_cast<long>(f.size());
#pragma omp parallel for schedule(static) num_threads(threads)
        for (long i = 0; i < n; ++i) {
            double v = 0;
            for (int j = 0; j < dim; ++j) {
                const double x = pop[static_cast<std::size_t>(i * dim + j)] - shift(j);
                v += x * x;
            }
            f[static_cast<std::size_t>(i)] = v;
        }
    };
}

/// Rastrigin Σ (y² − 10 cos 2πy + 10), y = x − x*: minimum 0 at x*, next local minima ≈ 1.
BatchFitness rastrigin(int dim) {
    return [dim](std::span<const double> pop, std::span<double> f) {
        for (std::size_t i = 0; i < f.size(); ++i) {
            double v = 0;
            for (int j = 0; j < dim; ++j) {
                const double y = pop[i * static_cast<std::size_t>(dim) + static_cast<std::size_t>(j)] - shift(j);
                v += y * y - 10 * std::cos(2 * std::numbers::pi * y) + 10;
            }
            f[i] = v;
        }
    };
}

GaSettings small(std::uint64_t seed = 1) {
    GaSettings s;
    s.population = 40;
    s.generations = 30;
    s.seed = seed;
    s.stall_generations = 0;
    return s;
}

bool same_bits(double a, double b) { return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b); }

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i)
        if (!same_bits(a[i], b[i])) return false;
    return true;
}

/// Everything but the clock readings.
void check_same(const GaResult& a, const GaResult& b) {
    CHECK(a.status == b.status);
    CHECK(a.generations == b.generations);
    CHECK(a.evaluations == b.evaluations);
    CHECK(same_bits(a.best_fitness, b.best_fitness));
    CHECK(same_bits(a.best, b.best));
    CHECK(same_bits(a.population, b.population));
    CHECK(same_bits(a.fitness, b.fitness));
    REQUIRE(a.history.size() == b.history.size());
    for (std::size_t g = 0; g < a.history.size(); ++g) {
        const auto &x = a.history[g], &y = b.history[g];
        CHECK(x.generation == y.generation);
        CHECK(x.evaluations == y.evaluations);
        CHECK(same_bits(x.best, y.best));
        CHECK(same_bits(x.best_so_far, y.best_so_far));
        CHECK(same_bits(x.mean, y.mean));
        CHECK(same_bits(x.worst, y.worst));
    }
}

fs::path temp(const std::string& name) {
    const auto p = hev::test::temp_dir() / name;
    fs::remove(p);
    fs::remove(fs::path(p.string() + ".tmp"));
    return p;
}

std::vector<double> box(int dim, double v) { return std::vector<double>(static_cast<std::size_t>(dim), v); }

}  // namespace

TEST_CASE("every invalid setting throws InputError quoting the value") {
    const auto bad = [](const std::function<void(GaSettings&)>& edit, const std::string& field, const std::string& got) {
        GaSettings s;
        edit(s);
        CAPTURE(field);
        CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, box(3, 0), box(3, 1)), doctest::Contains(field.c_str()), InputError);
        CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, box(3, 0), box(3, 1)), doctest::Contains(("(got " + got + ")").c_str()),
                             InputError);
    };
    bad([](auto& s) { s.population = 1; }, "population", "1");
    bad([](auto& s) { s.population = -5; }, "population", "-5");
    bad([](auto& s) { s.generations = 0; }, "generations", "0");
    bad([](auto& s) { s.elite = 200; }, "elite", "200");
    bad([](auto& s) { s.elite = -1; }, "elite", "-1");
    bad([](auto& s) { s.tournament_size = 0; }, "tournament_size", "0");
    bad([](auto& s) { s.tournament_size = 201; }, "tournament_size", "201");
    bad([](auto& s) { s.crossover_rate = 1.5; }, "crossover_rate", "1.5");
    bad([](auto& s) { s.crossover_rate = -0.1; }, "crossover_rate", "-0.1");
    bad([](auto& s) { s.crossover_rate = std::numeric_limits<double>::quiet_NaN(); }, "crossover_rate", "nan");
    bad([](auto& s) { s.mutation_rate = 2; }, "mutation_rate", "2");
    bad([](auto& s) { s.blend_alpha = -0.5; }, "blend_alpha", "-0.5");
    bad([](auto& s) { s.blend_alpha = std::numeric_limits<double>::infinity(); }, "blend_alpha", "inf");
    bad([](auto& s) { s.mutation_scale_start = -1; }, "mutation_scale_start", "-1");
    bad([](auto& s) { s.mutation_scale_end = 0.5; }, "mutation_scale_end", "0.5");  // above start 0.1
    bad([](auto& s) { s.mutation_scale_end = 0; }, "mutation_scale_end", "0");      // geometric needs > 0
    bad([](auto& s) { s.stall_generations = -1; }, "stall_generations", "-1");
    bad([](auto& s) { s.stall_tolerance = -1e-3; }, "stall_tolerance", "-0.001");
    bad([](auto& s) { s.max_seconds = 0; }, "max_seconds", "0");
    bad([](auto& s) { s.max_seconds = std::numeric_limits<double>::quiet_NaN(); }, "max_seconds", "nan");
    bad([](auto& s) { s.checkpoint_every = -2; }, "checkpoint_every", "-2");
    bad([](auto& s) { s.threads = -1; }, "threads", "-1");
    bad([](auto& s) { s.threads = 100000; }, "threads", "100000");
    bad([](auto& s) { s.checkpoint_every = 5; }, "checkpoint_path", "5");
    bad([](auto& s) { s.selection = static_cast<Selection>(9); }, "selection", "9");
    bad([](auto& s) { s.crossover = static_cast<Crossover>(7); }, "crossover", "7");

    // Linear allows σ_end = 0.
    GaSettings lin;
    lin.mutation_schedule = MutationSchedule::linear;
    lin.mutation_scale_end = 0;
    CHECK_NOTHROW(GeneticAlgorithm(lin, box(3, 0), box(3, 1)));
}

TEST_CASE("bad bounds and seeds are rejected with the gene and value") {
    const GaSettings s;
    const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, {}, {}), doctest::Contains("at least one gene"), InputError);
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, box(3, 0), box(2, 1)), doctest::Contains("has 2 genes where lower has 3"),
                         InputError);
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, {0, nan}, {1, 1}), doctest::Contains("gene 1 must be finite (got nan)"),
                         InputError);
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, {0, 0}, {1, inf}), doctest::Contains("gene 1 must be finite (got inf)"),
                         InputError);
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, {0, 2}, {1, 1.5}), doctest::Contains("gene 1 has lower 2 > upper 1.5"),
                         InputError);
    CHECK_NOTHROW(GeneticAlgorithm(s, {0, 1}, {1, 1}));  // a fixed gene is allowed

    GaSettings t = small();
    t.population = 4;
    const GeneticAlgorithm ga(t, box(2, -1), box(2, 1));
    CHECK_THROWS_WITH_AS(ga.run(sphere(2), std::vector<double>{1, 2, 3}), doctest::Contains("not a multiple"), InputError);
    CHECK_THROWS_WITH_AS(ga.run(sphere(2), std::vector<double>(10, 0.0)),
                         doctest::Contains("5 individuals, more than the population 4"), InputError);
    CHECK_THROWS_WITH_AS(ga.run(sphere(2), std::vector<double>{0, nan}), doctest::Contains("individual 0 gene 1 is NaN"),
                         InputError);
    CHECK_THROWS_AS(ga.run(BatchFitness{}), InputError);
}

TEST_CASE("enum names round-trip and an unknown name lists the choices") {
    for (auto v : {Selection::tournament, Selection::stochastic_universal}) CHECK(selection_from_string(to_string(v)) == v);
    for (auto v : {Crossover::uniform, Crossover::blend, Crossover::two_point})
        CHECK(crossover_from_string(to_string(v)) == v);
    for (auto v : {MutationSchedule::linear, MutationSchedule::geometric})
        CHECK(mutation_schedule_from_string(to_string(v)) == v);
    for (auto v : {GaStatus::generations, GaStatus::stall, GaStatus::time, GaStatus::interrupted})
        CHECK(ga_status_from_string(to_string(v)) == v);
    CHECK_THROWS_WITH_AS(crossover_from_string("scatter"),
                         doctest::Contains("unknown value 'scatter' (choose one of: uniform, blend, two_point)"),
                         InputError);
}

TEST_CASE("the mutation scale runs from start to end, linearly or geometrically") {
    GaSettings s;
    s.generations = 11;
    s.mutation_scale_start = 0.2;
    s.mutation_scale_end = 0.002;
    const GeneticAlgorithm geo(s, box(1, 0), box(1, 1));
    CHECK(geo.mutation_scale(1) == doctest::Approx(0.2));
    CHECK(geo.mutation_scale(6) == doctest::Approx(0.02));  // geometric mean at the midpoint
    CHECK(geo.mutation_scale(11) == doctest::Approx(0.002));
    s.mutation_schedule = MutationSchedule::linear;
    const GeneticAlgorithm lin(s, box(1, 0), box(1, 1));
    CHECK(lin.mutation_scale(6) == doctest::Approx(0.101));
    CHECK(lin.mutation_scale(11) == doctest::Approx(0.002));
}

TEST_CASE("sphere in 20-D: within 1e-3 of the minimum 0 for every crossover") {
    const int dim = 20;
    for (auto c : {Crossover::uniform, Crossover::blend, Crossover::two_point}) {
        CAPTURE(to_string(c));
        GaSettings s;
        s.population = 100;
        s.generations = 300;
        s.seed = 11;
        s.crossover = c;
        const GeneticAlgorithm ga(s, box(dim, -5.12), box(dim, 5.12));
        const auto r = ga.run(sphere(dim));
        CHECK(r.best_fitness < 1e-3);
        for (int j = 0; j < dim; ++j) CHECK(std::abs(r.best[static_cast<std::size_t>(j)] - shift(j)) < 0.05);
        CHECK(r.history.back().best == doctest::Approx(r.best_fitness));
    }
}

TEST_CASE("shifted Rastrigin in 10-D: within 1e-3 of the global minimum 0") {
    const int dim = 10;
    for (auto sel : {Selection::tournament, Selection::stochastic_universal}) {
        CAPTURE(to_string(sel));
        GaSettings s;
        s.population = 200;
        s.generations = 500;
        s.mutation_rate = 0.1;
        s.selection = sel;
        s.seed = 5;
        const GeneticAlgorithm ga(s, box(dim, -5.12), box(dim, 5.12));
        const auto r = ga.run(rastrigin(dim));
        CHECK(r.best_fitness < 1e-3);  // any local minimum other than x* costs ≥ 0.99
    }
}

TEST_CASE("the same seed gives the same history and best, another seed does not") {
    const int dim = 8;
    GaSettings s = small(42);
    const GeneticAlgorithm ga(s, box(dim, -2), box(dim, 2));
    const auto a = ga.run(sphere(dim));
    const auto b = ga.run(sphere(dim));
    check_same(a, b);
    s.seed = 43;
    const auto c = GeneticAlgorithm(s, box(dim, -2), box(dim, 2)).run(sphere(dim));
    CHECK_FALSE(same_bits(a.best, c.best));
}

TEST_CASE("1 and 2 threads, in the fitness and in breeding, give bit-identical results") {
    const int dim = 600;  // population × dimension above the threshold of parallel breeding
    for (auto sel : {Selection::tournament, Selection::stochastic_universal})
        for (auto c : {Crossover::uniform, Crossover::blend, Crossover::two_point}) {
            CAPTURE(to_string(sel));
            CAPTURE(to_string(c));
            GaSettings s = small(7);
            s.population = 64;
            s.generations = 12;
            s.selection = sel;
            s.crossover = c;
            s.threads = 1;
            const auto one = GeneticAlgorithm(s, box(dim, -1), box(dim, 1)).run(sphere(dim, 1));
            s.threads = 2;
            const auto two = GeneticAlgorithm(s, box(dim, -1), box(dim, 1)).run(sphere(dim, 2));
            check_same(one, two);
        }
}

TEST_CASE("history: one record per generation with evaluations counted once per new row") {
    GaSettings s = small();
    s.elite = 3;
    const auto r = GeneticAlgorithm(s, box(4, -1), box(4, 1)).run(sphere(4));
    CHECK(r.status == GaStatus::generations);
    CHECK(r.generations == 30);
    REQUIRE(r.history.size() == 31);
    for (std::size_t g = 0; g < r.history.size(); ++g) {
        const auto& h = r.history[g];
        CHECK(h.generation == static_cast<int>(g));
        CHECK(h.evaluations == 40 + static_cast<std::int64_t>(g) * 37);
        CHECK(h.best <= h.mean);
        CHECK(h.mean <= h.worst);
        if (g > 0) CHECK(h.seconds >= r.history[g - 1].seconds);
    }
    CHECK(r.evaluations == 40 + 30 * 37);
    CHECK(r.population.size() == 40 * 4);
    CHECK(r.fitness.size() == 40);
}

TEST_CASE("elitism keeps the best monotone non-increasing") {
    for (int elite : {1, 4}) {
        GaSettings s = small(3);
        s.elite = elite;
        s.generations = 60;
        s.mutation_scale_start = 0.5;  // strong mutation: without elites the best would wander
        s.mutation_scale_end = 0.2;
        const auto r = GeneticAlgorithm(s, box(6, -3), box(6, 3)).run(rastrigin(6));
        for (std::size_t g = 1; g < r.history.size(); ++g) {
            CHECK(r.history[g].best <= r.history[g - 1].best);
            CHECK(r.history[g].best == r.history[g].best_so_far);
        }
    }
    // Without elites only the best so far is monotone, and the result is still the best seen.
    GaSettings s = small(3);
    s.elite = 0;
    const auto r = GeneticAlgorithm(s, box(6, -3), box(6, 3)).run(rastrigin(6));
    double best = std::numeric_limits<double>::infinity();
    for (const auto& h : r.history) {
        best = std::min(best, h.best);
        CHECK(h.best_so_far == best);
    }
    CHECK(r.best_fitness == best);
}

TEST_CASE("a seed at the optimum is the best from generation 0, and seeds are clamped into the bounds") {
    const int dim = 5;
    std::vector<double> opt(dim);
    for (int j = 0; j < dim; ++j) opt[static_cast<std::size_t>(j)] = shift(j);
    GaSettings s = small();
    const GeneticAlgorithm ga(s, box(dim, -1), box(dim, 1));
    const auto r = ga.run(sphere(dim), opt);
    CHECK(r.history[0].best == 0.0);
    for (const auto& h : r.history) CHECK(h.best == 0.0);
    CHECK(same_bits(r.best, opt));

    std::vector<double> first_rows;
    const BatchFitness spy = [&](std::span<const double> pop, std::span<double> f) {
        if (first_rows.empty()) first_rows.assign(pop.begin(), pop.begin() + 2 * dim);
        sphere(dim)(pop, f);
    };
    std::vector<double> wild = {9, -9, 0.25, 9, -9, /**/ -3, 0, 0, 0, 3};
    (void)ga.run(spy, wild);
    const std::vector<double> clamped = {1, -1, 0.25, 1, -1, -1, 0, 0, 0, 1};
    CHECK(first_rows == clamped);
}

TEST_CASE("a NaN fitness ranks as +inf") {
    GaSettings s = small();
    const BatchFitness f = [](std::span<const double> pop, std::span<double> out) {
        for (std::size_t i = 0; i < out.size(); ++i)
            out[i] = pop[i * 2] > 0 ? std::numeric_limits<double>::quiet_NaN() : pop[i * 2];
    };
    const auto r = GeneticAlgorithm(s, box(2, -1), box(2, 1)).run(f);
    CHECK(std::isfinite(r.best_fitness));
    CHECK(r.best_fitness < -0.9);  // the minimum is x = −1, far from the NaN half
    CHECK(std::isinf(r.history[0].worst));
    CHECK(std::isinf(r.history[0].mean));
}

TEST_CASE("a stop flag returns the best so far with status interrupted") {
    GaSettings s = small();
    std::atomic<bool> stop{false};
    GaHooks hooks;
    hooks.stop = &stop;
    int calls = 0;
    hooks.progress = [&](const GaGeneration& g) {
        ++calls;
        if (g.generation == 5) stop = true;
    };
    const GeneticAlgorithm ga(s, box(4, -1), box(4, 1));
    const auto r = ga.run(sphere(4), {}, hooks);
    CHECK(r.status == GaStatus::interrupted);
    CHECK(r.generations == 5);
    CHECK(calls == 6);
    CHECK(r.history.size() == 6);
    CHECK(r.best_fitness == r.history.back().best_so_far);
    std::vector<double> f(1);
    sphere(4)(r.best, f);
    CHECK(f[0] == r.best_fitness);

    // Set before the run: only the initial population is evaluated.
    stop = true;
    const auto r0 = ga.run(sphere(4), {}, GaHooks{{}, &stop});
    CHECK(r0.status == GaStatus::interrupted);
    CHECK(r0.generations == 0);
    CHECK(r0.evaluations == 40);
}

TEST_CASE("stall and wall time end a run") {
    GaSettings s = small();
    s.generations = 1000;
    s.stall_generations = 7;
    const BatchFitness flat = [](std::span<const double>, std::span<double> f) {
        for (auto& x : f) x = 1.0;
    };
    const auto r = GeneticAlgorithm(s, box(3, -1), box(3, 1)).run(flat);
    CHECK(r.status == GaStatus::stall);
    CHECK(r.generations == 7);

    // A best of 0 that stays 0 is a stall too (relative tolerance of |0|).
    std::vector<double> zero = {shift(0), shift(1), shift(2)};
    const auto z = GeneticAlgorithm(s, box(3, -1), box(3, 1)).run(sphere(3), zero);
    CHECK(z.status == GaStatus::stall);
    CHECK(z.generations == 7);

    s.stall_generations = 0;
    s.max_seconds = 0.3;  // ~30 generations of 10 ms; room for at least one on a loaded machine
    const BatchFitness slow = [](std::span<const double> pop, std::span<double> f) {
        const auto t0 = std::chrono::steady_clock::now();
        while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(10)) {
        }
        sphere(3)(pop, f);
    };
    const auto t = GeneticAlgorithm(s, box(3, -1), box(3, 1)).run(slow);
    CHECK(t.status == GaStatus::time);
    CHECK(t.generations >= 1);
    CHECK(t.generations < 1000);
}

TEST_CASE("checkpoint at generation 10 of 30, resume: the same result as an uninterrupted run") {
    for (auto sel : {Selection::tournament, Selection::stochastic_universal}) {
        CAPTURE(to_string(sel));
        const int dim = 12;
        GaSettings s = small(99);
        s.selection = sel;
        s.crossover = Crossover::two_point;
        s.stall_generations = 15;
        s.stall_tolerance = 1e-12;
        const auto whole = GeneticAlgorithm(s, box(dim, -2), box(dim, 2)).run(sphere(dim));
        CHECK(whole.generations == 30);

        const auto file = temp("ga-resume-" + to_string(sel) + ".ckpt");
        s.checkpoint_path = file;
        s.checkpoint_every = 4;
        std::atomic<bool> stop{false};
        GaHooks hooks;
        hooks.stop = &stop;
        hooks.progress = [&](const GaGeneration& g) {
            if (g.generation == 10) stop = true;
        };
        const GeneticAlgorithm ga(s, box(dim, -2), box(dim, 2));
        const auto first = ga.run(sphere(dim), {}, hooks);
        CHECK(first.status == GaStatus::interrupted);
        CHECK(first.generations == 10);
        REQUIRE(fs::exists(file));
        CHECK_FALSE(fs::exists(fs::path(file.string() + ".tmp")));

        const auto resumed = ga.resume(file, sphere(dim));
        check_same(resumed, whole);
        CHECK(resumed.history[5].seconds == first.history[5].seconds);  // history carried over
        CHECK(resumed.fitness_seconds >= first.fitness_seconds);

        // The final checkpoint resumes to the finished result at once.
        const auto again = ga.resume(file, sphere(dim));
        check_same(again, whole);
        CHECK(again.evaluations == whole.evaluations);
    }
}

TEST_CASE("checkpoints are written whole: every K generations, and no .tmp is left behind") {
    const auto file = temp("ga-every.ckpt");
    GaSettings s = small();
    s.checkpoint_path = file;
    s.checkpoint_every = 3;
    std::vector<bool> present;
    GaHooks hooks;
    hooks.progress = [&](const GaGeneration& g) {
        // A checkpoint exists from generation 3 on, and never a half-written .tmp between calls.
        present.push_back(fs::exists(file));
        CHECK_FALSE(fs::exists(fs::path(file.string() + ".tmp")));
        (void)g;
    };
    const auto r = GeneticAlgorithm(s, box(3, -1), box(3, 1)).run(sphere(3), {}, hooks);
    CHECK(present[0] == false);
    CHECK(present[3] == false);  // progress is called before the checkpoint of its generation
    CHECK(present[4] == true);
    CHECK(fs::exists(file));
    CHECK_FALSE(fs::exists(fs::path(file.string() + ".tmp")));
    CHECK(r.checkpoint_seconds > 0);

    // An unwritable place fails loudly and leaves nothing.
    GaSettings bad = small();
    bad.checkpoint_path = hev::test::temp_dir() / "no-such-dir" / "x.ckpt";
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(bad, box(3, -1), box(3, 1)).run(sphere(3)),
                         doctest::Contains("cannot open"), InputError);
    CHECK_FALSE(fs::exists(bad.checkpoint_path));
}

TEST_CASE("resume rejects missing, corrupt, truncated and mismatched checkpoints, naming the file") {
    const int dim = 4;
    const auto file = temp("ga-bad.ckpt");
    GaSettings s = small(5);
    s.generations = 6;
    s.checkpoint_path = file;
    const GeneticAlgorithm ga(s, box(dim, -1), box(dim, 1));
    (void)ga.run(sphere(dim));
    std::string bytes;
    {
        std::ifstream in(file, std::ios::binary);
        bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    const auto variant = [&](const std::string& name, const std::string& content) {
        const auto p = temp(name);
        std::ofstream(p, std::ios::binary) << content;
        return p;
    };
    const auto rejects = [&](const GeneticAlgorithm& g, const fs::path& p, const std::string& what) {
        CAPTURE(what);
        CHECK_THROWS_WITH_AS(g.resume(p, sphere(dim)), doctest::Contains(p.string().c_str()), InputError);
        CHECK_THROWS_WITH_AS(g.resume(p, sphere(dim)), doctest::Contains(what.c_str()), InputError);
    };

    CHECK_NOTHROW(ga.resume(file, sphere(dim)));
    rejects(ga, temp("ga-missing.ckpt"), "cannot open");
    rejects(ga, variant("ga-text.ckpt", "{\"not\": \"a checkpoint\"}"), "bad magic");
    rejects(ga, variant("ga-trunc.ckpt", bytes.substr(0, bytes.size() / 2)), "truncated");
    rejects(ga, variant("ga-trunc2.ckpt", bytes.substr(0, 20)), "truncated");
    rejects(ga, variant("ga-long.ckpt", bytes + "xx"), "trailing bytes");
    std::string flipped = bytes;
    flipped[bytes.size() / 2] = static_cast<char>(flipped[bytes.size() / 2] ^ 0x10);
    rejects(ga, variant("ga-flip.ckpt", flipped), "checksum");

    const auto other = [&](const std::function<void(GaSettings&)>& edit) {
        GaSettings t = s;
        t.checkpoint_path.clear();
        edit(t);
        return GeneticAlgorithm(t, box(dim, -1), box(dim, 1));
    };
    rejects(other([](auto& t) { t.population = 41; }), file, "population: the checkpoint was written with 40, these settings have 41");
    rejects(other([](auto& t) { t.seed = 6; }), file, "seed");
    rejects(other([](auto& t) { t.crossover = Crossover::blend; }), file, "crossover: the checkpoint was written with uniform, these settings have blend");
    rejects(other([](auto& t) { t.mutation_rate = 0.5; }), file, "mutation_rate");
    rejects(other([](auto& t) { t.generations = 7; }), file, "generations");
    // Settings that do not change the trajectory may differ.
    CHECK_NOTHROW(other([](auto& t) { t.max_seconds = 100; t.threads = 3; }).resume(file, sphere(dim)));

    const GeneticAlgorithm wider(s, box(dim + 1, -1), box(dim + 1, 1));
    rejects(wider, file, "dimension: the checkpoint has 4 genes, this problem 5");
    auto up = box(dim, 1);
    up[2] = 1.5;
    const GeneticAlgorithm moved(s, box(dim, -1), up);
    rejects(moved, file, "upper: gene 2 is 1 in the checkpoint, 1.5 here");
}

TEST_CASE("resume refuses a checkpoint written for another problem, naming the first field that differs") {
    const int dim = 3;
    const auto file = temp("ga-fingerprint.ckpt");
    GaSettings s = small(5);
    s.generations = 4;
    s.checkpoint_path = file;
    s.fingerprint.add("vehicle", "parallel-ci");
    s.fingerprint.add("hot_start", fingerprint_value(true));
    s.fingerprint.add("ambient_k", fingerprint_value(298.15));
    const auto full = GeneticAlgorithm(s, box(dim, -1), box(dim, 1)).run(sphere(dim));
    const auto with = [&](const std::function<void(Fingerprint&)>& edit) {
        GaSettings t = s;
        t.checkpoint_path.clear();  // resuming must not overwrite the file under test
        edit(t.fingerprint);
        return GeneticAlgorithm(t, box(dim, -1), box(dim, 1));
    };
    const auto refused = [&](const GeneticAlgorithm& g, const std::string& message) {
        CAPTURE(message);
        CHECK_THROWS_WITH_AS(g.resume(file, sphere(dim)), doctest::Contains(message.c_str()), InputError);
    };
    // The same fingerprint resumes to the same result.
    CHECK(with([](auto&) {}).resume(file, sphere(dim)).best == full.best);
    refused(with([](auto& f) { f.fields[1].second = "false"; }),
            file.string() + ": fingerprint.hot_start: checkpoint was written for true, this run has false; "
                            "resume the same problem or start afresh");
    // Two fields differ: the first in the checkpoint's order is named.
    refused(with([](auto& f) { f.fields[0].second = "parallel-si"; f.fields[2].second = "300"; }),
            "fingerprint.vehicle: checkpoint was written for parallel-ci, this run has parallel-si");
    // Exact: the last bit of a double counts.
    refused(with([](auto& f) { f.fields[2].second = fingerprint_value(std::nextafter(298.15, 400.0)); }),
            "fingerprint.ambient_k: checkpoint was written for 298.14999999999998, this run has 298.15000000000003");
    refused(with([](auto& f) { f.fields.pop_back(); }), "fingerprint.ambient_k: checkpoint was written for 298.14999999999998, this run has no such field");
    refused(with([](auto& f) { f.add("target", "nox"); }), "fingerprint.target: checkpoint was written for no such field, this run has nox");
    // A fingerprint is checked before the settings: another problem is named as such.
    refused(with([](auto& f) { f.fields[1].second = "false"; }), "fingerprint.hot_start");
}

TEST_CASE("fingerprint values and digests are exact and stable") {
    CHECK(fingerprint_value(0.1) == "0.10000000000000001");
    CHECK(std::stod(fingerprint_value(1.0 / 3.0)) == 1.0 / 3.0);
    CHECK(fingerprint_value(false) == "false");
    CHECK(digest(std::string_view("")) == "cbf29ce484222325");  // FNV-1a 64 offset basis
    CHECK(digest(std::string_view("a")) == "af63dc4c8601ec8c");
    const auto file = temp("ga-digest.txt");
    std::ofstream(file, std::ios::binary) << "a";
    CHECK(file_digest(file) == "af63dc4c8601ec8c");
    CHECK_THROWS_WITH_AS(file_digest(temp("ga-no-such-file")), doctest::Contains("ga-no-such-file"), InputError);
}

TEST_CASE("the time outside the fitness callback is measured") {
    GaSettings s = small();
    s.generations = 10;
    const BatchFitness slow = [](std::span<const double> pop, std::span<double> f) {
        const auto t0 = std::chrono::steady_clock::now();
        while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(2)) {
        }
        sphere(20)(pop, f);
    };
    const auto r = GeneticAlgorithm(s, box(20, -1), box(20, 1)).run(slow);
    CHECK(r.fitness_seconds >= 11 * 0.002);
    CHECK(r.operator_seconds > 0);
    CHECK(r.operator_share() > 0);
    CHECK(r.operator_share() < 0.5);  // 40 × 20 genes of breeding against 2 ms of fitness
    CHECK(r.wall_seconds >= r.fitness_seconds + r.operator_seconds);
}

// ---------------------------------------------------------------- balanced coordinate search

namespace {

/// A resource allocation with the benchmark optimizer's shape: cost Σ a_j (x_j − m_j)², budget
/// Σ x_j − B, objective cost + W·|budget| with a steep W. Its optimum (Lagrange):
/// x_j = m_j + λ/(2 a_j), λ = 2 (B − Σ m) / Σ 1/a_j.
struct Allocation {
    int dim = 40;
    double total = 5.0, weight = 1e4;
    double a(int j) const { return 1.0 + 0.5 * std::sin(3.0 * j); }
    double m(int j) const { return 0.3 * std::cos(j + 0.5); }
    double optimum_cost() const {
        double sm = 0, inv = 0;
        for (int j = 0; j < dim; ++j) sm += m(j), inv += 1 / a(j);
        const double lambda = 2 * (total - sm) / inv;
        double c = 0;
        for (int j = 0; j < dim; ++j) c += a(j) * std::pow(lambda / (2 * a(j)), 2);
        return c;
    }
    BudgetedFitness fitness(long long* rows = nullptr) const {
        return [this, rows](std::span<const double> pop, std::span<BudgetedValue> out) {
            if (rows) *rows += static_cast<long long>(out.size());
            for (std::size_t i = 0; i < out.size(); ++i) {
                double c = 0, b = -total;
                for (int j = 0; j < dim; ++j) {
                    const double x = pop[i * static_cast<std::size_t>(dim) + static_cast<std::size_t>(j)];
                    c += a(j) * (x - m(j)) * (x - m(j));
                    b += x;
                }
                out[i] = {c + weight * std::abs(b), c, b};
            }
        };
    }
};

}  // namespace

TEST_CASE("refine_balanced trades along a steep budget to the constrained optimum, where single moves stall") {
    const Allocation p;
    const auto lo = box(p.dim, -1.0), hi = box(p.dim, 1.0);
    const auto start = box(p.dim, p.total / p.dim);  // meets the budget: every single move pays W
    RefineSettings s;
    s.step_end = 1e-6;
    s.max_sweeps = 5000;
    long long rows = 0;
    const auto r = refine_balanced(p.fitness(&rows), lo, hi, start, s);
    const double best = p.optimum_cost();
    CHECK(r.start_objective > best + 0.1);
    CHECK(r.value.objective == doctest::Approx(best).epsilon(1e-3));
    CHECK(std::abs(r.value.budget) < 1e-6);
    CHECK(r.evaluations == rows);
    CHECK(r.accepted > 0);
    CHECK_FALSE(r.stopped);

    const auto g = GeneticAlgorithm(small(), lo, hi).run(
        [&](std::span<const double> pop, std::span<double> f) {
            std::vector<BudgetedValue> v(f.size());
            p.fitness()(pop, v);
            for (std::size_t i = 0; i < f.size(); ++i) f[i] = v[i].objective;
        },
        start);
    CHECK(g.best_fitness > best + 0.1);  // the GA from the same start stays far above it
}

TEST_CASE("refine_balanced never worsens its start, is deterministic, and stops on the flag") {
    const Allocation p;
    const auto lo = box(p.dim, -1.0), hi = box(p.dim, 1.0);
    std::vector<double> start(static_cast<std::size_t>(p.dim));
    for (int j = 0; j < p.dim; ++j) start[static_cast<std::size_t>(j)] = 0.2 * std::sin(j);
    RefineSettings s;
    s.max_sweeps = 30;
    const auto a = refine_balanced(p.fitness(), lo, hi, start, s);
    const auto b = refine_balanced(p.fitness(), lo, hi, start, s);
    CHECK(a.value.objective <= a.start_objective);
    CHECK(same_bits(a.best, b.best));
    CHECK(a.sweeps == b.sweeps);
    // From its own result a second refinement keeps it or improves on it.
    const auto c = refine_balanced(p.fitness(), lo, hi, a.best, s);
    CHECK(c.value.objective <= a.value.objective);
    std::atomic<bool> stop{true};
    const auto d = refine_balanced(p.fitness(), lo, hi, start, s, &stop);
    CHECK(d.stopped);
    CHECK(d.sweeps == 0);
    CHECK(same_bits(d.best, start));
}

TEST_CASE("refine_balanced rejects bad settings and sizes with InputError") {
    const Allocation p;
    const auto lo = box(p.dim, -1.0), hi = box(p.dim, 1.0), start = box(p.dim, 0.0);
    const auto refuse = [&](auto edit, const char* field) {
        RefineSettings s;
        edit(s);
        CHECK_THROWS_WITH_AS(refine_balanced(p.fitness(), lo, hi, start, s), doctest::Contains(field), InputError);
    };
    refuse([](RefineSettings& s) { s.step_start = 0; }, "step_start");
    refuse([](RefineSettings& s) { s.step_ratio = 2; }, "step_ratio");
    refuse([](RefineSettings& s) { s.step_end = 0; }, "step_end");
    refuse([](RefineSettings& s) { s.max_sweeps = -1; }, "max_sweeps");
    refuse([](RefineSettings& s) { s.prices = 0; }, "prices");
    CHECK_THROWS_AS(refine_balanced(p.fitness(), lo, hi, box(3, 0.0), {}), InputError);
    CHECK_THROWS_AS(refine_balanced(p.fitness(), lo, box(p.dim - 1, 1.0), start, {}), InputError);
}

TEST_CASE("max_evaluations stops a call between generations, reproducibly, and resume continues it exactly") {
    const int dim = 8;
    GaSettings s = small(5);
    const auto whole = GeneticAlgorithm(s, box(dim, -2), box(dim, 2)).run(sphere(dim));
    const auto file = temp("ga-budget.ckpt");
    s.checkpoint_path = file;
    s.max_evaluations = 100;  // the first generation (40 rows) and two of 38 new rows each
    const GeneticAlgorithm ga(s, box(dim, -2), box(dim, 2));
    const auto first = ga.run(sphere(dim));
    CHECK(first.status == GaStatus::interrupted);
    CHECK(first.generations == 2);
    CHECK(first.evaluations == 116);
    GaResult r = first;
    int calls = 1;
    while (r.status == GaStatus::interrupted) r = ga.resume(file, sphere(dim)), ++calls;
    CHECK(calls == 1 + (30 - 2 + 2) / 3);  // each resumed call breeds three generations (114 rows)
    check_same(r, whole);
    s.max_evaluations = -1;
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(s, box(dim, -2), box(dim, 2)), doctest::Contains("max_evaluations"),
                         InputError);
}

TEST_CASE("a checkpoint carries the caller's note; one written before the first generation holds the note alone") {
    const int dim = 5;
    GaSettings s = small(3);
    s.generations = 6;
    const auto file = temp("ga-note.ckpt");
    s.checkpoint_path = file;
    s.checkpoint_note = std::string("workflow\0state", 14);
    const GeneticAlgorithm ga(s, box(dim, -1), box(dim, 1));

    ga.write(nullptr, "before the GA");
    const auto before = ga.read(file);
    CHECK_FALSE(before.started);
    CHECK(before.note == "before the GA");
    CHECK(before.state.history.empty());
    CHECK_THROWS_WITH_AS(ga.resume(file, sphere(dim)), doctest::Contains("before the GA's first generation"), InputError);

    const auto run = ga.run(sphere(dim));
    const auto after = ga.read(file);
    CHECK(after.started);
    CHECK(after.note == s.checkpoint_note);
    check_same(after.state, run);

    // A result written back reads back whole, under another note.
    ga.write(&run, "final phase");
    const auto again = ga.read(file);
    CHECK(again.note == "final phase");
    check_same(again.state, run);
    check_same(ga.resume(file, sphere(dim)), run);
    GaResult cut = run;
    cut.fitness.pop_back();
    CHECK_THROWS_AS(ga.write(&cut, ""), InputError);

    // The note is not compared: another note resumes; another fingerprint does not.
    GaSettings other = s;
    other.checkpoint_note = "other";
    check_same(GeneticAlgorithm(other, box(dim, -1), box(dim, 1)).resume(file, sphere(dim)), run);
    other.fingerprint.add("vehicle", "x");
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(other, box(dim, -1), box(dim, 1)).read(file),
                         doctest::Contains("fingerprint.vehicle"), InputError);
    GaSettings no_path = s;
    no_path.checkpoint_path.clear();
    CHECK_THROWS_WITH_AS(GeneticAlgorithm(no_path, box(dim, -1), box(dim, 1)).write(nullptr, ""),
                         doctest::Contains("checkpoint_path"), InputError);
}

TEST_CASE("resume_refinement continues a stopped search to the uninterrupted search's point, bit for bit") {
    const Allocation p;
    const auto lo = box(p.dim, -1.0), hi = box(p.dim, 1.0);
    std::vector<double> start(static_cast<std::size_t>(p.dim));
    for (int j = 0; j < p.dim; ++j) start[static_cast<std::size_t>(j)] = 0.2 * std::sin(j);
    RefineSettings s;
    s.max_sweeps = 60;
    const auto whole = refine_balanced(p.fitness(), lo, hi, start, s);
    REQUIRE(whole.sweeps > 10);

    // Stopped after every 7th sweep (the flag is read before each sweep), then continued.
    std::atomic<bool> stop{false};
    std::vector<int> seen;
    const RefineProgress every_seventh = [&](const RefineResult& r) {
        seen.push_back(r.sweeps);
        if (r.sweeps % 7 == 0) stop = true;
    };
    auto r = refine_balanced(p.fitness(), lo, hi, start, s, &stop, {}, every_seventh);
    int calls = 1;
    while (r.stopped) {
        CHECK(r.sweeps % 7 == 0);
        stop = false;
        r = resume_refinement(p.fitness(), lo, hi, r, s, &stop, {}, every_seventh);
        ++calls;
    }
    CHECK(calls == 1 + whole.sweeps / 7);
    CHECK(seen.size() == static_cast<std::size_t>(whole.sweeps));
    CHECK(same_bits(r.best, whole.best));
    CHECK(same_bits(r.value.objective, whole.value.objective));
    CHECK(r.sweeps == whole.sweeps);
    CHECK(r.accepted == whole.accepted);
    CHECK(r.evaluations == whole.evaluations);
    CHECK(same_bits(r.step, whole.step));
    // A finished search continued stays where it is.
    const auto done = resume_refinement(p.fitness(), lo, hi, whole, s);
    CHECK(same_bits(done.best, whole.best));
    CHECK(done.evaluations == whole.evaluations);
    RefineResult no_step = whole;
    no_step.step = 0;
    CHECK_THROWS_WITH_AS(resume_refinement(p.fitness(), lo, hi, no_step, s), doctest::Contains("state.step"), InputError);
    RefineResult short_state = whole;
    short_state.best.pop_back();
    CHECK_THROWS_WITH_AS(resume_refinement(p.fitness(), lo, hi, short_state, s), doctest::Contains("state.best"),
                         InputError);
}
