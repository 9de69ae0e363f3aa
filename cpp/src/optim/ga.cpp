#include "hev/optim/ga.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <numeric>
#include <sstream>
#include <system_error>
#include <type_traits>

#include "hev/errors.hpp"
#include "hev/optim/bytes.hpp"

namespace hev::optim {

struct GeneticAlgorithm::State {
    int generation = 0;
    std::int64_t evaluations = 0;
    std::vector<double> population;  ///< P × dim row-major
    std::vector<double> fitness;     ///< P
    std::vector<double> best;        ///< best individual seen
    double best_fitness = std::numeric_limits<double>::infinity();
    std::vector<GaGeneration> history;
    // seconds accumulated before this call (from the checkpoint), then during it
    double wall = 0, fitness_s = 0, operator_s = 0, checkpoint_s = 0;
};

namespace {

constexpr const char* kWhere = "GaSettings";

// ---------------------------------------------------------------- names

template <class E, std::size_t N>
std::string name_of(E v, const std::array<const char*, N>& names) {
    const auto i = static_cast<std::size_t>(v);
    return i < N ? names[i] : "?";
}

template <class E, std::size_t N>
E parse(const std::string& s, const std::array<const char*, N>& names, const char* what) {
    std::string list;
    for (std::size_t i = 0; i < N; ++i) {
        if (s == names[i]) return static_cast<E>(i);
        list += (i ? ", " : "") + std::string(names[i]);
    }
    throw InputError(kWhere, what, "unknown value '" + s + "' (choose one of: " + list + ")");
}

constexpr std::array<const char*, 2> kSelection{"tournament", "stochastic_universal"};
constexpr std::array<const char*, 3> kCrossover{"uniform", "blend", "two_point"};
constexpr std::array<const char*, 2> kSchedule{"linear", "geometric"};
constexpr std::array<const char*, 4> kStatus{"generations", "stall", "time", "interrupted"};

std::string fmt(double v) {
    std::ostringstream o;
    o << std::setprecision(12) << v;
    return o.str();
}

// ---------------------------------------------------------------- counter-based random streams

constexpr std::uint64_t kGolden = 0x9e3779b97f4a7c15ULL;

constexpr std::uint64_t mix64(std::uint64_t z) {
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

enum class Purpose : std::uint64_t { init = 1, select = 2, crossover = 3, mutate = 4, sus = 5 };

/// SplitMix64 sequence keyed by (seed, generation, row, purpose): the numbers a row draws in a
/// generation do not depend on any other row, so rows can be bred in any order or in parallel.
class Stream {
public:
    Stream(std::uint64_t seed, int generation, int row, Purpose purpose) {
        std::uint64_t h = mix64(seed + kGolden);
        h = mix64(h ^ (static_cast<std::uint64_t>(purpose) * kGolden));
        h = mix64(h ^ (static_cast<std::uint64_t>(static_cast<std::uint32_t>(generation)) + kGolden));
        h = mix64(h ^ (static_cast<std::uint64_t>(static_cast<std::uint32_t>(row)) * 0xd1b54a32d192ed03ULL));
        state_ = h;
    }
    std::uint64_t bits() { return mix64(state_ += kGolden); }
    /// [0, 1)
    double uniform() { return static_cast<double>(bits() >> 11) * 0x1.0p-53; }
    /// (0, 1]
    double uniform_open0() { return static_cast<double>((bits() >> 11) + 1) * 0x1.0p-53; }
    /// integer in [0, n)
    int below(int n) {
        const int k = static_cast<int>(uniform() * n);
        return k < n ? k : n - 1;
    }
    /// N(0, 1) by the ziggurat method (Marsaglia & Tsang 2000, 128 layers): one draw and a
    /// multiply in 98.8 % of calls.
    double normal();

private:
    std::uint64_t state_;
};

/// Ziggurat tables for N(0, 1), built once.
struct Ziggurat {
    static constexpr double r = 3.442619855899;  ///< start of the tail
    std::array<std::uint32_t, 128> k{};
    std::array<double, 128> w{}, f{};
    Ziggurat() {
        const double m1 = 2147483648.0, vn = 9.91256303526217e-3;
        double dn = r, tn = dn;
        const double q = vn / std::exp(-0.5 * dn * dn);
        k[0] = static_cast<std::uint32_t>((dn / q) * m1);
        k[1] = 0;
        w[0] = q / m1;
        w[127] = dn / m1;
        f[0] = 1.0;
        f[127] = std::exp(-0.5 * dn * dn);
        for (int i = 126; i >= 1; --i) {
            dn = std::sqrt(-2.0 * std::log(vn / dn + std::exp(-0.5 * dn * dn)));
            k[static_cast<std::size_t>(i + 1)] = static_cast<std::uint32_t>((dn / tn) * m1);
            tn = dn;
            f[static_cast<std::size_t>(i)] = std::exp(-0.5 * dn * dn);
            w[static_cast<std::size_t>(i)] = dn / m1;
        }
    }
    static const Ziggurat& get() {
        static const Ziggurat z;
        return z;
    }
};

double Stream::normal() {
    const Ziggurat& z = Ziggurat::get();
    for (;;) {
        const auto hz = static_cast<std::int32_t>(static_cast<std::uint32_t>(bits() >> 32));
        const auto iz = static_cast<std::size_t>(hz & 127);
        const auto mag = static_cast<std::uint32_t>(hz < 0 ? -static_cast<std::int64_t>(hz) : hz);
        const double x = hz * z.w[iz];
        if (mag < z.k[iz]) return x;
        if (iz == 0) {  // the tail beyond r
            double xt, y;
            do {
                xt = -std::log(uniform_open0()) / Ziggurat::r;
                y = -std::log(uniform_open0());
            } while (y + y < xt * xt);
            return hz > 0 ? Ziggurat::r + xt : -Ziggurat::r - xt;
        }
        if (z.f[iz] + uniform() * (z.f[iz - 1] - z.f[iz]) < std::exp(-0.5 * x * x)) return x;
    }
}

// ---------------------------------------------------------------- validation

void require(bool ok, const char* field, const std::string& rule) {
    if (!ok) throw InputError(kWhere, field, rule);
}

void validate(const GaSettings& s) {
    const auto got = [](double v) { return " (got " + fmt(v) + ")"; };
    const auto goti = [](long long v) { return " (got " + std::to_string(v) + ")"; };
    require(s.population >= 2, "population", "must be at least 2" + goti(s.population));
    require(s.generations >= 1, "generations", "must be at least 1" + goti(s.generations));
    require(s.elite >= 0 && s.elite < s.population, "elite",
            "must lie in 0..population − 1 = " + std::to_string(s.population - 1) + goti(s.elite));
    require(static_cast<std::size_t>(s.selection) < kSelection.size(), "selection",
            "unknown value" + goti(static_cast<int>(s.selection)));
    require(s.tournament_size >= 1 && s.tournament_size <= s.population, "tournament_size",
            "must lie in 1..population = " + std::to_string(s.population) + goti(s.tournament_size));
    require(static_cast<std::size_t>(s.crossover) < kCrossover.size(), "crossover",
            "unknown value" + goti(static_cast<int>(s.crossover)));
    require(s.crossover_rate >= 0 && s.crossover_rate <= 1, "crossover_rate", "must lie in [0, 1]" + got(s.crossover_rate));
    require(std::isfinite(s.blend_alpha) && s.blend_alpha >= 0, "blend_alpha",
            "must be finite and ≥ 0" + got(s.blend_alpha));
    require(s.mutation_rate >= 0 && s.mutation_rate <= 1, "mutation_rate", "must lie in [0, 1]" + got(s.mutation_rate));
    require(static_cast<std::size_t>(s.mutation_schedule) < kSchedule.size(), "mutation_schedule",
            "unknown value" + goti(static_cast<int>(s.mutation_schedule)));
    require(std::isfinite(s.mutation_scale_start) && s.mutation_scale_start >= 0, "mutation_scale_start",
            "must be finite and ≥ 0" + got(s.mutation_scale_start));
    require(std::isfinite(s.mutation_scale_end) && s.mutation_scale_end >= 0, "mutation_scale_end",
            "must be finite and ≥ 0" + got(s.mutation_scale_end));
    require(s.mutation_scale_end <= s.mutation_scale_start, "mutation_scale_end",
            "must not exceed mutation_scale_start = " + fmt(s.mutation_scale_start) + got(s.mutation_scale_end));
    if (s.mutation_schedule == MutationSchedule::geometric) {
        require(s.mutation_scale_start > 0, "mutation_scale_start",
                "must be > 0 for the geometric schedule" + got(s.mutation_scale_start));
        require(s.mutation_scale_end > 0, "mutation_scale_end",
                "must be > 0 for the geometric schedule" + got(s.mutation_scale_end));
    }
    require(s.stall_generations >= 0, "stall_generations", "must be ≥ 0 (0: no stall test)" + goti(s.stall_generations));
    require(std::isfinite(s.stall_tolerance) && s.stall_tolerance >= 0, "stall_tolerance",
            "must be finite and ≥ 0" + got(s.stall_tolerance));
    require(s.max_seconds > 0, "max_seconds", "must be > 0 (infinity: no limit)" + got(s.max_seconds));
    require(s.max_evaluations >= 0, "max_evaluations", "must be ≥ 0 (0: no limit)" + goti(s.max_evaluations));
    // The same range as every entry point's thread count (hev::max_threads): far more threads
    // than that make the OpenMP runtime fail to start them.
    constexpr int max_threads = 1024;
    require(s.threads >= 0 && s.threads <= max_threads, "threads",
            "must be in [1, " + std::to_string(max_threads) + "], or 0 for the OpenMP default" + goti(s.threads));
    require(s.checkpoint_every >= 0, "checkpoint_every", "must be ≥ 0 (0: only at the end)" + goti(s.checkpoint_every));
    require(s.checkpoint_every == 0 || !s.checkpoint_path.empty(), "checkpoint_path",
            "must be set when checkpoint_every > 0" + goti(s.checkpoint_every));
}

// ---------------------------------------------------------------- checkpoint bytes

constexpr char kMagic[8] = {'H', 'E', 'V', 'G', 'A', 'C', 'K', 'P'};
constexpr std::uint64_t kEndian = 0x0102030405060708ULL;
constexpr std::uint32_t kVersion = 3;  ///< 2: the fingerprint after the version; 3: the note, and a flag for a
                                        ///< checkpoint written before the first generation
constexpr std::size_t kHeader = sizeof(kMagic) + 2 * sizeof(std::uint64_t);

std::uint64_t fnv1a(const char* p, std::size_t n) {
    std::uint64_t h = 0xcbf29ce484222325ULL;
    for (std::size_t i = 0; i < n; ++i) {
        h ^= static_cast<unsigned char>(p[i]);
        h *= 0x100000001b3ULL;
    }
    return h;
}

using Writer = ByteWriter;
using Reader = ByteReader;

void put_fingerprint(Writer& w, const Fingerprint& f) {
    w.put(static_cast<std::uint64_t>(f.fields.size()));
    for (const auto& [name, value] : f.fields) {
        w.put(name);
        w.put(value);
    }
}

/// Reads the checkpoint's fingerprint and names the first field (in the checkpoint's order,
/// then this run's) that differs from `ours`.
void check_fingerprint(Reader& r, const Fingerprint& ours, const std::string& file) {
    const auto n = r.get<std::uint64_t>();
    Fingerprint theirs;
    for (std::uint64_t i = 0; i < n; ++i) {
        auto name = r.str("fingerprint");
        auto value = r.str("fingerprint");
        theirs.add(std::move(name), std::move(value));
    }
    const auto find = [](const Fingerprint& f, const std::string& name) -> const std::string* {
        for (const auto& [k, v] : f.fields)
            if (k == name) return &v;
        return nullptr;
    };
    const auto refuse = [&](const std::string& name, const std::string& written, const std::string& now) {
        throw InputError(file, "fingerprint." + name,
                         "checkpoint was written for " + written + ", this run has " + now +
                             "; resume the same problem or start afresh");
    };
    for (const auto& [name, value] : theirs.fields) {
        const std::string* mine = find(ours, name);
        if (!mine) refuse(name, value, "no such field");
        if (*mine != value) refuse(name, value, *mine);
    }
    for (const auto& [name, value] : ours.fields)
        if (!find(theirs, name)) refuse(name, "no such field", value);
}

/// The trajectory settings, in checkpoint order.
void put_settings(Writer& w, const GaSettings& s) {
    w.put(static_cast<std::int32_t>(s.population));
    w.put(static_cast<std::int32_t>(s.generations));
    w.put(static_cast<std::int32_t>(s.elite));
    w.put(static_cast<std::uint8_t>(s.selection));
    w.put(static_cast<std::int32_t>(s.tournament_size));
    w.put(static_cast<std::uint8_t>(s.crossover));
    w.put(s.crossover_rate);
    w.put(s.blend_alpha);
    w.put(s.mutation_rate);
    w.put(s.mutation_scale_start);
    w.put(s.mutation_scale_end);
    w.put(static_cast<std::uint8_t>(s.mutation_schedule));
    w.put(static_cast<std::int32_t>(s.stall_generations));
    w.put(s.stall_tolerance);
    w.put(s.seed);
}

/// Reads the trajectory settings and names the first that differs from `s`.
void check_settings(Reader& r, const GaSettings& s, const std::string& file) {
    const auto mismatch = [&](const char* field, const std::string& theirs, const std::string& ours) {
        throw InputError(file, field,
                         "the checkpoint was written with " + theirs + ", these settings have " + ours +
                             " (resume needs the same trajectory settings)");
    };
    const auto i32 = [&](const char* field, int ours) {
        const auto v = r.get<std::int32_t>();
        if (v != ours) mismatch(field, std::to_string(v), std::to_string(ours));
    };
    const auto f64 = [&](const char* field, double ours) {
        const auto v = r.get<double>();
        if (std::bit_cast<std::uint64_t>(v) != std::bit_cast<std::uint64_t>(ours)) mismatch(field, fmt(v), fmt(ours));
    };
    const auto u8 = [&](const char* field, auto ours, const auto& names) {
        const auto v = r.get<std::uint8_t>();
        if (v != static_cast<std::uint8_t>(ours)) {
            const auto nm = [&](std::size_t i) { return i < names.size() ? std::string(names[i]) : std::to_string(i); };
            mismatch(field, nm(v), nm(static_cast<std::size_t>(ours)));
        }
    };
    i32("population", s.population);
    i32("generations", s.generations);
    i32("elite", s.elite);
    u8("selection", s.selection, kSelection);
    i32("tournament_size", s.tournament_size);
    u8("crossover", s.crossover, kCrossover);
    f64("crossover_rate", s.crossover_rate);
    f64("blend_alpha", s.blend_alpha);
    f64("mutation_rate", s.mutation_rate);
    f64("mutation_scale_start", s.mutation_scale_start);
    f64("mutation_scale_end", s.mutation_scale_end);
    u8("mutation_schedule", s.mutation_schedule, kSchedule);
    i32("stall_generations", s.stall_generations);
    f64("stall_tolerance", s.stall_tolerance);
    const auto seed = r.get<std::uint64_t>();
    if (seed != s.seed) mismatch("seed", std::to_string(seed), std::to_string(s.seed));
}

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

}  // namespace

// ---------------------------------------------------------------- names

// ---------------------------------------------------------------- fingerprints

std::string fingerprint_value(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}
std::string fingerprint_value(bool v) { return v ? "true" : "false"; }

std::string digest(std::span<const char> bytes) {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(fnv1a(bytes.data(), bytes.size())));
    return buf;
}

std::string file_digest(const std::filesystem::path& file) {
    std::ifstream in(file, std::ios::binary);
    if (!in) throw InputError(file.string(), "(file)", "cannot be read for the checkpoint's fingerprint");
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    return digest(bytes);
}

std::string to_string(Selection v) { return name_of(v, kSelection); }
std::string to_string(Crossover v) { return name_of(v, kCrossover); }
std::string to_string(MutationSchedule v) { return name_of(v, kSchedule); }
std::string to_string(GaStatus v) { return name_of(v, kStatus); }
Selection selection_from_string(const std::string& s) { return parse<Selection>(s, kSelection, "selection"); }
Crossover crossover_from_string(const std::string& s) { return parse<Crossover>(s, kCrossover, "crossover"); }
MutationSchedule mutation_schedule_from_string(const std::string& s) {
    return parse<MutationSchedule>(s, kSchedule, "mutation_schedule");
}
GaStatus ga_status_from_string(const std::string& s) { return parse<GaStatus>(s, kStatus, "status"); }

// ---------------------------------------------------------------- construction

GeneticAlgorithm::GeneticAlgorithm(GaSettings settings, std::vector<double> lower, std::vector<double> upper)
    : settings_(std::move(settings)), lower_(std::move(lower)), upper_(std::move(upper)) {
    validate(settings_);
    if (lower_.empty()) throw InputError("GA bounds", "lower", "needs at least one gene (got 0)");
    if (lower_.size() != upper_.size())
        throw InputError("GA bounds", "upper",
                         "has " + std::to_string(upper_.size()) + " genes where lower has " + std::to_string(lower_.size()));
    if (lower_.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()))
        throw InputError("GA bounds", "lower", "has too many genes (got " + std::to_string(lower_.size()) + ")");
    for (std::size_t j = 0; j < lower_.size(); ++j) {
        const std::string g = "gene " + std::to_string(j);
        if (!std::isfinite(lower_[j])) throw InputError("GA bounds", "lower", g + " must be finite (got " + fmt(lower_[j]) + ")");
        if (!std::isfinite(upper_[j])) throw InputError("GA bounds", "upper", g + " must be finite (got " + fmt(upper_[j]) + ")");
        if (lower_[j] > upper_[j])
            throw InputError("GA bounds", "lower",
                             g + " has lower " + fmt(lower_[j]) + " > upper " + fmt(upper_[j]));
    }
}

double GeneticAlgorithm::mutation_scale(int generation) const {
    const auto& s = settings_;
    const double t = s.generations > 1 ? std::clamp(double(generation - 1) / double(s.generations - 1), 0.0, 1.0) : 0.0;
    if (s.mutation_schedule == MutationSchedule::linear)
        return s.mutation_scale_start + (s.mutation_scale_end - s.mutation_scale_start) * t;
    return s.mutation_scale_start * std::pow(s.mutation_scale_end / s.mutation_scale_start, t);
}

// ---------------------------------------------------------------- runs

GaResult GeneticAlgorithm::run(const BatchFitness& fitness, std::span<const double> seeds, const GaHooks& hooks) const {
    const auto d = static_cast<std::size_t>(dimension());
    const auto P = static_cast<std::size_t>(settings_.population);
    if (!fitness) throw InputError("GA run", "fitness", "no fitness callback given");
    if (seeds.size() % d != 0)
        throw InputError("GA run", "seeds",
                         "holds " + std::to_string(seeds.size()) + " values, not a multiple of the dimension " +
                             std::to_string(d));
    if (seeds.size() / d > P)
        throw InputError("GA run", "seeds",
                         "holds " + std::to_string(seeds.size() / d) + " individuals, more than the population " +
                             std::to_string(P));
    for (std::size_t k = 0; k < seeds.size(); ++k)
        if (std::isnan(seeds[k]))
            throw InputError("GA run", "seeds",
                             "individual " + std::to_string(k / d) + " gene " + std::to_string(k % d) + " is NaN");

    const auto t0 = Clock::now();
    State st;
    st.population.resize(P * d);
    st.fitness.assign(P, std::numeric_limits<double>::quiet_NaN());
    const std::size_t k_seeds = seeds.size() / d;
    for (std::size_t i = 0; i < k_seeds; ++i)
        for (std::size_t j = 0; j < d; ++j)
            st.population[i * d + j] = std::clamp(seeds[i * d + j], lower_[j], upper_[j]);
    for (std::size_t i = k_seeds; i < P; ++i) {
        Stream s(settings_.seed, 0, static_cast<int>(i), Purpose::init);
        for (std::size_t j = 0; j < d; ++j)
            st.population[i * d + j] = std::min(upper_[j], lower_[j] + s.uniform() * (upper_[j] - lower_[j]));
    }
    st.operator_s = since(t0);
    st.wall = st.operator_s;  // the clock of the run starts with the initialization
    return evolve(st, fitness, hooks);
}

GaResult GeneticAlgorithm::resume(const std::filesystem::path& checkpoint, const BatchFitness& fitness,
                                  const GaHooks& hooks) const {
    if (!fitness) throw InputError("GA resume", "fitness", "no fitness callback given");
    std::string note;
    State st = read_checkpoint(checkpoint, note);
    if (st.history.empty())
        throw InputError(checkpoint.string(), "checkpoint",
                         "was written before the GA's first generation (by a workflow's earlier phase); resume it "
                         "with the workflow that wrote it");
    return evolve(st, fitness, hooks);
}

GaCheckpoint GeneticAlgorithm::read(const std::filesystem::path& checkpoint) const {
    GaCheckpoint c;
    State st = read_checkpoint(checkpoint, c.note);
    c.started = !st.history.empty();
    c.state = result_of(std::move(st), GaStatus::generations);
    return c;
}

void GeneticAlgorithm::write(const GaResult* state, const std::string& note) const {
    if (settings_.checkpoint_path.empty())
        throw InputError("GA checkpoint", "checkpoint_path", "must be set to write a checkpoint");
    State st;
    if (state != nullptr) {
        st.generation = state->generations;
        st.evaluations = state->evaluations;
        st.population = state->population;
        st.fitness = state->fitness;
        st.best = state->best;
        st.best_fitness = state->best_fitness;
        st.history = state->history;
        st.wall = state->wall_seconds;
        st.fitness_s = state->fitness_seconds;
        st.operator_s = state->operator_seconds;
        st.checkpoint_s = state->checkpoint_seconds;
        const auto P = static_cast<std::size_t>(settings_.population);
        if (st.history.empty() || st.population.size() != P * lower_.size() || st.fitness.size() != P ||
            st.best.size() != lower_.size() || st.history.size() != static_cast<std::size_t>(st.generation) + 1)
            throw InputError("GA checkpoint", "state", "is not a whole run of this GA (population, fitness, best or history)");
    }
    write_checkpoint(st, note);
}

GaResult GeneticAlgorithm::result_of(State&& st, GaStatus status) {
    GaResult r;
    r.status = status;
    r.generations = st.generation;
    r.evaluations = st.evaluations;
    r.best = std::move(st.best);
    r.best_fitness = st.best_fitness;
    r.history = std::move(st.history);
    r.population = std::move(st.population);
    r.fitness = std::move(st.fitness);
    r.fitness_seconds = st.fitness_s;
    r.operator_seconds = st.operator_s;
    r.checkpoint_seconds = st.checkpoint_s;
    r.wall_seconds = st.wall;
    return r;
}

GaResult GeneticAlgorithm::evolve(State& st, const BatchFitness& fitness, const GaHooks& hooks) const {
    const auto& S = settings_;
    const int dim = dimension();
    const auto d = static_cast<std::size_t>(dim);
    const auto P = static_cast<std::size_t>(S.population);
    const auto E = static_cast<std::size_t>(S.elite);
    const std::size_t n_off = P - E;
    const auto t0 = Clock::now();
    const double wall0 = st.wall;
    const std::int64_t evaluations0 = st.evaluations;
    const auto wall = [&] { return wall0 + since(t0); };

    std::vector<double> range(d);
    for (std::size_t j = 0; j < d; ++j) range[j] = upper_[j] - lower_[j];

    // Evaluates rows [first, P) of `pop` into `fit`.
    const auto evaluate = [&](std::vector<double>& pop, std::vector<double>& fit, std::size_t first) {
        std::fill(fit.begin() + static_cast<std::ptrdiff_t>(first), fit.end(), std::numeric_limits<double>::quiet_NaN());
        const auto te = Clock::now();
        fitness(std::span<const double>(pop.data() + first * d, (P - first) * d),
                std::span<double>(fit.data() + first, P - first));
        st.fitness_s += since(te);
        for (std::size_t i = first; i < P; ++i)
            if (std::isnan(fit[i])) fit[i] = std::numeric_limits<double>::infinity();
        st.evaluations += static_cast<std::int64_t>(P - first);
    };
    // Appends the history record of the current generation and updates the best so far.
    const auto record = [&] {
        std::size_t ib = 0, iw = 0;
        double sum = 0;
        for (std::size_t i = 0; i < P; ++i) {
            const double f = st.fitness[i];
            if (f < st.fitness[ib]) ib = i;
            if (f > st.fitness[iw]) iw = i;
            sum += f;
        }
        if (st.best.empty() || st.fitness[ib] < st.best_fitness) {
            st.best.assign(st.population.begin() + static_cast<std::ptrdiff_t>(ib * d),
                           st.population.begin() + static_cast<std::ptrdiff_t>((ib + 1) * d));
            st.best_fitness = st.fitness[ib];
        }
        GaGeneration g;
        g.generation = st.generation;
        g.evaluations = st.evaluations;
        g.best = st.fitness[ib];
        g.best_so_far = st.best_fitness;
        g.mean = sum / static_cast<double>(P);
        g.worst = st.fitness[iw];
        g.seconds = wall();
        st.history.push_back(g);
    };
    int last_checkpoint = -1;
    const auto checkpoint = [&] {
        const auto tc = Clock::now();
        st.wall = wall();
        write_checkpoint(st, S.checkpoint_note);
        st.checkpoint_s += since(tc);
        last_checkpoint = st.generation;
    };
    const auto after_generation = [&] {
        const auto tr = Clock::now();
        record();
        st.operator_s += since(tr);
        if (hooks.progress) hooks.progress(st.history.back());
        if (S.checkpoint_every > 0 && st.generation > 0 && st.generation % S.checkpoint_every == 0) checkpoint();
    };

    if (st.history.empty()) {  // fresh run: evaluate the initial population
        evaluate(st.population, st.fitness, 0);
        after_generation();
    }

    std::vector<double> next(P * d), next_fit(P);
    std::vector<std::size_t> order(P);
    std::vector<int> rank(P);
    std::vector<std::size_t> sus;  // SUS parents, two per child
    const int threads = S.threads > 0 ? S.threads : omp_get_max_threads();
    const bool parallel = threads > 1 && P * d >= (std::size_t{1} << 15);

    GaStatus status = GaStatus::generations;
    for (;;) {
        // ---- termination, checked between generations
        const int g = st.generation;
        if (g >= S.generations) {
            status = GaStatus::generations;
            break;
        }
        if (S.stall_generations > 0 && g >= S.stall_generations) {
            const double old = st.history[static_cast<std::size_t>(g - S.stall_generations)].best_so_far;
            const double now = st.history[static_cast<std::size_t>(g)].best_so_far;
            const bool improved = std::isinf(old) ? std::isfinite(now) : (old - now) > S.stall_tolerance * std::abs(old);
            if (!improved) {
                status = GaStatus::stall;
                break;
            }
        }
        if (hooks.stop && hooks.stop->load()) {
            status = GaStatus::interrupted;
            break;
        }
        if (S.max_evaluations > 0 && st.evaluations - evaluations0 >= S.max_evaluations) {
            status = GaStatus::interrupted;  // a budget stop resumes as a Ctrl-C does
            break;
        }
        if (since(t0) >= S.max_seconds) {
            status = GaStatus::time;
            break;
        }

        // ---- breed generation g + 1: every random number is drawn here, before evaluation
        const auto tb = Clock::now();
        const int gn = g + 1;
        std::iota(order.begin(), order.end(), std::size_t{0});
        std::stable_sort(order.begin(), order.end(),
                         [&](std::size_t a, std::size_t b) { return st.fitness[a] < st.fitness[b]; });
        for (std::size_t r = 0; r < P; ++r) rank[order[r]] = static_cast<int>(r);
        for (std::size_t e = 0; e < E; ++e) {
            std::copy_n(st.population.begin() + static_cast<std::ptrdiff_t>(order[e] * d), d,
                        next.begin() + static_cast<std::ptrdiff_t>(e * d));
            next_fit[e] = st.fitness[order[e]];
        }
        if (S.selection == Selection::stochastic_universal) {
            // Rank expectations ∝ 1/√(rank + 1); 2·n_off equally spaced pointers, one offset.
            const std::size_t m = 2 * n_off;
            double total = 0;
            for (std::size_t r = 0; r < P; ++r) total += 1.0 / std::sqrt(double(r + 1));
            Stream s(S.seed, gn, 0, Purpose::sus);
            const double step = total / double(m);
            double ptr = s.uniform() * step, cum = 1.0;
            sus.resize(m);
            std::size_t r = 0;
            for (std::size_t k = 0; k < m; ++k) {
                while (cum <= ptr && r + 1 < P) cum += 1.0 / std::sqrt(double(++r + 1));
                sus[k] = order[r];
                ptr += step;
            }
            for (std::size_t k = m - 1; k > 0; --k)  // Fisher–Yates
                std::swap(sus[k], sus[static_cast<std::size_t>(s.below(static_cast<int>(k + 1)))]);
        }
        const double sigma = mutation_scale(gn);
        const double rate = S.mutation_rate;
        const double log_keep = rate > 0 && rate < 1 ? std::log1p(-rate) : 0.0;
        const int pop_n = S.population;

        const auto breed = [&](std::size_t c) {
            const int row = static_cast<int>(c);
            const double* pa;
            const double* pb;
            if (S.selection == Selection::tournament) {
                Stream s(S.seed, gn, row, Purpose::select);
                const auto pick = [&] {
                    int w = s.below(pop_n);
                    for (int k = 1; k < S.tournament_size; ++k) {
                        const int x = s.below(pop_n);
                        if (rank[static_cast<std::size_t>(x)] < rank[static_cast<std::size_t>(w)]) w = x;
                    }
                    return static_cast<std::size_t>(w);
                };
                const std::size_t a = pick();
                const std::size_t b = pick();
                pa = st.population.data() + a * d;
                pb = st.population.data() + b * d;
            } else {
                pa = st.population.data() + sus[2 * c] * d;
                pb = st.population.data() + sus[2 * c + 1] * d;
            }
            double* child = next.data() + (E + c) * d;
            Stream sx(S.seed, gn, row, Purpose::crossover);
            if (sx.uniform() < S.crossover_rate) {
                switch (S.crossover) {
                case Crossover::uniform:
                    // One draw per 64 genes; a branch-free select on the bit patterns.
                    for (std::size_t j0 = 0; j0 < d; j0 += 64) {
                        const std::uint64_t bits = sx.bits();
                        const std::size_t n = std::min<std::size_t>(64, d - j0);
                        for (std::size_t k = 0; k < n; ++k) {
                            const std::uint64_t m = std::uint64_t{0} - ((bits >> k) & 1U);
                            const auto a = std::bit_cast<std::uint64_t>(pa[j0 + k]);
                            const auto b = std::bit_cast<std::uint64_t>(pb[j0 + k]);
                            child[j0 + k] = std::bit_cast<double>((a & ~m) | (b & m));
                        }
                    }
                    break;
                case Crossover::blend:
                    for (std::size_t j = 0; j < d; ++j) {
                        const double lo = std::min(pa[j], pb[j]), hi = std::max(pa[j], pb[j]);
                        const double ext = S.blend_alpha * (hi - lo);
                        const double x = (lo - ext) + sx.uniform() * ((hi - lo) + 2 * ext);
                        child[j] = std::clamp(x, lower_[j], upper_[j]);
                    }
                    break;
                case Crossover::two_point: {
                    auto c1 = static_cast<std::size_t>(sx.below(dim + 1));
                    auto c2 = static_cast<std::size_t>(sx.below(dim + 1));
                    if (c1 > c2) std::swap(c1, c2);
                    std::copy(pa, pa + c1, child);
                    std::copy(pb + c1, pb + c2, child + c1);
                    std::copy(pa + c2, pa + d, child + c2);
                    break;
                }
                }
            } else {
                std::copy(pa, pa + d, child);
            }
            if (rate > 0 && sigma > 0) {
                Stream sm(S.seed, gn, row, Purpose::mutate);
                const auto mutate = [&](std::size_t j) {
                    child[j] = std::clamp(child[j] + sigma * range[j] * sm.normal(), lower_[j], upper_[j]);
                };
                if (rate >= 1) {
                    for (std::size_t j = 0; j < d; ++j) mutate(j);
                } else {
                    // Geometric gaps between mutated genes: one draw per mutation, not per gene.
                    double j = std::floor(std::log(sm.uniform_open0()) / log_keep);
                    while (j < double(d)) {
                        mutate(static_cast<std::size_t>(j));
                        j += 1.0 + std::floor(std::log(sm.uniform_open0()) / log_keep);
                    }
                }
            }
        };
        if (parallel) {
#pragma omp parallel for schedule(static) num_threads(threads)
            for (std::size_t c = 0; c < n_off; ++c) breed(c);
        } else {
            for (std::size_t c = 0; c < n_off; ++c) breed(c);
        }
        st.operator_s += since(tb);

        // ---- evaluate the new rows, then generation g + 1 is current
        evaluate(next, next_fit, E);
        std::swap(st.population, next);
        std::swap(st.fitness, next_fit);
        st.generation = gn;
        after_generation();
    }

    if (!S.checkpoint_path.empty() && last_checkpoint != st.generation) checkpoint();

    st.wall = wall();
    return result_of(std::move(st), status);
}

// ---------------------------------------------------------------- checkpoints

void GeneticAlgorithm::write_checkpoint(const State& st, const std::string& note) const {
    Writer w;
    w.put(kVersion);
    put_fingerprint(w, settings_.fingerprint);
    w.put(note);
    put_settings(w, settings_);
    w.put(static_cast<std::int32_t>(dimension()));
    w.put(lower_);
    w.put(upper_);
    const bool started = !st.history.empty();
    w.put(static_cast<std::uint8_t>(started));
    if (started) put_state(w, st);
    write_payload(w.bytes());
}

void GeneticAlgorithm::put_state(ByteWriter& w, const State& st) {
    w.put(static_cast<std::int32_t>(st.generation));
    w.put(st.evaluations);
    w.put(st.population);
    w.put(st.fitness);
    w.put(st.best);
    w.put(st.best_fitness);
    w.put(static_cast<std::uint64_t>(st.history.size()));
    for (const auto& h : st.history) {
        w.put(static_cast<std::int32_t>(h.generation));
        w.put(h.evaluations);
        w.put(h.best);
        w.put(h.best_so_far);
        w.put(h.mean);
        w.put(h.worst);
        w.put(h.seconds);
    }
    w.put(st.wall);
    w.put(st.fitness_s);
    w.put(st.operator_s);
    w.put(st.checkpoint_s);
}

void GeneticAlgorithm::write_payload(const std::string& payload) const {
    const std::uint64_t size = payload.size();
    const std::uint64_t sum = fnv1a(payload.data(), payload.size());

    const auto& path = settings_.checkpoint_path;
    auto tmp = path;
    tmp += ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) throw InputError(path.string(), "checkpoint", "cannot open " + tmp.string() + " for writing");
        out.write(kMagic, sizeof(kMagic));
        out.write(reinterpret_cast<const char*>(&kEndian), sizeof(kEndian));
        out.write(reinterpret_cast<const char*>(&size), sizeof(size));
        out.write(payload.data(), static_cast<std::streamsize>(payload.size()));
        out.write(reinterpret_cast<const char*>(&sum), sizeof(sum));
        out.close();
        if (!out) {
            std::error_code ec;
            std::filesystem::remove(tmp, ec);
            throw InputError(path.string(), "checkpoint", "writing " + tmp.string() + " failed");
        }
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) {
        std::error_code ec2;
        std::filesystem::remove(tmp, ec2);
        throw InputError(path.string(), "checkpoint", "cannot rename " + tmp.string() + " onto it: " + ec.message());
    }
}

GeneticAlgorithm::State GeneticAlgorithm::read_checkpoint(const std::filesystem::path& file, std::string& note) const {
    const std::string f = file.string();
    std::ifstream in(file, std::ios::binary);
    if (!in) throw InputError(f, "checkpoint", "cannot open the file");
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (bytes.size() < sizeof(kMagic) || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
        throw InputError(f, "checkpoint", "is not a hevcpp GA checkpoint (bad magic bytes)");
    if (bytes.size() < kHeader + sizeof(std::uint64_t))
        throw InputError(f, "checkpoint", "is truncated (" + std::to_string(bytes.size()) + " bytes)");
    std::uint64_t endian = 0, size = 0, sum = 0;
    std::memcpy(&endian, bytes.data() + sizeof(kMagic), sizeof(endian));
    std::memcpy(&size, bytes.data() + sizeof(kMagic) + sizeof(endian), sizeof(size));
    if (endian != kEndian) throw InputError(f, "checkpoint", "was written with another byte order");
    const std::uint64_t expected = kHeader + size + sizeof(sum);
    if (size > bytes.size() || bytes.size() < expected)
        throw InputError(f, "checkpoint",
                         "is truncated (" + std::to_string(bytes.size()) + " bytes, expected " +
                             std::to_string(expected) + ")");
    if (bytes.size() > expected)
        throw InputError(f, "checkpoint",
                         "has " + std::to_string(bytes.size() - expected) + " trailing bytes (corrupt checkpoint)");
    std::memcpy(&sum, bytes.data() + kHeader + size, sizeof(sum));
    if (fnv1a(bytes.data() + kHeader, size) != sum)
        throw InputError(f, "checkpoint", "is corrupt (checksum mismatch)");

    Reader r(f, bytes.data() + kHeader, size);
    const auto version = r.get<std::uint32_t>();
    if (version != kVersion)
        throw InputError(f, "version", "is " + std::to_string(version) + ", this build reads " + std::to_string(kVersion) +
                                           " (start afresh)");
    check_fingerprint(r, settings_.fingerprint, f);
    note = r.str("note");
    check_settings(r, settings_, f);
    const auto dim = r.get<std::int32_t>();
    if (dim != dimension())
        throw InputError(f, "dimension",
                         "the checkpoint has " + std::to_string(dim) + " genes, this problem " +
                             std::to_string(dimension()));
    const auto d = static_cast<std::size_t>(dim);
    const auto lo = r.vec(d, "lower");
    const auto hi = r.vec(d, "upper");
    for (std::size_t j = 0; j < d; ++j) {
        if (std::bit_cast<std::uint64_t>(lo[j]) != std::bit_cast<std::uint64_t>(lower_[j]))
            throw InputError(f, "lower", "gene " + std::to_string(j) + " is " + fmt(lo[j]) + " in the checkpoint, " +
                                             fmt(lower_[j]) + " here (bounds differ)");
        if (std::bit_cast<std::uint64_t>(hi[j]) != std::bit_cast<std::uint64_t>(upper_[j]))
            throw InputError(f, "upper", "gene " + std::to_string(j) + " is " + fmt(hi[j]) + " in the checkpoint, " +
                                             fmt(upper_[j]) + " here (bounds differ)");
    }
    const auto P = static_cast<std::size_t>(settings_.population);
    State st;
    const auto started = r.get<std::uint8_t>();
    if (started > 1) throw InputError(f, "started", "is neither 0 nor 1 (corrupt checkpoint)");
    if (started == 0) {  // written before the first generation: the caller's note alone
        if (!r.done()) throw InputError(f, "checkpoint", "has bytes after its last field (corrupt checkpoint)");
        return st;
    }
    st.generation = r.get<std::int32_t>();
    if (st.generation < 0 || st.generation > settings_.generations)
        throw InputError(f, "generation", "is " + std::to_string(st.generation) + ", outside 0.." +
                                              std::to_string(settings_.generations) + " (corrupt checkpoint)");
    st.evaluations = r.get<std::int64_t>();
    st.population = r.vec(P * d, "population");
    st.fitness = r.vec(P, "fitness");
    const auto nb = r.get<std::uint64_t>();
    if (nb != d) throw InputError(f, "best", "holds " + std::to_string(nb) + " genes (corrupt checkpoint)");
    st.best.resize(d);
    for (auto& x : st.best) x = r.get<double>();
    st.best_fitness = r.get<double>();
    const auto nh = r.get<std::uint64_t>();
    if (nh != static_cast<std::uint64_t>(st.generation) + 1)
        throw InputError(f, "history", "holds " + std::to_string(nh) + " generations, expected " +
                                           std::to_string(st.generation + 1) + " (corrupt checkpoint)");
    st.history.resize(nh);
    for (auto& h : st.history) {
        h.generation = r.get<std::int32_t>();
        h.evaluations = r.get<std::int64_t>();
        h.best = r.get<double>();
        h.best_so_far = r.get<double>();
        h.mean = r.get<double>();
        h.worst = r.get<double>();
        h.seconds = r.get<double>();
    }
    st.wall = r.get<double>();
    st.fitness_s = r.get<double>();
    st.operator_s = r.get<double>();
    st.checkpoint_s = r.get<double>();
    if (!r.done()) throw InputError(f, "checkpoint", "has bytes after its last field (corrupt checkpoint)");
    for (std::size_t k = 0; k < st.population.size(); ++k)
        if (!(st.population[k] >= lower_[k % d] && st.population[k] <= upper_[k % d]))
            throw InputError(f, "population", "row " + std::to_string(k / d) + " gene " + std::to_string(k % d) +
                                                  " lies outside the bounds (corrupt checkpoint)");
    return st;
}

}  // namespace hev::optim
