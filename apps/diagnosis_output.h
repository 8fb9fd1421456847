// The diagnosis (fieldcal/estimator/diagnosis.h) as lines of the printed
// summary (the calibration file's "diagnosis" object: fieldcal/io/result_file.h).
#pragma once

#include <ostream>

#include "fieldcal/estimator/diagnosis.h"

namespace fieldcal::apps {

void PrintDiagnosis(const Diagnosis& diagnosis, std::ostream& out);

}  // namespace fieldcal::apps
