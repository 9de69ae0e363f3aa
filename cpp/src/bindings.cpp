// hevcpp._core — the Python face of the C++ core. Physics stays in C++; python/hevcpp adds
// presets, plots and conveniences. InputError arrives as hevcpp.InputError (a ValueError).
#include <omp.h>
#include <pthread.h>
#include <pybind11/numpy.h>
#include <algorithm>
#include <atomic>
#include <filesystem>
#include <chrono>
#include <cstdio>
#include <initializer_list>
#include <string>
#include <utility>
#include <span>
#include <type_traits>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include "hev/components/engine.hpp"
#include "hev/components/machine.hpp"
#include "hev/cycle.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/kernel.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"
#include "hev/powertrains/oop.hpp"
#include "hev/simulation.hpp"
#include "hev/forward/cvode.hpp"
#include "hev/forward/hybrid.hpp"
#include "hev/optim/benchmark.hpp"
#include "hev/optim/dp.hpp"
#include "hev/optim/ga.hpp"
#include "hev/optim/golden.hpp"
#include "hev/optim/nlopt.hpp"

#include "hev/strategies/calibration.hpp"
#include "hev/workflows.hpp"

#include "bindings_common.hpp"
#include "bindings_pickle.hpp"

namespace py = pybind11;
using namespace hev;
using bindings::real_matrix;
using bindings::real_vector;
using bindings::span_of;

void bind_strategies(py::module_& m);  // bindings_strategies.cpp

namespace {

template <class T>
py::array_t<T> view(const std::vector<T>& v, py::handle owner) {
    return py::array_t<T>({static_cast<py::ssize_t>(v.size())}, {static_cast<py::ssize_t>(sizeof(T))}, v.data(),
                          owner);
}

py::array_t<double> matrix(const Table2D& t) {
    py::array_t<double> out({t.x().size(), t.y().size()});
    auto m = out.mutable_unchecked<2>();
    for (int i = 0; i < t.x().size(); ++i)
        for (int j = 0; j < t.y().size(); ++j) m(i, j) = t.value(i, j);
    return out;
}

py::array_t<double> array(const std::vector<double>& v) { return py::array_t<double>(v.size(), v.data()); }

/// `Name(a=1.23, b=4.56)`: the main figures of a result, 6 significant digits (all of them: to_dict()).
std::string repr_of(const char* name, std::initializer_list<std::pair<const char*, double>> fields) {
    std::string s = std::string(name) + "(";
    char buffer[48];
    bool first = true;
    for (const auto& [key, value] : fields) {
        std::snprintf(buffer, sizeof buffer, "%.6g", value);
        s += (first ? "" : ", ") + std::string(key) + "=" + buffer;
        first = false;
    }
    return s + ")";
}

/// A thread count for the core: as given, but 1 in a forked child (see bindings::forked), where
/// an OpenMP team of more would wait forever on the parent's threads.
int threads_for(const py::handle& requested) {
    const int n = bindings::thread_arg(requested);
    constexpr int max_threads = 1024;  // the core's cap (hev::max_threads): a bad count is still refused there
    return bindings::forked.load() && n >= 0 && n <= max_threads ? 1 : n;
}
int threads_for(int requested) { return threads_for(py::int_(requested)); }

/// The methods every hybrid problem shares: numpy in, numpy out, the GIL released while C++ runs.
/// Pickling of a problem that is its (car, cycle, options); the series problem adds its cube's options.
template <class Problem>
auto problem_pickle(const char* type) {
    return py::pickle([](const Problem& p) { return py::make_tuple(p.car(), p.cycle(), p.options()); },
                      [type](const py::tuple& t) {
                          using bindings::pickling::element;
                          bindings::pickling::expect_size(t, 3, type);
                          return Problem(element<typename Problem::Car>(t, 0, type, "car"),
                                         element<Cycle>(t, 1, type, "cycle"), element<HybridOptions>(t, 2, type, "options"));
                      });
}

template <class Problem>
py::class_<Problem> bind_problem(py::module_& m, const char* name, const char* doc) {
    using Rule = typename Problem::Rule;
    return py::class_<Problem>(m, name, doc)
        .def("evaluate_rule", &Problem::evaluate_rule, py::arg("rule") = Rule{}, py::call_guard<py::gil_scoped_release>())
        .def("rule_genes", [](const Problem& p, const Rule& rule) {
            History h;
            p.simulate_rule(rule, h);
            return array(control_genes(p, h));
        }, py::arg("rule") = Rule{}, "The default strategy's controls as genes (a GA seed).")
        .def_property_readonly("steps", &Problem::steps)
        .def_property_readonly("dimension", &Problem::dimension)
        .def_property_readonly("soc_start", &Problem::soc_start)
        .def_property_readonly("soc_target", &Problem::soc_target)
        .def_property_readonly("car", &Problem::car)
        .def_property_readonly("cycle", &Problem::cycle)
        .def_property_readonly("options", &Problem::options)
        .def("bounds", [](const Problem& p) { return py::make_tuple(array(p.lower_bounds()), array(p.upper_bounds())); },
             "(lower, upper) per gene.")
        .def_property_readonly("gene_of_step", [](const Problem& p) { return p.genome().gene_of_step(); })
        .def(
            "evaluate",
            [](const Problem& p, const py::object& controls) {
                const auto u = real_vector(controls, "controls");
                const auto s = span_of(u);
                py::gil_scoped_release release;
                return p.evaluate(s);
            },
            py::arg("controls"))
        .def(
            "evaluate_batch",
            [](const Problem& p, const py::object& rows, const py::object& thread_count) {
                // A C-contiguous float64 population is read in place; any other real array is
                // converted (one copy) first.
                const auto population = real_matrix(rows, "population", p.dimension());
                const int threads = threads_for(thread_count);
                bindings::serial_if_forked();
                const auto n = static_cast<std::size_t>(population.shape(0));
                py::array_t<Evaluation> out(static_cast<py::ssize_t>(n));
                std::span<const double> in(population.data(), static_cast<std::size_t>(population.size()));
                std::span<Evaluation> res(out.mutable_data(), n);
                {
                    py::gil_scoped_release release;
                    p.evaluate_batch(in, res, threads);
                }
                return out;
            },
            py::arg("population"), py::arg("threads") = 0,
            "Structured array (objective, fuel_kg, nox_kg, final_soc, not_supplied_share, saturated_j) per row.\n"
            "`population`: (n, dimension) reals; float64 C-order is read in place, any other real dtype or\n"
            "memory layout is copied first.")
        .def(
            "simulate",
            [](const Problem& p, const py::object& controls) {
                const auto u = real_vector(controls, "controls");
                History h;
                Evaluation ev;
                Result r;
                const auto s = span_of(u);
                {
                    py::gil_scoped_release release;
                    r = p.simulate(s, h, &ev);
                }
                return py::make_tuple(r, std::move(h), ev);
            },
            py::arg("controls"), "(Result, History, Evaluation)")
        .def(
            "time_evaluations",
            [](const Problem& p, const py::object& controls, int repeats) {
                const auto u = real_vector(controls, "controls");
                std::vector<double> ns(static_cast<std::size_t>(std::max(repeats, 0)));
                const auto s = span_of(u);
                py::gil_scoped_release release;
                volatile double sink = 0;
                for (auto& t : ns) {
                    const auto a = std::chrono::steady_clock::now();
                    sink = sink + p.evaluate(s).objective;
                    t = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - a).count();
                }
                return ns;
            },
            py::arg("controls"), py::arg("repeats"), "Wall time of `repeats` single evaluations [ns each].");
}

/// The hybrids' forward mode and the comparison of any forward run with the kernel's.
void bind_hybrid_forward(py::module_& m) {
    py::class_<HybridForwardHistory>(m, "HybridForwardHistory",
                                     "Per-sample battery and machine history of a hybrid's forward run; numpy views.")
#define HEV_FIELD(f) \
    .def_property_readonly(#f, [](py::object self) { return view(self.cast<const HybridForwardHistory&>().f, self); })
        HEV_FIELD(soc) HEV_FIELD(v_ct_v) HEV_FIELD(battery_temperature_k) HEV_FIELD(battery_current_a)
        HEV_FIELD(battery_power_w) HEV_FIELD(machine_power_w) HEV_FIELD(machine_electric_power_w)
        HEV_FIELD(generator_electric_power_w)
#undef HEV_FIELD
        ;
    py::class_<HybridForwardDetail>(m, "HybridForwardDetail", "Battery and machine results of a hybrid's forward run.")
        .def_readonly("final_v_ct_v", &HybridForwardDetail::final_v_ct_v)
        .def_readonly("final_battery_temperature_k", &HybridForwardDetail::final_battery_temperature_k)
        .def_readonly("battery_chemical_j", &HybridForwardDetail::battery_chemical_j)
        .def_readonly("battery_loss_j", &HybridForwardDetail::battery_loss_j)
        .def_readonly("machine_electric_j", &HybridForwardDetail::machine_electric_j)
        .def_readonly("generator_electric_j", &HybridForwardDetail::generator_electric_j)
        .def_readonly("history", &HybridForwardDetail::history);
    py::class_<ForwardComparison>(m, "ForwardComparison", "A forward run beside the kernel's for the same controls.")
        .def_readonly("forward", &ForwardComparison::forward)
        .def_readonly("detail", &ForwardComparison::detail)
        .def_readonly("kernel", &ForwardComparison::kernel)
        .def_property_readonly("controls", [](const ForwardComparison& c) { return array(c.controls); });
    m.def("compare_forward", [](const ConventionalProblem& p) {
        py::gil_scoped_release release;
        return compare_forward(p);
    }, py::arg("problem"));
    const auto hybrid = [](const auto& p, const py::object& controls) {
        const auto u = real_vector(controls, "controls");
        const auto s = span_of(u);
        py::gil_scoped_release release;
        return compare_forward(p, s);
    };
    m.def("compare_forward", [hybrid](const ParallelProblem& p, const py::object& u) { return hybrid(p, u); },
          py::arg("problem"), py::arg("controls"));
    m.def("compare_forward", [hybrid](const BasProblem& p, const py::object& u) { return hybrid(p, u); },
          py::arg("problem"), py::arg("controls"));
    m.def("compare_forward", [hybrid](const SeriesProblem& p, const py::object& u) { return hybrid(p, u); },
          py::arg("problem"), py::arg("controls"),
          "The forward mode (virtual driver, CVODE) and the fast kernel over the problem's cycle: for a hybrid\n"
          "with `controls` (the problem's genes; InputError for a wrong length or a non-finite value).");
}

/// In the child of a fork() (pthread_atfork): one thread from now on, see bindings::forked.
extern "C" void after_fork_in_child() {
    bindings::forked = true;
    bindings::serial_if_forked();
}

/// The package ships its maps and cycles in hevcpp/data beside this module: point the core at
/// them whichever way the module was imported (a build tree without them keeps its default).
void use_packaged_data() {
    try {
        const auto init = py::module_::import("hevcpp").attr("__file__").cast<std::string>();
        const auto dir = std::filesystem::path(init).parent_path() / "data";
        std::error_code ec;
        if (std::filesystem::is_directory(dir / "maps" / "vehicles", ec)) data::set_root(dir);
    } catch (const py::error_already_set&) {
        // Not inside the hevcpp package (a bare module): the core's own search applies.
    } catch (const py::cast_error&) {
    }
}

/// Hooks for a workflow run from Python: Ctrl-C (seen between generations, or every 2000 NLopt
/// runs) sets `stop`, so that the search ends with the best so far; `progress(generation, best,
/// mean)` is called under the GIL.
WorkflowHooks python_hooks(std::atomic<bool>& stop, const py::object& progress) {
    WorkflowHooks hooks;
    hooks.stop = &stop;
    const auto check_signals = [&stop] {
        py::gil_scoped_acquire hold;
        if (PyErr_CheckSignals() != 0) {
            PyErr_Clear();
            stop = true;
        }
    };
    hooks.poll = check_signals;
    hooks.progress = [check_signals, &progress](const optim::GaGeneration& g) {
        check_signals();
        if (!progress.is_none()) {
            py::gil_scoped_acquire hold;
            progress(g.generation, g.best_so_far, g.mean);
        }
    };
    return hooks;
}

template <class Problem>
BenchmarkResult run_benchmark(const Problem& problem, const optim::GaSettings& ga, py::object seeds,
                              bool seed_with_rule, py::object resume, py::object progress, bool seed_with_dp,
                              bool refine) {
    BenchmarkSettings settings;
    settings.ga = ga;
    settings.ga.threads = threads_for(ga.threads);
    settings.seed_with_rule = seed_with_rule;
    settings.seed_with_dp = seed_with_dp;
    settings.refine = refine;
    if (!seeds.is_none()) {
        const auto a = bindings::real_array(seeds, "seeds");
        if (a.ndim() > 2 || (a.ndim() == 2 && a.shape(1) != problem.dimension()) ||
            a.size() % std::max(problem.dimension(), 1) != 0)
            throw InputError("seeds", "shape",
                             "must be (k, " + std::to_string(problem.dimension()) + ") or (" +
                                 std::to_string(problem.dimension()) + ",) (got " + bindings::shape_text(a) + ")");
        settings.seeds.assign(a.data(), a.data() + a.size());
    }
    if (!resume.is_none()) settings.resume = resume.cast<std::filesystem::path>();
    bindings::serial_if_forked();
    std::atomic<bool> stop{false};
    const auto hooks = python_hooks(stop, progress);
    py::gil_scoped_release release;  // no Python object is touched below, but in the hooks under the GIL
    return benchmark_optimize(problem, settings, hooks);
}

template <class Problem>
CalibrationResult run_calibration(const Problem& problem, StrategyKind kind, const std::string& method,
                                  int population, int generations, std::uint64_t seed, py::object threads,
                                  py::object max_seconds, const optim::NloptSettings& nlopt, py::object free,
                                  double soc_window, py::object progress) {
    CalibrationSettings s;
    if (method == "ga") s.method = CalibrationMethod::ga;
    else if (method == "nlopt") s.method = CalibrationMethod::nlopt;
    else throw InputError("calibrate", "method", "must be 'ga' or 'nlopt' (got '" + method + "')");
    s.population = population;
    s.generations = generations;
    s.seed = seed;
    s.threads = threads_for(threads);
    if (!max_seconds.is_none()) s.max_seconds = max_seconds.cast<double>();
    s.nlopt = nlopt;
    if (!free.is_none()) {
        std::vector<Calibration::Parameter> f;
        for (auto item : free) {
            auto t = item.cast<py::tuple>();
            f.push_back({t[0].cast<std::string>(), t[1].cast<double>(), t[2].cast<double>()});
        }
        s.free = std::move(f);
    }
    s.soc_window = soc_window;
    bindings::serial_if_forked();
    std::atomic<bool> stop{false};
    const auto hooks = python_hooks(stop, progress);
    py::gil_scoped_release release;
    return calibrate(problem, kind, s, hooks);
}

template <class Problem>
void def_calibrate(py::module_& m, const char* doc) {
    m.def("calibrate", &run_calibration<Problem>, py::arg("problem"), py::arg("kind"), py::arg("method") = "ga",
          py::arg("population") = 40, py::arg("generations") = 60, py::arg("seed") = 0, py::arg("threads") = 0,
          py::arg("max_seconds") = py::none(), py::arg("nlopt") = optim::NloptSettings{}, py::arg("free") = py::none(),
          py::arg("soc_window") = 0.005, py::arg("progress") = py::none(), doc);
}

void bind_workflows(py::module_& m) {
    using optim::GaGeneration;
    m.def("control_genes", [](const ParallelProblem& p, const History& h) { return array(control_genes(p, h)); },
          py::arg("problem"), py::arg("history"));
    m.def("control_genes", [](const BasProblem& p, const History& h) { return array(control_genes(p, h)); },
          py::arg("problem"), py::arg("history"));
    m.def("control_genes", [](const SeriesProblem& p, const History& h) { return array(control_genes(p, h)); },
          py::arg("problem"), py::arg("history"),
          "The controls of a run as the problem's genes (each the mean of its steps): a GA seed.");
    m.def("benchmark_settings", &benchmark_settings, py::arg("dimension"),
          "GA settings that suit a whole-cycle control vector (hev/workflows.hpp).");
    py::class_<BenchmarkResult>(m, "BenchmarkRun", "What the benchmark-optimize workflow returns.")
        .def_readonly("started", &BenchmarkResult::started)
        .def_readonly("ga", &BenchmarkResult::ga)
        .def_readonly("evaluation", &BenchmarkResult::evaluation)
        .def_readonly("result", &BenchmarkResult::result)
        .def_readonly("history", &BenchmarkResult::history)
        .def_readonly("ga_best_objective", &BenchmarkResult::ga_best_objective)
        .def_readonly("seeds", &BenchmarkResult::seeds)
        .def_readonly("final_refinement", &BenchmarkResult::final_refinement)
        .def_readonly("refine_evaluations", &BenchmarkResult::refine_evaluations)
        .def_readonly("seed_seconds", &BenchmarkResult::seed_seconds)
        .def_readonly("wall_seconds", &BenchmarkResult::wall_seconds)
        .def_readonly("stopped_in", &BenchmarkResult::stopped_in)
        .def_readonly("checkpoint_written", &BenchmarkResult::checkpoint_written);
    py::class_<BenchmarkSeed>(m, "BenchmarkSeed", "A first individual of the benchmark optimizer and its refinement.")
        .def_readonly("origin", &BenchmarkSeed::origin)
        .def_readonly("objective", &BenchmarkSeed::objective)
        .def_readonly("refined", &BenchmarkSeed::refined)
        .def_readonly("seconds", &BenchmarkSeed::seconds);
    py::class_<optim::RefineResult>(m, "RefineResult", "The balanced coordinate search's run (hev/optim/refine.hpp).")
        .def_readonly("start_objective", &optim::RefineResult::start_objective)
        .def_property_readonly("objective", [](const optim::RefineResult& r) { return r.value.objective; })
        .def_readonly("sweeps", &optim::RefineResult::sweeps)
        .def_readonly("accepted", &optim::RefineResult::accepted)
        .def_readonly("evaluations", &optim::RefineResult::evaluations)
        .def_readonly("wall_seconds", &optim::RefineResult::wall_seconds)
        .def_readonly("stopped", &optim::RefineResult::stopped);
    const auto bench = [](const auto& p, const optim::GaSettings& s, py::object seeds, bool seed_with_rule,
                          py::object resume, py::object progress, bool seed_with_dp, bool refine) {
        return run_benchmark(p, s, std::move(seeds), seed_with_rule, std::move(resume), std::move(progress),
                             seed_with_dp, refine);
    };
    m.def("benchmark_optimize", [bench](const ParallelProblem& p, const optim::GaSettings& s, py::object seeds,
                                        bool seed_with_rule, py::object resume, py::object progress,
                                        bool seed_with_dp, bool refine) {
        return bench(p, s, seeds, seed_with_rule, resume, progress, seed_with_dp, refine);
    }, py::arg("problem"), py::arg("settings"), py::arg("seeds") = py::none(), py::arg("seed_with_rule") = true,
       py::arg("resume") = py::none(), py::arg("progress") = py::none(), py::arg("seed_with_dp") = true,
       py::arg("refine") = true);
    m.def("benchmark_optimize", [bench](const BasProblem& p, const optim::GaSettings& s, py::object seeds,
                                        bool seed_with_rule, py::object resume, py::object progress,
                                        bool seed_with_dp, bool refine) {
        return bench(p, s, seeds, seed_with_rule, resume, progress, seed_with_dp, refine);
    }, py::arg("problem"), py::arg("settings"), py::arg("seeds") = py::none(), py::arg("seed_with_rule") = true,
       py::arg("resume") = py::none(), py::arg("progress") = py::none(), py::arg("seed_with_dp") = true,
       py::arg("refine") = true);
    m.def("benchmark_optimize", [bench](const SeriesProblem& p, const optim::GaSettings& s, py::object seeds,
                                        bool seed_with_rule, py::object resume, py::object progress,
                                        bool seed_with_dp, bool refine) {
        return bench(p, s, seeds, seed_with_rule, resume, progress, seed_with_dp, refine);
    }, py::arg("problem"), py::arg("settings"), py::arg("seeds") = py::none(), py::arg("seed_with_rule") = true,
       py::arg("resume") = py::none(), py::arg("progress") = py::none(), py::arg("seed_with_dp") = true,
       py::arg("refine") = true,
       "The benchmark-optimize workflow (hev/workflows.hpp): the GA over the problem's controls seeded with its "
       "rule and `seeds`, checkpoints, Ctrl-C; then the best controls simulated.");

    py::class_<CalibrationResult>(m, "CalibrationRun", "What the calibrate workflow returns.")
        .def_readonly("started", &CalibrationResult::started)
        .def_readonly("params", &CalibrationResult::params)
        .def_readonly("evaluation", &CalibrationResult::evaluation)
        .def_readonly("method", &CalibrationResult::method)
        .def_readonly("status", &CalibrationResult::status)
        .def_readonly("evaluations", &CalibrationResult::evaluations)
        .def_readonly("search_seconds", &CalibrationResult::search_seconds)
        .def_readonly("wall_seconds", &CalibrationResult::wall_seconds)
        .def_readonly("soc_converged", &CalibrationResult::soc_converged)
        .def_property_readonly("history", [](const CalibrationResult& r) -> py::object {
            if (r.history.empty()) return py::none();
            return py::array_t<GaGeneration>(static_cast<py::ssize_t>(r.history.size()), r.history.data());
        }, "GA: structured array per generation; otherwise None.");
    def_calibrate<ParallelProblem>(m, "");
    def_calibrate<BasProblem>(m, "");
    def_calibrate<SeriesProblem>(m, "The calibrate workflow (hev/workflows.hpp): ECMS by the SOC shot alone, the others "
                                    "by the GA or NLopt from the defaults, then steer_soc.");
}

}  // namespace

PYBIND11_MODULE(_core, m) {
    m.doc() = R"doc(Compiled core of hevcpp: components, cycles, powertrains and the fast kernel.)doc";
    m.attr("__version__") = HEV_VERSION;
    py::register_exception<InputError>(m, "InputError", PyExc_ValueError).doc() =
        "Bad input data; the message reads FILE: FIELD: RULE.";

    m.def("set_data_root", &data::set_root, py::arg("root"), "Folder holding the shipped maps/ and cycles/.");
    pthread_atfork(nullptr, nullptr, &after_fork_in_child);
    m.def("_forked", [] { return bindings::forked.load(); }, "True in a forked child (loops run on one thread).");
    m.def("_pickle_coverage", &bindings::pickling::coverage,
          "{type: (members of the C++ struct, members its pickled state carries)}: equal when none is missing.");
    use_packaged_data();
    m.def("data_root", &data::root);
    m.def("vehicle_presets", &data::vehicle_presets);
    m.def("cycle_presets", &data::cycle_presets);
    m.def("vehicle_path", &data::vehicle_path, py::arg("name_or_path"));
    m.def("cycle_path", &data::cycle_path, py::arg("name_or_path"));

    py::enum_<FuelType>(m, "FuelType").value("diesel", FuelType::diesel).value("gasoline", FuelType::gasoline);
    py::enum_<EngineMode>(m, "EngineMode")
        .value("off", EngineMode::off)
        .value("idle", EngineMode::idle)
        .value("drive", EngineMode::drive)
        .value("slip", EngineMode::slip);

    py::class_<Engine>(m, "Engine", "Internal combustion engine maps (SI units inside).")
        .def_static("load", &Engine::load, py::arg("path"))
        .def_readonly("name", &Engine::name)
        .def_readonly("fuel_type", &Engine::fuel_type)
        .def_readonly("lhv_j_per_kg", &Engine::lhv_j_per_kg)
        .def_readonly("displacement_m3", &Engine::displacement_m3)
        .def_readonly("idle_speed", &Engine::idle_speed)
        .def_readonly("inertia", &Engine::inertia)
        .def_property_readonly("speed_axis", [](const Engine& e) { return array(e.fuel.x().points()); })
        .def_property_readonly("torque_axis", [](const Engine& e) { return array(e.fuel.y().points()); })
        .def_property_readonly("fuel_map_kg_s", [](const Engine& e) { return matrix(e.fuel); })
        .def_property_readonly("nox_map_kg_s", [](const Engine& e) { return matrix(e.nox); })
        .def_property_readonly("full_load_torque", [](const Engine& e) { return array(e.full_load.values()); })
        .def_property_readonly("motoring_torque", [](const Engine& e) { return array(e.motoring.values()); })
        .def("fuel_rate", &Engine::fuel_rate, py::arg("speed"), py::arg("torque"), py::arg("temperature"))
        .def("nox_rate", &Engine::nox_rate, py::arg("speed"), py::arg("torque"), py::arg("temperature"))
        .def("max_torque", &Engine::max_torque, py::arg("speed"))
        .def("bsfc_g_per_kwh", &Engine::bsfc_g_per_kwh, py::arg("speed"), py::arg("torque"))
        .def("best_efficiency", &Engine::best_efficiency, py::arg("speed"))
        .def("has_combustion_noise", &Engine::has_combustion_noise)
        .def("combustion_noise_db", &Engine::combustion_noise_db, py::arg("speed"), py::arg("torque"),
             "Combustion noise [dB] at speed [rad/s] and brake torque [N*m] (bilinear, clamped); "
             "RuntimeError when the engine has no noise map.")
        .def("combustion_noise_reference_db", &Engine::combustion_noise_reference_db,
             "The zero of delta-CN [dB]: the noise at idle speed and zero torque.")
        .def_property_readonly("combustion_noise_map_db", [](const Engine& e) {
            if (!e.has_combustion_noise()) return py::object(py::none());
            return py::object(matrix(e.combustion_noise));
        });

    py::class_<Machine>(m, "Machine", "Electric machine: efficiency map over both quadrants and torque limits.")
        .def_static("load", &Machine::load, py::arg("path"))
        .def_readonly("name", &Machine::name)
        .def_readonly("inertia", &Machine::inertia)
        .def_property_readonly("speed_axis", [](const Machine& e) { return array(e.efficiency.x().points()); })
        .def_property_readonly("torque_axis", [](const Machine& e) { return array(e.efficiency.y().points()); })
        .def_property_readonly("efficiency_map", [](const Machine& e) { return matrix(e.efficiency); })
        .def("electric_power", &Machine::electric_power, py::arg("speed"), py::arg("torque"))
        .def("max_motor_torque", &Machine::max_motor_torque, py::arg("speed"))
        .def("max_generator_torque", &Machine::max_generator_torque, py::arg("speed"))
        .def_property_readonly("rated_power", &Machine::rated_power);

    py::class_<Cycle>(m, "Cycle", "A driving cycle sampled at a uniform step (speeds in m/s).")
        .def_static("load", &Cycle::load, py::arg("path"))
        .def_static(
            "from_speeds",
            [](std::string name, double dt, std::vector<double> speed, std::vector<double> grade) {
                return Cycle::from_speeds(std::move(name), dt, std::move(speed), std::move(grade));
            },
            py::arg("name"), py::arg("dt"), py::arg("speed_m_s"), py::arg("grade_rad") = std::vector<double>{})
        .def_readonly("name", &Cycle::name)
        .def_readonly("dt", &Cycle::dt)
        .def_property_readonly("speed_m_s", [](py::object self) { return view(self.cast<const Cycle&>().speed, self); })
        .def_property_readonly("grade_rad", [](py::object self) { return view(self.cast<const Cycle&>().grade, self); })
        .def_property_readonly("samples", &Cycle::samples)
        .def_property_readonly("steps", &Cycle::steps)
        .def_property_readonly("duration_s", &Cycle::duration)
        .def_property_readonly("distance_m", &Cycle::distance)
        .def(bindings::pickling::value_pickle<Cycle>("Cycle"));

    py::class_<ConventionalCar>(m, "ConventionalCar", "Conventional car: engine, gearbox, final drive, body.")
        .def_static("load", &io::load_conventional_car, py::arg("path"))
        .def_readonly("name", &ConventionalCar::name)
        .def_readonly("engine", &ConventionalCar::engine)
        .def_readonly("stop_start", &ConventionalCar::stop_start)
        .def_readonly("auxiliary_power_w", &ConventionalCar::auxiliary_power)
        .def_property_readonly("mass_kg", [](const ConventionalCar& c) { return c.body.mass_kg; })
        .def_property_readonly("equivalent_mass_kg", [](const ConventionalCar& c) { return c.body.equivalent_mass(); })
        .def_property_readonly("gear_ratios", [](const ConventionalCar& c) { return c.gearbox.ratios; })
        .def_readonly("final_drive_ratio", &ConventionalCar::final_drive_ratio)
        .def_property_readonly("wheel_radius_m", [](const ConventionalCar& c) { return c.wheel.dynamic_radius; })
        .def(bindings::pickling::value_pickle<ConventionalCar>("ConventionalCar"));

    py::class_<SimOptions>(m, "SimOptions")
        .def(py::init([](bool hot_start, double ambient_k) { return SimOptions{hot_start, ambient_k}; }),
             py::arg("hot_start") = false, py::arg("ambient_k") = 298.15)
        .def_readwrite("hot_start", &SimOptions::hot_start)
        .def_readwrite("ambient_k", &SimOptions::ambient_k)
        .def(bindings::pickling::value_pickle<SimOptions>("SimOptions"));

// The fields of the result structs, listed once for their attributes and their to_dict().
#define HEV_AUDIT_FIELDS(X)                                                                                      \
    X(fuel_chemical) X(battery_chemical) X(not_supplied) X(engine_losses) X(auxiliaries) X(speed_changes)        \
    X(clutch_slip) X(gearbox_losses) X(final_drive_losses) X(machine_losses) X(battery_losses) X(friction_brakes) \
    X(rolling) X(aero) X(potential) X(kinetic) X(rotational)
#define HEV_TOTALS_FIELDS(X)                                                                                   \
    X(fuel_kg) X(nox_kg) X(distance_m) X(duration_s) X(required_energy_j) X(not_supplied_j) X(final_soc)       \
    X(final_engine_temperature_k) X(final_gearbox_temperature_k) X(fuel_g) X(fuel_l) X(fuel_l_per_100km)      \
    X(nox_mg) X(nox_mg_per_km) X(co2_wtw_g_per_km) X(distance_km) X(energy_not_supplied_pct)
#define HEV_EVALUATION_FIELDS(X) X(objective) X(fuel_kg) X(nox_kg) X(final_soc) X(not_supplied_share) X(saturated_j)
#define HEV_DICT_ENTRY(f) d[#f] = v.f;
#define HEV_SET_ENTRY(f) v.f = state[#f].cast<double>();
// Pickled as the dict of their fields, so that results travel to and from worker processes.
#define HEV_PICKLE(Type, FIELDS)                                              \
    py::pickle([](const Type& v) { py::dict d; FIELDS(HEV_DICT_ENTRY) return d; }, \
               [](const py::dict& state) { Type v; FIELDS(HEV_SET_ENTRY) return v; })

    py::class_<EnergyAudit>(m, "EnergyAudit", "Energy balance of one run [J]; see docs/models.md.")
#define HEV_FIELD(f) .def_readonly(#f, &EnergyAudit::f)
        HEV_AUDIT_FIELDS(HEV_FIELD)
#undef HEV_FIELD
        .def_property_readonly("sources", &EnergyAudit::sources)
        .def_property_readonly("sinks", &EnergyAudit::sinks)
        .def_property_readonly("residual", &EnergyAudit::residual)
        .def_property_readonly("closure_rel", &EnergyAudit::closure_rel)
        .def(HEV_PICKLE(EnergyAudit, HEV_AUDIT_FIELDS))
        .def("to_dict", [](const EnergyAudit& v) {
            py::dict d;
            HEV_AUDIT_FIELDS(HEV_DICT_ENTRY)
            d["sources"] = v.sources();
            d["sinks"] = v.sinks();
            d["residual"] = v.residual();
            d["closure_rel"] = v.closure_rel();
            return d;
        }, "Every term [J], the sums and the closure, as a dict of floats.")
        .def("__repr__", [](const EnergyAudit& v) {
            return repr_of("EnergyAudit", {{"sources_mj", v.sources() * 1e-6}, {"sinks_mj", v.sinks() * 1e-6},
                                                     {"closure_rel", v.closure_rel()}});
        });

    py::class_<Totals>(m, "Totals", "Totals of one run, SI and per km.")
#define HEV_FIELD(f) .def_readonly(#f, &Totals::f)
        HEV_TOTALS_FIELDS(HEV_FIELD)
#undef HEV_FIELD
        .def(HEV_PICKLE(Totals, HEV_TOTALS_FIELDS))
        .def("to_dict", [](const Totals& v) {
            py::dict d;
            HEV_TOTALS_FIELDS(HEV_DICT_ENTRY)
            return d;
        }, "Every total as a dict of floats (final_soc NaN without a battery).")
        .def("__repr__", [](const Totals& v) {
            return repr_of("Totals", {{"fuel_g", v.fuel_g}, {"nox_mg", v.nox_mg}, {"final_soc", v.final_soc},
                                                {"distance_km", v.distance_km}, {"co2_wtw_g_per_km", v.co2_wtw_g_per_km},
                                                {"energy_not_supplied_pct", v.energy_not_supplied_pct}});
        });

    py::class_<History>(m, "History", "Per-step time history; every field is a numpy view owned by this object.")
#define HEV_FIELD(f) \
    .def_property_readonly(#f, [](py::object self) { return view(self.cast<const History&>().f, self); })
        HEV_FIELD(time_s) HEV_FIELD(speed_m_s) HEV_FIELD(wheel_power_w) HEV_FIELD(brake_power_w)
        HEV_FIELD(engine_speed_rad_s) HEV_FIELD(engine_torque_nm) HEV_FIELD(fuel_rate_kg_s) HEV_FIELD(nox_rate_kg_s)
        HEV_FIELD(engine_temperature_k) HEV_FIELD(gearbox_temperature_k) HEV_FIELD(gearbox_efficiency)
        HEV_FIELD(gear) HEV_FIELD(engine_mode) HEV_FIELD(machine_power_w) HEV_FIELD(machine_electric_power_w)
        HEV_FIELD(battery_power_w) HEV_FIELD(soc) HEV_FIELD(battery_temperature_k) HEV_FIELD(combustion_noise_delta_db)
#undef HEV_FIELD
        ;

    py::class_<Result>(m, "Result")
        .def_readonly("totals", &Result::totals)
        .def_readonly("audit", &Result::audit)
        .def(py::pickle([](const Result& r) { return py::make_tuple(r.totals, r.audit); },
                        [](const py::tuple& t) { return Result{t[0].cast<Totals>(), t[1].cast<EnergyAudit>()}; }));

    py::class_<ConventionalProblem>(m, "ConventionalProblem",
                                    "Per-cycle demand of a conventional car, built once, and its fast kernel.")
        .def(py::init<ConventionalCar, Cycle, SimOptions>(), py::arg("car"), py::arg("cycle"),
             py::arg("options") = SimOptions{})
        .def("evaluate", &ConventionalProblem::evaluate, py::call_guard<py::gil_scoped_release>(),
             "Totals and energy audit, no history (the fast path).")
        .def(
            "simulate",
            [](const ConventionalProblem& p) {
                History h;
                Result r;
                {
                    py::gil_scoped_release release;
                    r = p.simulate(h);
                }
                return py::make_tuple(r, std::move(h));
            },
            "Result and History.")
        .def(
            "time_evaluations",
            [](const ConventionalProblem& p, int repeats) {
                // Median-friendly timing of single evaluations, measured without Python in the loop.
                std::vector<double> ns(static_cast<std::size_t>(std::max(repeats, 0)));
                py::gil_scoped_release release;
                volatile double sink = 0;
                for (auto& t : ns) {
                    const auto a = std::chrono::steady_clock::now();
                    sink = sink + p.evaluate().totals.fuel_kg;
                    const auto b = std::chrono::steady_clock::now();
                    t = std::chrono::duration<double, std::nano>(b - a).count();
                }
                return ns;
            },
            py::arg("repeats"), "Wall time of `repeats` single evaluations [ns each].")
        .def_property_readonly("steps", &ConventionalProblem::steps)
        .def_property_readonly("car", &ConventionalProblem::car)
        .def_property_readonly("cycle", &ConventionalProblem::cycle)
        .def_property_readonly("gears", &ConventionalProblem::gears)
        .def(py::pickle(
            [](const ConventionalProblem& p) { return py::make_tuple(p.car(), p.cycle(), p.options()); },
            [](const py::tuple& t) {
                using bindings::pickling::element;
                constexpr const char* type = "ConventionalProblem";
                bindings::pickling::expect_size(t, 3, type);
                return ConventionalProblem(element<ConventionalCar>(t, 0, type, "car"), element<Cycle>(t, 1, type, "cycle"),
                                           element<SimOptions>(t, 2, type, "options"));
            }));

    py::enum_<Architecture>(m, "Architecture")
        .value("conventional", Architecture::conventional)
        .value("parallel", Architecture::parallel)
        .value("series", Architecture::series)
        .value("bas", Architecture::bas);
    m.def("architecture_of", [](const std::filesystem::path& path) { return architecture_of(path); },
          py::arg("vehicle_file"));
    m.def("load_vehicle", &io::load_vehicle, py::arg("path"),
          "The car a vehicle file describes (ConventionalCar, ParallelCar, SeriesCar or BasCar), parsed once.");

    py::class_<Run>(m, "Run", "A vehicle over a cycle with its default strategy.")
        .def_readonly("vehicle", &Run::vehicle)
        .def_readonly("architecture", &Run::architecture)
        .def_readonly("result", &Run::result)
        .def_readonly("history", &Run::history);
    // A loaded car (each architecture by reference: no conversion copies it) or a vehicle file.
    auto simulate_car = [&m](auto tag) {
        using Car = typename decltype(tag)::type;
        m.def("simulate_default",
              [](const Car& car, const Cycle& cycle, const SimOptions& options, bool with_history) {
                  bindings::serial_if_forked();  // a series car builds its OOP cube in an OpenMP loop
                  py::gil_scoped_release release;
                  return simulate_default(car, cycle, options, with_history);
              },
              py::arg("car"), py::arg("cycle"), py::arg("options"), py::arg("with_history") = true,
              "Simulates a loaded car with its default strategy (conventional rules or the hybrid rule-based one).");
    };
    simulate_car(std::type_identity<ConventionalCar>{});
    simulate_car(std::type_identity<ParallelCar>{});
    simulate_car(std::type_identity<SeriesCar>{});
    simulate_car(std::type_identity<BasCar>{});
    m.def("simulate_default",
          [](const std::filesystem::path& vehicle, const Cycle& cycle, const SimOptions& options, bool with_history) {
              bindings::serial_if_forked();
              py::gil_scoped_release release;
              return simulate_default(vehicle, cycle, options, with_history);
          },
          py::arg("vehicle_file"), py::arg("cycle"), py::arg("options"), py::arg("with_history") = true,
          "Simulates a vehicle file (loaded once) with its default strategy.");

    py::class_<Objective>(m, "Objective", "J = w_1·M_fuel + w_2·M_NOx + w_3·ΔSOC + w_4·ΔE_req (Eq. 3.16), masses in g.")
        .def(py::init<>())
        .def_readwrite("fuel_weight", &Objective::fuel_weight)
        .def_readwrite("nox_weight", &Objective::nox_weight)
        .def_readwrite("soc_weight", &Objective::soc_weight)
        .def_readwrite("not_supplied_weight", &Objective::not_supplied_weight)
        .def_readwrite("noise_weight", &Objective::noise_weight,
                       "w_5 per second at the reference noise: prices the BAS's noise dose sum(10^(0.1*dCN))*dt")
        .def_readwrite("soc_target", &Objective::soc_target)
        .def_readwrite("soc_tolerance", &Objective::soc_tolerance)
        .def(bindings::pickling::value_pickle<Objective>("Objective"));

    py::class_<HybridOptions>(m, "HybridOptions")
        .def(py::init<>())
        .def_readwrite("sim", &HybridOptions::sim)
        .def_readwrite("objective", &HybridOptions::objective)
        .def_readwrite("soc_start", &HybridOptions::soc_start)
        .def_readwrite("hold_steps", &HybridOptions::hold_steps)
        .def_readwrite("quasi_static", &HybridOptions::quasi_static)
        .def(bindings::pickling::value_pickle<HybridOptions>("HybridOptions"));

    PYBIND11_NUMPY_DTYPE(Evaluation, objective, fuel_kg, nox_kg, final_soc, not_supplied_share, saturated_j);
    py::class_<Evaluation>(m, "Evaluation", "J and its parts for one control vector.")
        .def_readonly("objective", &Evaluation::objective)
        .def_readonly("fuel_kg", &Evaluation::fuel_kg)
        .def_readonly("nox_kg", &Evaluation::nox_kg)
        .def_readonly("final_soc", &Evaluation::final_soc)
        .def_readonly("not_supplied_share", &Evaluation::not_supplied_share)
        .def_readonly("saturated_j", &Evaluation::saturated_j)
        .def(HEV_PICKLE(Evaluation, HEV_EVALUATION_FIELDS))
        .def("to_dict", [](const Evaluation& v) {
            py::dict d;
            HEV_EVALUATION_FIELDS(HEV_DICT_ENTRY)
            return d;
        }, "J and its parts as a dict of floats.")
        .def("__repr__", [](const Evaluation& v) {
            return repr_of("Evaluation", {{"objective", v.objective}, {"fuel_g", v.fuel_kg * 1e3},
                                                    {"nox_mg", v.nox_kg * 1e6}, {"final_soc", v.final_soc},
                                                    {"not_supplied_share", v.not_supplied_share}});
        });
#undef HEV_PICKLE
#undef HEV_SET_ENTRY
#undef HEV_DICT_ENTRY
#undef HEV_EVALUATION_FIELDS
#undef HEV_TOTALS_FIELDS
#undef HEV_AUDIT_FIELDS

    py::class_<ParallelRule>(m, "ParallelRule")
        .def(py::init<>())
        .def_readwrite("electric_below_w", &ParallelRule::electric_below_w)
        .def_readwrite("soc_gain_w", &ParallelRule::soc_gain_w)
        .def_readwrite("max_shift_w", &ParallelRule::max_shift_w)
        .def_readwrite("regen_credit", &ParallelRule::regen_credit)
        .def_readwrite("floor_margin", &ParallelRule::floor_margin);

    py::class_<ParallelCar>(m, "ParallelCar", "P2 parallel hybrid: engine, clutch, 30 kW machine, gearbox, battery.")
        .def_static("load", &io::load_parallel_car, py::arg("path"))
        .def_property_readonly("name", [](const ParallelCar& c) { return c.drivetrain.name; })
        .def_property_readonly("engine", [](const ParallelCar& c) { return c.drivetrain.engine; })
        .def_readonly("soc_start", &ParallelCar::soc_start)
        .def_readonly("plug_in", &ParallelCar::plug_in)
        .def_property_readonly("battery_energy_j", [](const ParallelCar& c) { return c.battery.nominal_energy_j(); })
        .def(bindings::pickling::value_pickle<ParallelCar>("ParallelCar"));

    bind_problem<ParallelProblem>(m, "ParallelProblem",
                                  "Per-cycle demand of a parallel hybrid and its kernel: control vectors of P_EM [W].")
        .def(py::init<ParallelCar, Cycle, HybridOptions>(), py::arg("car"), py::arg("cycle"),
             py::arg("options") = HybridOptions{})
        .def(problem_pickle<ParallelProblem>("ParallelProblem"));

    py::class_<BasRule>(m, "BasRule", "The BAS's default rule (docs/models.md); soc_offset NaN: found per cycle.")
        .def(py::init<>())
        .def_readwrite("soc_gain_w", &BasRule::soc_gain_w)
        .def_readwrite("max_shift_w", &BasRule::max_shift_w)
        .def_readwrite("regen_credit", &BasRule::regen_credit)
        .def_readwrite("soc_offset", &BasRule::soc_offset);

    py::class_<BasCar>(m, "BasCar", "BAS mild hybrid: engine with a belt starter-generator, clutch, gearbox, battery.")
        .def_static("load", &io::load_bas_car, py::arg("path"))
        .def_property_readonly("name", [](const BasCar& c) { return c.drivetrain.name; })
        .def_property_readonly("engine", [](const BasCar& c) { return c.drivetrain.engine; })
        .def_readonly("belt_ratio", &BasCar::belt_ratio)
        .def_readonly("belt_efficiency", &BasCar::belt_efficiency)
        .def_readonly("soc_start", &BasCar::soc_start)
        .def_readonly("plug_in", &BasCar::plug_in)
        .def_property_readonly("battery_energy_j", [](const BasCar& c) { return c.battery.nominal_energy_j(); })
        .def_property_readonly("machine_rated_power_w", [](const BasCar& c) { return c.machine.rated_power(); })
        .def("release_braking_torque", [](const BasCar& c, int gear, double engine_speed) {
            if (gear < 1 || gear > static_cast<int>(c.release_braking_torque.size()))
                throw InputError("release_braking_torque", "gear", "must be a gear of the gearbox, from 1");
            return c.release_braking_torque[static_cast<std::size_t>(gear - 1)](engine_speed);
        }, py::arg("gear"), py::arg("engine_speed"), "The driveability limit [N*m at the crank] on accelerator release.")
        .def("brake_share", [](const BasCar& c, double pedal, double speed) { return c.brake_share(pedal, speed); },
             py::arg("pedal"), py::arg("speed"), "The machine's share of the braking power at a pedal position and speed [m/s].")
        .def(bindings::pickling::value_pickle<BasCar>("BasCar"));

    bind_problem<BasProblem>(m, "BasProblem",
                             "Per-cycle demand of a BAS mild hybrid and its kernel: control vectors of the belt "
                             "machine's P_EM [W].")
        .def(py::init<BasCar, Cycle, HybridOptions>(), py::arg("car"), py::arg("cycle"),
             py::arg("options") = HybridOptions{})
        .def(problem_pickle<BasProblem>("BasProblem"));

    py::enum_<OopTarget>(m, "OopTarget").value("fuel", OopTarget::fuel).value("nox", OopTarget::nox);
    py::enum_<OopVariant>(m, "OopVariant", "The five OOP map variants of thesis Tab. 4.2.")
        .value("engine_hot_stationary", OopVariant::engine_hot_stationary)
        .value("engine_stationary", OopVariant::engine_stationary)
        .value("system_hot_stationary", OopVariant::system_hot_stationary)
        .value("system_stationary", OopVariant::system_stationary)
        .value("system_transient", OopVariant::system_transient);
    py::class_<OopOptions>(m, "OopOptions")
        .def(py::init<>())
        .def_readwrite("target", &OopOptions::target)
        .def_readwrite("system", &OopOptions::system)
        .def_readwrite("warmup", &OopOptions::warmup)
        .def_readwrite("transient", &OopOptions::transient)
        .def(bindings::pickling::value_pickle<OopOptions>("OopOptions"));
    m.def("oop_variant", &oop_variant, py::arg("variant"), py::arg("base") = OopOptions{});
    py::class_<OopCube, std::shared_ptr<OopCube>>(m, "OopCube",
                                                   "Series engine-generator optimal operating points over (ω, dω/dt, θ).")
        .def_static("generate", [](const Engine& e, const Machine& g, const OopOptions& o) {
            bindings::serial_if_forked();
            py::gil_scoped_release release;
            return std::make_shared<OopCube>(OopCube::generate(e, g, o));
        }, py::arg("engine"), py::arg("generator"), py::arg("options") = OopOptions{})
        .def_static("cached", [](const Engine& e, const Machine& g, const OopOptions& o) {
            bindings::serial_if_forked();
            py::gil_scoped_release release;
            // Read-only from Python: no method changes a cube, so the shared one is safe to hand out.
            return std::const_pointer_cast<OopCube>(OopCube::cached(e, g, o));
        }, py::arg("engine"), py::arg("generator"), py::arg("options") = OopOptions{},
           "generate(), shared: equal engine, generator and options (by content) give the same cube.")
        .def("engine_power", &OopCube::engine_power, py::arg("speed"), py::arg("acceleration"), py::arg("temperature"))
        .def("electric_power", &OopCube::electric_power, py::arg("speed"), py::arg("acceleration"), py::arg("temperature"))
        .def("torque", &OopCube::torque, py::arg("speed"), py::arg("acceleration"), py::arg("temperature"))
        .def_property_readonly("line", [](const OopCube& c) {
            const auto& l = c.line();
            auto column = [&l](double OopPoint::*field) {
                std::vector<double> v;
                v.reserve(l.size());
                for (const auto& pt : l) v.push_back(pt.*field);
                return array(v);
            };
            py::dict d;
            d["speed_rad_s"] = column(&OopPoint::speed);
            d["torque_nm"] = column(&OopPoint::torque);
            d["engine_power_w"] = column(&OopPoint::engine_power);
            d["electric_power_w"] = column(&OopPoint::electric_power);
            d["fuel_rate_kg_s"] = column(&OopPoint::fuel_rate);
            d["nox_rate_kg_s"] = column(&OopPoint::nox_rate);
            d["engine_efficiency"] = column(&OopPoint::engine_efficiency);
            d["generator_efficiency"] = column(&OopPoint::generator_efficiency);
            d["system_efficiency"] = column(&OopPoint::system_efficiency);
            return d;
        }, "The optimal operating line at dω/dt = 0 and θ_warm (thesis Fig. 3.11) as numpy arrays; the "
           "efficiencies are of the cube's target (fuel: Q_HV·ṁ_fuel, NOx: Q_NOx·ṁ_NOx, Eq. 4.7).")
        .def_property_readonly("best_point", [](const OopCube& c) {
            const auto& b = c.best_point();
            py::dict d;
            d["speed_rad_s"] = b.speed;
            d["engine_power_w"] = b.engine_power;
            d["electric_power_w"] = b.electric_power;
            d["system_efficiency"] = b.system_efficiency;
            return d;
        });

    py::class_<SeriesRule>(m, "SeriesRule")
        .def(py::init<>())
        .def_readwrite("soc_band", &SeriesRule::soc_band)
        .def_readwrite("soc_gain_w", &SeriesRule::soc_gain_w)
        .def_readwrite("min_power_w", &SeriesRule::min_power_w)
        .def_readwrite("start_above_w", &SeriesRule::start_above_w)
        .def_readwrite("regen_credit", &SeriesRule::regen_credit)
        .def_readwrite("sustain_soc", &SeriesRule::sustain_soc);
    py::class_<SeriesCar>(m, "SeriesCar", "Series hybrid: EM1 traction, engine-generator EM2, battery.")
        .def_static("load", &io::load_series_car, py::arg("path"))
        .def_readonly("name", &SeriesCar::name)
        .def_readonly("engine", &SeriesCar::engine)
        .def_readonly("generator", &SeriesCar::generator)
        .def_readonly("soc_start", &SeriesCar::soc_start)
        .def_readonly("plug_in", &SeriesCar::plug_in)
        .def("oop_options", [](const SeriesCar& c, OopTarget t) { return oop_options(c, t); }, py::arg("target"))
        .def(bindings::pickling::value_pickle<SeriesCar>("SeriesCar"));
    bind_problem<SeriesProblem>(m, "SeriesProblem",
                                "Per-cycle demand of a series hybrid and its kernel: control vectors of ω_ICE [rad/s].")
        .def(py::init([](SeriesCar car, Cycle cycle, HybridOptions o, std::shared_ptr<OopCube> oop) {
                 bindings::serial_if_forked();  // building the OOP cube runs an OpenMP loop
                 return SeriesProblem(std::move(car), std::move(cycle), o, std::move(oop));
             }),
             py::arg("car"), py::arg("cycle"), py::arg("options") = HybridOptions{}, py::arg("oop") = nullptr)
        .def(py::pickle(
            // The OOP cube travels as the options it was generated with (defaults resolved) and
            // is generated again where it lands: the same engine, generator and options give
            // the same cube.
            [](const SeriesProblem& p) { return py::make_tuple(p.car(), p.cycle(), p.options(), p.oop().options()); },
            [](const py::tuple& t) {
                using bindings::pickling::element;
                constexpr const char* type = "SeriesProblem";
                bindings::pickling::expect_size(t, 4, type);
                auto car = element<SeriesCar>(t, 0, type, "car");
                const auto oop = element<OopOptions>(t, 3, type, "oop_options");
                bindings::serial_if_forked();  // generating the cube runs an OpenMP loop
                auto cube = OopCube::cached(car.engine, car.generator, oop);
                return SeriesProblem(std::move(car), element<Cycle>(t, 1, type, "cycle"),
                                     element<HybridOptions>(t, 2, type, "options"), std::move(cube));
            }));

    py::class_<ForwardHistory>(m, "ForwardHistory", "Per-sample history of the forward mode; numpy views.")
#define HEV_FIELD(f) \
    .def_property_readonly(#f, [](py::object self) { return view(self.cast<const ForwardHistory&>().f, self); })
        HEV_FIELD(time_s) HEV_FIELD(target_speed_m_s) HEV_FIELD(speed_m_s) HEV_FIELD(accelerator) HEV_FIELD(brake)
        HEV_FIELD(engine_speed_rad_s) HEV_FIELD(engine_torque_nm) HEV_FIELD(fuel_rate_kg_s) HEV_FIELD(nox_rate_kg_s)
        HEV_FIELD(engine_temperature_k) HEV_FIELD(gearbox_temperature_k) HEV_FIELD(fuel_kg) HEV_FIELD(gear)
        HEV_FIELD(engine_mode)
#undef HEV_FIELD
        ;
    py::class_<ForwardResult>(m, "ForwardResult", "Reference forward run: PI driver (Eq. 3.11) and CVODE.")
        .def_readonly("totals", &ForwardResult::totals)
        .def_readonly("fuel_chemical_j", &ForwardResult::fuel_chemical_j)
        .def_readonly("engine_work_j", &ForwardResult::engine_work_j)
        .def_readonly("brake_energy_j", &ForwardResult::brake_energy_j)
        .def_readonly("max_speed_error_m_s", &ForwardResult::max_speed_error_m_s)
        .def_readonly("rms_speed_error_m_s", &ForwardResult::rms_speed_error_m_s)
        .def_readonly("gearbox_loss_j", &ForwardResult::gearbox_loss_j)
        .def_readonly("internal_steps", &ForwardResult::internal_steps)
        .def_readonly("rhs_evaluations", &ForwardResult::rhs_evaluations)
        .def_readonly("history", &ForwardResult::history);
    m.def(
        "simulate_forward", [](const ConventionalProblem& p) { return simulate_forward(p); }, py::arg("problem"),
        py::call_guard<py::gil_scoped_release>(),
        "Drives the conventional car of `problem` along its cycle with the virtual driver, integrated by CVODE.");
    bind_hybrid_forward(m);

    using namespace optim;
    py::enum_<Selection>(m, "Selection").value("tournament", Selection::tournament)
        .value("stochastic_universal", Selection::stochastic_universal);
    py::enum_<Crossover>(m, "Crossover").value("uniform", Crossover::uniform).value("blend", Crossover::blend)
        .value("two_point", Crossover::two_point);
    py::enum_<MutationSchedule>(m, "MutationSchedule").value("linear", MutationSchedule::linear)
        .value("geometric", MutationSchedule::geometric);
    py::enum_<GaStatus>(m, "GaStatus").value("generations", GaStatus::generations).value("stall", GaStatus::stall)
        .value("time", GaStatus::time).value("interrupted", GaStatus::interrupted);
    py::class_<GaSettings>(m, "GaSettings", "Settings of the genetic algorithm; see hev/optim/ga.hpp.")
        .def(py::init<>())
#define HEV_FIELD(f) .def_readwrite(#f, &GaSettings::f)
        HEV_FIELD(population) HEV_FIELD(generations) HEV_FIELD(elite) HEV_FIELD(tournament_size)
        HEV_FIELD(crossover_rate) HEV_FIELD(blend_alpha) HEV_FIELD(mutation_rate) HEV_FIELD(mutation_scale_start)
        HEV_FIELD(mutation_scale_end) HEV_FIELD(stall_generations) HEV_FIELD(stall_tolerance) HEV_FIELD(seed)
        HEV_FIELD(max_seconds) HEV_FIELD(max_evaluations) HEV_FIELD(checkpoint_every) HEV_FIELD(checkpoint_path)
        HEV_FIELD(selection) HEV_FIELD(crossover) HEV_FIELD(mutation_schedule)
#undef HEV_FIELD
        .def_property("threads", [](const GaSettings& s) { return s.threads; },
                      [](GaSettings& s, const py::object& n) { s.threads = bindings::thread_arg(n); })
        .def_property("fingerprint", [](const GaSettings& s) { return s.fingerprint.fields; },
                      [](GaSettings& s, std::vector<std::pair<std::string, std::string>> f) { s.fingerprint.fields = std::move(f); },
                      "(name, value) pairs a checkpoint must match to resume, before the problem's own "
                      "(vehicle, cycle, options, objective; added by run_ga).");
    PYBIND11_NUMPY_DTYPE(GaGeneration, generation, evaluations, best, best_so_far, mean, worst, seconds);
    py::class_<GaResult>(m, "GaResult")
        .def_property_readonly("best", [](const GaResult& r) { return array(r.best); })
        .def_readonly("best_fitness", &GaResult::best_fitness)
        .def_readonly("generations", &GaResult::generations)
        .def_readonly("evaluations", &GaResult::evaluations)
        .def_property_readonly("history", [](const GaResult& r) {
            return py::array_t<GaGeneration>(static_cast<py::ssize_t>(r.history.size()), r.history.data());
        }, "Structured array per generation: generation, evaluations, best, best_so_far, mean, worst, seconds.")
        .def_readonly("wall_seconds", &GaResult::wall_seconds)
        .def_readonly("fitness_seconds", &GaResult::fitness_seconds)
        .def_readonly("operator_seconds", &GaResult::operator_seconds)
        .def_property_readonly("operator_share", &GaResult::operator_share)
        .def_readonly("status", &GaResult::status);
    auto run_ga = [](auto& problem, const GaSettings& given, py::object seeds, py::object resume,
                     py::object progress) {
        GaSettings settings = given;
        // A checkpoint remembers the problem: the caller's own fields, then the problem's.
        if constexpr (requires { problem.car(); })
            for (auto& field : fingerprint_of(problem).fields) settings.fingerprint.fields.push_back(std::move(field));
        settings.threads = threads_for(settings.threads);
        bindings::serial_if_forked();
        const GeneticAlgorithm ga(settings, problem.lower_bounds(), problem.upper_bounds());
        std::vector<double> seed_rows;
        if (!seeds.is_none()) {
            const auto a = bindings::real_array(seeds, "seeds");
            if (a.ndim() > 2 || (a.ndim() == 2 && a.shape(1) != problem.dimension()))
                throw InputError("seeds", "shape",
                                 "must be (k, " + std::to_string(problem.dimension()) + ") or (" +
                                     std::to_string(problem.dimension()) + ",) (got " + bindings::shape_text(a) + ")");
            seed_rows.assign(a.data(), a.data() + a.size());
        }
        std::atomic<bool> stop{false};
        GaHooks hooks;
        hooks.stop = &stop;
        hooks.progress = [&](const GaGeneration& g) {
            py::gil_scoped_acquire hold;
            // Ctrl-C ends the run at the next generation with the best so far (and a checkpoint).
            if (PyErr_CheckSignals() != 0) {
                PyErr_Clear();
                stop = true;
            }
            if (!progress.is_none()) progress(g.generation, g.best_so_far, g.mean);
        };
        const auto fitness = objective_of(problem, settings.threads);
        const bool resuming = !resume.is_none();
        const auto checkpoint = resuming ? resume.cast<std::filesystem::path>() : std::filesystem::path{};
        py::gil_scoped_release release;  // no Python object is touched below, but in `progress` under the GIL
        if (resuming) return ga.resume(checkpoint, fitness, hooks);
        return ga.run(fitness, seed_rows, hooks);
    };
    m.def("run_ga", [run_ga](const ParallelProblem& p, const GaSettings& s, py::object seeds, py::object resume,
                             py::object progress) { return run_ga(p, s, seeds, resume, progress); },
          py::arg("problem"), py::arg("settings"), py::arg("seeds") = py::none(), py::arg("resume") = py::none(),
          py::arg("progress") = py::none());
    m.def("run_ga", [run_ga](const BasProblem& p, const GaSettings& s, py::object seeds, py::object resume,
                             py::object progress) { return run_ga(p, s, seeds, resume, progress); },
          py::arg("problem"), py::arg("settings"), py::arg("seeds") = py::none(), py::arg("resume") = py::none(),
          py::arg("progress") = py::none());
    m.def("run_ga", [run_ga](const SeriesProblem& p, const GaSettings& s, py::object seeds, py::object resume,
                             py::object progress) { return run_ga(p, s, seeds, resume, progress); },
          py::arg("problem"), py::arg("settings"), py::arg("seeds") = py::none(), py::arg("resume") = py::none(),
          py::arg("progress") = py::none(),
          "The benchmark optimizer: the GA over the problem's control vector (J of Eq. 3.16 minimized).");
    m.def("run_ga", [run_ga](const Calibration& c, const GaSettings& s, py::object seeds, py::object resume,
                             py::object progress) { return run_ga(c, s, seeds, resume, progress); },
          py::arg("problem"), py::arg("settings"), py::arg("seeds") = py::none(), py::arg("resume") = py::none(),
          py::arg("progress") = py::none());

    py::class_<DpSettings>(m, "DpSettings", "Dynamic programming grid; see hev/optim/dp.hpp.")
        .def(py::init<>())
        .def_readwrite("soc_points", &DpSettings::soc_points)
        .def_readwrite("control_points", &DpSettings::control_points)
        .def_readwrite("infeasible_penalty", &DpSettings::infeasible_penalty)
        .def_property("threads", [](const DpSettings& s) { return s.threads; },
                      [](DpSettings& s, const py::object& n) { s.threads = bindings::thread_arg(n); });
    py::class_<DpResult>(m, "DpResult")
        .def_property_readonly("genes", [](const DpResult& r) { return array(r.genes); })
        .def_property_readonly("soc", [](const DpResult& r) { return array(r.soc); })
        .def_readonly("value", &DpResult::value)
        .def_readonly("wall_seconds", &DpResult::wall_seconds)
        .def_readonly("stage_evaluations", &DpResult::stage_evaluations);
    const auto dp = [](const auto& problem, DpSettings s) {
        s.threads = threads_for(s.threads);
        bindings::serial_if_forked();
        py::gil_scoped_release release;
        return solve_dp(problem, s);
    };
    m.def("solve_dp", [dp](const ParallelProblem& p, const DpSettings& s) { return dp(p, s); }, py::arg("problem"),
          py::arg("settings") = DpSettings{});
    m.def("solve_dp", [dp](const BasProblem& p, const DpSettings& s) { return dp(p, s); }, py::arg("problem"),
          py::arg("settings") = DpSettings{});
    m.def("solve_dp", [dp](const SeriesProblem& p, const DpSettings& s) { return dp(p, s); }, py::arg("problem"),
          py::arg("settings") = DpSettings{},
          "The global optimum of a quasi-static hybrid problem (parallel: P_EM, series: engine speed) by dynamic "
          "programming over SOC.");

    py::class_<DpColdSettings>(m, "DpColdSettings", "The cold DP's grid (SOC x engine temperature); see hev/optim/dp.hpp.")
        .def(py::init<>())
        .def_readwrite("soc_points", &DpColdSettings::soc_points)
        .def_readwrite("temperature_points", &DpColdSettings::temperature_points)
        .def_readwrite("control_points", &DpColdSettings::control_points)
        .def_readwrite("passes", &DpColdSettings::passes)
        .def_readwrite("infeasible_penalty", &DpColdSettings::infeasible_penalty)
        .def_property("threads", [](const DpColdSettings& s) { return s.threads; },
                      [](DpColdSettings& s, const py::object& n) { s.threads = bindings::thread_arg(n); });
    py::class_<DpColdResult>(m, "DpColdResult")
        .def_property_readonly("genes", [](const DpColdResult& r) { return array(r.genes); })
        .def_property_readonly("soc", [](const DpColdResult& r) { return array(r.soc); })
        .def_property_readonly("engine_temperature", [](const DpColdResult& r) { return array(r.engine_temperature); })
        .def_readonly("value", &DpColdResult::value)
        .def_readonly("path_objective", &DpColdResult::path_objective)
        .def_readonly("kernel_objective", &DpColdResult::kernel_objective)
        .def_readonly("modes", &DpColdResult::modes)
        .def_readonly("wall_seconds", &DpColdResult::wall_seconds)
        .def_readonly("stage_evaluations", &DpColdResult::stage_evaluations);
    const auto dp_cold = [](const auto& problem, DpColdSettings s) {
        s.threads = threads_for(s.threads);
        bindings::serial_if_forked();
        py::gil_scoped_release release;
        return solve_dp_cold(problem, s);
    };
    m.def("solve_dp_cold", [dp_cold](const ParallelProblem& p, const DpColdSettings& s) { return dp_cold(p, s); },
          py::arg("problem"), py::arg("settings") = DpColdSettings{});
    m.def("solve_dp_cold", [dp_cold](const BasProblem& p, const DpColdSettings& s) { return dp_cold(p, s); },
          py::arg("problem"), py::arg("settings") = DpColdSettings{});
    m.def("solve_dp_cold", [dp_cold](const SeriesProblem& p, const DpColdSettings& s) { return dp_cold(p, s); },
          py::arg("problem"), py::arg("settings") = DpColdSettings{},
          "Dynamic programming in the full model (cold or hot start): SOC x engine temperature x the engine's "
          "discrete state; the kernel's J of its path in kernel_objective.");

    py::class_<NloptSettings>(m, "NloptSettings", "NLopt alternative on the same genome; see hev/optim/nlopt.hpp.")
        .def(py::init<>())
        .def_readwrite("algorithm", &NloptSettings::algorithm)
        .def_readwrite("max_evaluations", &NloptSettings::max_evaluations)
        .def_readwrite("max_seconds", &NloptSettings::max_seconds)
        .def_readwrite("relative_tolerance", &NloptSettings::relative_tolerance)
        .def_readwrite("population", &NloptSettings::population)
        .def_readwrite("seed", &NloptSettings::seed);
    py::class_<NloptResult>(m, "NloptResult")
        .def_property_readonly("best", [](const NloptResult& r) { return array(r.best); })
        .def_readonly("best_fitness", &NloptResult::best_fitness)
        .def_readonly("evaluations", &NloptResult::evaluations)
        .def_readonly("wall_seconds", &NloptResult::wall_seconds)
        .def_readonly("algorithm", &NloptResult::algorithm)
        .def_readonly("status", &NloptResult::status);
    auto run_nlopt = [](auto& problem, const NloptSettings& settings, const py::object& start_genes) {
        const auto start = real_vector(start_genes, "start");
        std::vector<double> x0(start.data(), start.data() + start.size());
        std::atomic<bool> stop{false};
        long count = 0;
        const Fitness fitness = [&](std::span<const double> x) {
            if (++count % 2000 == 0) {  // Ctrl-C ends the run with the best point so far
                py::gil_scoped_acquire hold;
                if (PyErr_CheckSignals() != 0) {
                    PyErr_Clear();
                    stop = true;
                }
            }
            return problem.evaluate(x).objective;
        };
        py::gil_scoped_release release;
        return nlopt_minimize(fitness, problem.lower_bounds(), problem.upper_bounds(), x0, settings, &stop);
    };
    m.def("run_nlopt", [run_nlopt](const ParallelProblem& p, const NloptSettings& s, const py::object& x0) {
        return run_nlopt(p, s, x0);
    }, py::arg("problem"), py::arg("settings"), py::arg("start"));
    m.def("run_nlopt", [run_nlopt](const BasProblem& p, const NloptSettings& s, const py::object& x0) {
        return run_nlopt(p, s, x0);
    }, py::arg("problem"), py::arg("settings"), py::arg("start"));
    m.def("run_nlopt", [run_nlopt](const SeriesProblem& p, const NloptSettings& s, const py::object& x0) {
        return run_nlopt(p, s, x0);
    }, py::arg("problem"), py::arg("settings"), py::arg("start"),
       "An NLopt algorithm on the problem's genome, from `start` (J of Eq. 3.16 minimized).");
    m.def("run_nlopt", [run_nlopt](const Calibration& c, const NloptSettings& s, const py::object& x0) {
        return run_nlopt(c, s, x0);
    }, py::arg("problem"), py::arg("settings"), py::arg("start"));
    bind_strategies(m);
    bind_workflows(m);

    py::class_<GoldenResult>(m, "GoldenResult", "The best point of a golden-section search.")
        .def_readonly("x", &GoldenResult::x)
        .def_readonly("value", &GoldenResult::value)
        .def_readonly("iterations", &GoldenResult::iterations)
        .def_readonly("evaluations", &GoldenResult::evaluations)
        .def_readonly("converged", &GoldenResult::converged)
        .def("__repr__", [](const GoldenResult& r) {
            return "GoldenResult(x=" + std::to_string(r.x) + ", value=" + std::to_string(r.value) +
                   ", iterations=" + std::to_string(r.iterations) + ", converged=" + (r.converged ? "True" : "False") +
                   ")";
        });
    m.def(
        "golden_section",
        [](const py::function& f, double lower, double upper, double tolerance, int max_iterations) {
            // An exception raised by f (or the TypeError of a result that is not a real number)
            // leaves as py::error_already_set, which golden_section lets through unchanged.
            auto cost = [&](double x) {
                const double v = PyFloat_AsDouble(f(x).ptr());
                if (v == -1.0 && PyErr_Occurred()) throw py::error_already_set();
                return v;
            };
            return golden_section(cost, lower, upper, GoldenSettings{tolerance, max_iterations});
        },
        py::arg("f"), py::arg("lower"), py::arg("upper"), py::arg("tolerance") = 1e-4, py::arg("max_iterations") = 40,
        "Minimizes f(x) on [lower, upper] by golden-section search (SPEC §6.5): 4 + iterations calls of f.");

    m.def(
        "achieved_cycle",
        [](const Cycle& reference, std::uint64_t seed, double time_warp, double warp_period_s, double speed_noise_kmh,
           double noise_period_s) {
            return achieved_cycle(reference, {seed, time_warp, warp_period_s, speed_noise_kmh, noise_period_s});
        },
        py::arg("reference"), py::arg("seed") = 1, py::arg("time_warp") = 0.08, py::arg("warp_period_s") = 120.0,
        py::arg("speed_noise_kmh") = 1.5, py::arg("noise_period_s") = 5.0,
        "A driven version of `reference`: smooth random time warp plus speed noise while moving (SPEC §6.5).");
}
