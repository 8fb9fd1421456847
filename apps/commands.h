// The subcommands of the fieldcal tool. Each reads its gflags, does its work
// and returns the process exit code.
#pragma once

#include "apps/exit.h"

namespace fieldcal::apps {

int RunCalibrate();
int RunApply();
int RunReport();
int RunCompare();
int RunSimulate();
int RunCrlb();
int RunExport();
/// `montecarlo` (not RunMonteCarlo: that is the library's harness).
int RunMonteCarloCommand();

}  // namespace fieldcal::apps
