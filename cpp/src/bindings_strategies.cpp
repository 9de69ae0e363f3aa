// Python bindings of the real-time strategies, their calibration and on-road recalibration.
#include <pybind11/numpy.h>
#include <algorithm>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include "hev/errors.hpp"
#include "hev/strategies/calibration.hpp"
#include "hev/strategies/recalibration.hpp"
#include "hev/strategies/strategy.hpp"

#include "bindings_common.hpp"

namespace py = pybind11;
using namespace hev;

namespace {
using bindings::real_vector;
using bindings::span_of;
py::array_t<double> array(const std::vector<double>& v) { return py::array_t<double>(v.size(), v.data()); }

/// The functions that take a problem, for one topology (pybind picks the overload by type).
template <class Topology>
void bind_problem_functions(py::module_& m) {
    using Problem = HybridProblem<Topology>;
    m.def("evaluate_strategy", &evaluate_strategy<Topology>, py::arg("problem"), py::arg("params"),
          py::call_guard<py::gil_scoped_release>(),
          "J and its parts of one strategy run over the cycle.");
    m.def("simulate_strategy", [](const Problem& problem, const StrategyParams& params) {
        History h;
        Evaluation ev;
        Result r;
        {
            py::gil_scoped_release release;
            r = simulate_strategy(problem, params, h, &ev);
        }
        return py::make_tuple(r, std::move(h), ev);
    }, py::arg("problem"), py::arg("params"), "(Result, History, Evaluation) of one strategy run.");
    m.def("time_strategy", [](const Problem& problem, const StrategyParams& params, int repeats) {
        std::vector<double> ns(static_cast<std::size_t>(std::max(repeats, 0)));
        py::gil_scoped_release release;
        for (auto& t : ns) {
            const auto a = std::chrono::steady_clock::now();
            (void)evaluate_strategy(problem, params);
            t = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - a).count();
        }
        return ns;
    }, py::arg("problem"), py::arg("params"), py::arg("repeats"), "Wall time of `repeats` runs [ns each].");
    m.def("shoot_soc", &shoot_soc<Topology>, py::arg("problem"), py::arg("params"), py::arg("lower"), py::arg("upper"),
          py::arg("tolerance") = 1e-3, py::arg("max_runs") = 40, py::call_guard<py::gil_scoped_release>(),
          "Adjusts the SOC-steering parameter until the final SOC meets the target.");
    m.def("steer_soc",
          [](const Problem& problem, const StrategyParams& params, const Calibration& calibration, double tolerance) {
              py::gil_scoped_release release;
              return steer_soc(problem, params, calibration.parameters(), tolerance);
          },
          py::arg("problem"), py::arg("params"), py::arg("calibration"), py::arg("tolerance") = 1e-3,
          "The end of a calibration: shoot_soc on the SOC parameter, then (TLM) on the SOC band's edges, "
          "within the calibration's bounds.");
}

template <class Problem>
Calibration make_calibration(const Problem& problem, const StrategyParams& base, py::object free, double window) {
    std::vector<Calibration::Parameter> f;
    if (free.is_none()) f = Calibration::default_parameters(base.kind, problem);
    else
        for (auto item : free) {
            auto t = item.cast<py::tuple>();
            f.push_back({t[0].cast<std::string>(), t[1].cast<double>(), t[2].cast<double>()});
        }
    return Calibration(problem, base, f, window);
}
}  // namespace

void bind_strategies(py::module_& m) {
    py::enum_<StrategyKind>(m, "StrategyKind", "The real-time strategies (hev/strategies/strategy.hpp).")
        .value("tlm_tot", StrategyKind::tlm_tot)
        .value("tlm_rec", StrategyKind::tlm_rec)
        .value("tlst", StrategyKind::tlst)
        .value("ecms", StrategyKind::ecms)
        .value("aecms", StrategyKind::aecms);
    m.def("strategy_kind", [](const std::string& name) { return strategy_kind(name); }, py::arg("name"),
          "StrategyKind from its name: tlm-tot, tlm-rec, tlst, ecms, aecms.");

    py::class_<StrategyParams>(m, "StrategyParams", "A strategy and its named parameters (a parameter file's content).")
        .def_static("defaults", &StrategyParams::defaults<P2Topology>, py::arg("kind"), py::arg("problem"))
        .def_static("defaults", &StrategyParams::defaults<SeriesTopology>,
                    py::arg("kind"), py::arg("problem"))
        .def_static("defaults", &StrategyParams::defaults<BasTopology>, py::arg("kind"), py::arg("problem"))
        .def_static("load", &StrategyParams::load, py::arg("path"))
        .def("save", &StrategyParams::save, py::arg("path"))
        .def_readwrite("kind", &StrategyParams::kind)
        .def_readwrite("architecture", &StrategyParams::architecture)
        .def_property_readonly("name", [](const StrategyParams& p) { return to_string(p.kind); })
        .def_readwrite("cs_start_soc", &StrategyParams::cs_start_soc)
        .def_readwrite("hybrid_depleting", &StrategyParams::hybrid_depleting,
                       "Plug-in: the law also drives the charge-depleting phase, aiming at the SOC floor.")
        .def_property("candidates", [](const StrategyParams& p) { return p.tlm.candidates; },
                      [](StrategyParams& p, int n) { p.tlm.candidates = p.ecms.candidates = n; })
        .def("names", &StrategyParams::names)
        .def("__getitem__", &StrategyParams::get)
        .def("__setitem__", &StrategyParams::set)
        .def("to_dict", [](const StrategyParams& p) {
            py::dict d;
            for (const auto& n : p.names()) d[py::str(n)] = p.get(n);
            return d;
        })
        .def("check", &StrategyParams::check)
        .def("__repr__", [](const StrategyParams& p) {
            std::string s = "StrategyParams(" + to_string(p.kind);
            for (const auto& n : p.names()) s += ", " + n + "=" + std::to_string(p.get(n));
            return s + ")";
        });

    bind_problem_functions<P2Topology>(m);
    bind_problem_functions<SeriesTopology>(m);
    bind_problem_functions<BasTopology>(m);

    py::class_<Calibration>(m, "Calibration",
                            "A strategy's free parameters as an optimizer's vector (hev/strategies/calibration.hpp).")
        .def(py::init(&make_calibration<ParallelProblem>), py::arg("problem"), py::arg("base"),
             py::arg("free") = py::none(), py::arg("soc_window") = 0.005, py::keep_alive<1, 2>(),
             "`free`: (name, lower, upper) tuples; None: the strategy's defaults.")
        .def(py::init(&make_calibration<BasProblem>), py::arg("problem"), py::arg("base"),
             py::arg("free") = py::none(), py::arg("soc_window") = 0.005, py::keep_alive<1, 2>())
        .def(py::init(&make_calibration<SeriesProblem>), py::arg("problem"), py::arg("base"),
             py::arg("free") = py::none(), py::arg("soc_window") = 0.005, py::keep_alive<1, 2>(),
             "A series hybrid's calibration.")
        .def_property_readonly("dimension", &Calibration::dimension)
        .def_property_readonly("names", [](const Calibration& c) {
            std::vector<std::string> n;
            for (const auto& p : c.parameters()) n.push_back(p.name);
            return n;
        })
        .def("bounds", [](const Calibration& c) { return py::make_tuple(array(c.lower_bounds()), array(c.upper_bounds())); })
        .def_property_readonly("base", &Calibration::base)
        .def("params", [](const Calibration& c, const py::object& x) { return c.params(span_of(real_vector(x, "x"))); },
             py::arg("x"))
        .def("vector", [](const Calibration& c, const StrategyParams& p) { return array(c.vector(p)); }, py::arg("params"))
        .def("evaluate", [](const Calibration& c, const py::object& values) {
            const auto x = real_vector(values, "x");
            const auto s = span_of(x);
            py::gil_scoped_release release;
            return c.evaluate(s);
        }, py::arg("x"));

    py::class_<ShootResult>(m, "ShootResult")
        .def_readonly("params", &ShootResult::params)
        .def_readonly("evaluation", &ShootResult::evaluation)
        .def_readonly("runs", &ShootResult::runs)
        .def_readonly("converged", &ShootResult::converged);
    m.def("soc_parameter", &soc_parameter, py::arg("kind"), py::arg("architecture") = Architecture::parallel,
          "The parameter that steers the final SOC.");

    py::class_<RecalibrationSettings>(m, "RecalibrationSettings")
        .def(py::init<>())
        .def_readwrite("interval_s", &RecalibrationSettings::interval_s)
        .def_readwrite("lower", &RecalibrationSettings::lower)
        .def_readwrite("upper", &RecalibrationSettings::upper)
        .def_property("tolerance", [](const RecalibrationSettings& s) { return s.golden.tolerance; },
                      [](RecalibrationSettings& s, double t) { s.golden.tolerance = t; })
        .def_property("max_iterations", [](const RecalibrationSettings& s) { return s.golden.max_iterations; },
                      [](RecalibrationSettings& s, int n) { s.golden.max_iterations = n; });
    py::class_<RecalibrationResult>(m, "RecalibrationResult")
        .def_readonly("with_recalibration", &RecalibrationResult::with)
        .def_readonly("without_recalibration", &RecalibrationResult::without)
        .def_property_readonly("time_s", [](const RecalibrationResult& r) { return array(r.time_s); })
        .def_property_readonly("coefficient", [](const RecalibrationResult& r) { return array(r.coefficient); })
        .def_readonly("strategy_runs", &RecalibrationResult::strategy_runs)
        .def_readonly("wall_seconds", &RecalibrationResult::wall_seconds);
    m.def("recalibrate_on_road", &recalibrate_on_road, py::arg("reference"), py::arg("achieved"), py::arg("params"),
          py::arg("settings") = RecalibrationSettings{}, py::call_guard<py::gil_scoped_release>(),
          "SPEC §6.5: golden-section recalibration of the SOC-steering coefficient every interval.");
}
