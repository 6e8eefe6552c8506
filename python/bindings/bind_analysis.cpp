// Bindings: analysis (filled in by its own work).
#include "common.hpp"

namespace py = pybind11;

void bind_analysis(py::module_& m) { (void)m; }
