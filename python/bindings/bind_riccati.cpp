// Bindings: the continuous and discrete algebraic Riccati equations (LQR, discrete LQR and the Kalman
// filter), any size up to 12 states and 4 inputs (one bounded-size instantiation of each solver serves
// every size). The two solvers share their input checks, balancing, Lyapunov and refinement steps: in
// one unit these are instantiated once (a clang front end took 26 s for both here against 24 s and
// 27 s for each in a unit of its own).
#include "riccati_glue.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;
using namespace hitchdyn::py_bind::riccati_glue;

void bind_riccati(py::module_& m) {
  m.def("care", &riccati_py<CareSolver<double, Eigen::Dynamic, Eigen::Dynamic, kMaxN, kMaxM>>, py::arg("A"), py::arg("B"),
        py::arg("Q"), py::arg("R"), py::arg("max_refinements") = 3, py::arg("what") = "care",
        "Continuous algebraic Riccati equation: (X, K = R^-1 B' X, info). Up to 12 states and 4 inputs.");
}

void bind_dare(py::module_& m) {
  m.def("dare", &riccati_py<DareSolver<double, Eigen::Dynamic, Eigen::Dynamic, kMaxN, kMaxM>>, py::arg("A"), py::arg("B"),
        py::arg("Q"), py::arg("R"), py::arg("max_refinements") = 3, py::arg("what") = "dare",
        "Discrete algebraic Riccati equation: (X, K = (R + B' X B)^-1 B' X A, info). Up to 12 states, 4 inputs.");
}
