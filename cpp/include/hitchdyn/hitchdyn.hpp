// hitchdyn: vehicle-trailer dynamics and stability control (SAE 2003-01-1321).
// Umbrella header of the header-only core.
#pragma once

#include "hitchdyn/controller.hpp"
#include "hitchdyn/discretize.hpp"
#include "hitchdyn/equilibrium.hpp"
#include "hitchdyn/estimator.hpp"
#include "hitchdyn/hurwitz.hpp"
#include "hitchdyn/integrate.hpp"
#include "hitchdyn/modal.hpp"
#include "hitchdyn/models.hpp"
#include "hitchdyn/params.hpp"
#include "hitchdyn/reference_model.hpp"
#include "hitchdyn/riccati.hpp"
#include "hitchdyn/sensors.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/sweep.hpp"
#include "hitchdyn/types.hpp"
