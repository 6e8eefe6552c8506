// hitchdyn Python bindings: a controller set up from a gain schedule's arrays, one piece for the
// controller's own binding and the closed loop on measurements (defined in bind_control.cpp).
#pragma once

#include <hitchdyn/controller.hpp>

#include "common.hpp"

namespace hitchdyn::py_bind {

/// Sets up c from a schedule's speeds [m/s] (1-D, n values), Kx (n x 4), Kref (n x 2), Kff (n)
/// and the limits lim. A refusal is a ValueError naming the setting and its bound (c is then left
/// as it was).
void init_controller(Controller<>& c, const Params<>& p, const py::object& speeds, const py::object& Kx,
                     const py::object& Kref, const py::object& Kff, const ControllerLimits<>& lim);

}  // namespace hitchdyn::py_bind
