// The Monte Carlo results file written by `montecarlo --output`
// (estimator/montecarlo.h): the scenario, the options, and per method the
// summary against the bound. Keys may be added, never renamed.
#pragma once

#include <nlohmann/json.hpp>

#include "fieldcal/estimator/montecarlo.h"

namespace fieldcal::io {

/// The whole file; NaN figures (no bound, no covariance) are null.
nlohmann::json MonteCarloToJson(const Scenario& scenario,
                                const MonteCarloOptions& options,
                                const MonteCarloResult& result);

}  // namespace fieldcal::io
