#pragma once
// What both binding files share.
//
// numpy arrays into the core: any real-valued array (float32, integers, non-contiguous views,
// Fortran order) is accepted and converted to the C-contiguous float64 the core reads; a copy is
// made only where the array is not already one. Anything else gets an InputError naming the
// argument and what it must be, never pybind's generic TypeError. Thread counts arrive as Python
// ints of any size and leave as C ints only when they fit.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <omp.h>

#include <atomic>
#include <climits>
#include <span>
#include <string>

#include "hev/errors.hpp"

namespace hev::bindings {

namespace py = pybind11;

/// True in a child made by fork() from a process that loaded the core. OpenMP's worker threads
/// do not survive fork(), and a team of more than one thread started in the child waits for them
/// forever; so there every loop runs on the calling thread (results do not depend on the thread
/// count). Set by a pthread_atfork child handler that the module installs when it loads, so that
/// every fork counts: os.fork, multiprocessing, a fork made by other native code.
inline std::atomic<bool> forked{false};

/// In a forked child: one thread for the OpenMP loops that take the runtime's default team size
/// (the setting belongs to the calling thread, hence called again on each entry).
inline void serial_if_forked() {
    if (forked.load()) omp_set_num_threads(1);
}
using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline std::string shape_text(const py::array& a) {
    std::string s = "(";
    for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
    return s + (a.ndim() == 1 ? ",)" : ")");
}

/// `obj` as a C-contiguous float64 array (a copy only if it is not one already). Refuses what
/// is not a real-valued numeric array: complex, text, objects, booleans.
inline Doubles real_array(const py::handle& obj, const std::string& what) {
    py::array a;
    try {
        a = py::array::ensure(obj);
    } catch (const py::error_already_set&) {
    }
    if (!a) {
        PyErr_Clear();
        throw InputError(what, "type", "must be a real-valued array (got " + std::string(py::str(py::type::handle_of(obj).attr("__name__"))) + ")");
    }
    const char kind = a.dtype().kind();
    if (kind != 'f' && kind != 'i' && kind != 'u')
        throw InputError(what, "dtype", "must be a real number type such as float64 (got " +
                                            std::string(py::str(a.dtype())) + ")");
    return Doubles::ensure(a);
}

/// A 1-D vector of reals.
inline Doubles real_vector(const py::handle& obj, const std::string& what) {
    auto a = real_array(obj, what);
    if (a.ndim() != 1) throw InputError(what, "shape", "must be 1-D (got shape " + shape_text(a) + ")");
    return a;
}

/// An (n, columns) matrix of reals.
inline Doubles real_matrix(const py::handle& obj, const std::string& what, py::ssize_t columns) {
    auto a = real_array(obj, what);
    if (a.ndim() != 2 || a.shape(1) != columns)
        throw InputError(what, "shape",
                         "must be (n, " + std::to_string(columns) + ") (got " + shape_text(a) + ")");
    return a;
}

inline std::span<const double> span_of(const Doubles& a) { return {a.data(), static_cast<std::size_t>(a.size())}; }

/// A thread count from Python: any int; one that does not fit a C int is refused here rather than
/// wrapped into a negative number (the core checks the range of the rest).
inline int thread_arg(const py::handle& obj) {
    int overflow = 0;
    const long long v = PyLong_AsLongLongAndOverflow(obj.ptr(), &overflow);
    if (v == -1 && PyErr_Occurred()) {
        PyErr_Clear();
        throw InputError("threads", "type", "must be a whole number (got " +
                                                std::string(py::str(py::type::handle_of(obj).attr("__name__"))) + ")");
    }
    if (overflow != 0 || v < INT_MIN || v > INT_MAX)
        throw InputError("threads", "value", "is far out of range (got " + std::string(py::str(obj)) +
                                                 "); 0 is the OpenMP default, else a count of threads from 1");
    return static_cast<int>(v);
}

}  // namespace hev::bindings
