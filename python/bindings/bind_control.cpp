// Bindings: control (filled in by its own work).
#include "common.hpp"

namespace py = pybind11;

void bind_control(py::module_& m) { (void)m; }
