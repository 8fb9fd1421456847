// The diagnosis (estimator/diagnosis.h) as the calibration file's
// "diagnosis" object and as lines of the printed summary.
#pragma once

#include <nlohmann/json.hpp>
#include <ostream>

#include "fieldcal/estimator/diagnosis.h"

namespace fieldcal::apps {

nlohmann::json DiagnosisToJson(const Diagnosis& diagnosis);
void PrintDiagnosis(const Diagnosis& diagnosis, std::ostream& out);

}  // namespace fieldcal::apps
