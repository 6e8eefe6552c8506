// hitchdyn: vehicle-trailer dynamics and stability control (SAE 2003-01-1321).
// Umbrella header of the header-only core.
#pragma once

#include "hitchdyn/equilibrium.hpp"
#include "hitchdyn/integrate.hpp"
#include "hitchdyn/models.hpp"
#include "hitchdyn/params.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/types.hpp"
