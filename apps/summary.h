// The printed summary of `calibrate`: the same result the calibration file
// holds (fieldcal/io/result_file.h), for a person.
#pragma once

#include <ostream>

#include "fieldcal/estimator/pipeline.h"

namespace fieldcal::apps {

/// `options` are those the result was computed with.
void PrintSummary(const CalibrationResult& result,
                  const CalibrationOptions& options, std::ostream& out);

}  // namespace fieldcal::apps
