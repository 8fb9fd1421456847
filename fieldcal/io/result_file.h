// The calibration file written by `calibrate`: a calibration result
// (fieldcal/estimator/pipeline.h) as JSON, the calibration's own keys
// (calibration_file.h) with what the pipeline found on the way. A contract
// other tools read (README): keys may be added, the documented ones are never
// renamed.
#pragma once

#include <nlohmann/json.hpp>

#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/io/recording.h"

namespace fieldcal::io {

/// The whole file; `options` are those the result was computed with.
nlohmann::json ResultToJson(const CalibrationResult& result,
                            const CalibrationOptions& options);

/// What the reader left out of `recording` (samples outside the time
/// overlap, rows dropped to keep the times increasing), added to the file's
/// "samples" object.
void AddReadingNotes(const Recording& recording, nlohmann::json* file);

/// The file's "diagnosis" object.
nlohmann::json DiagnosisToJson(const Diagnosis& diagnosis);

}  // namespace fieldcal::io
