// calibrate's model flags: restricted sensor models, given calibrations, a
// prior and the robust initialisation, read once into options.
#pragma once

#include <optional>
#include <string>

#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/models.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal::apps {

struct ModelSetup {
  ModelOptions models;  ///< a sensor left to `choice` holds kFull till then
  ModelChoiceOptions choice;
  bool choosing() const { return choice.choose_mag || choice.choose_acc; }
  RobustTwoStepOptions robust;
  std::string prior_path;  ///< empty: no prior
};

/// --model, --mag_model, --acc_model, --mag_calibration, --acc_calibration, --prior,
/// --robust_init; `gauge` is the --gauge already parsed.
StatusOr<ModelSetup> ModelSetupFromFlags(Gauge gauge);

}  // namespace fieldcal::apps
