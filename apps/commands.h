// The subcommands of the fieldcal tool. Each reads its gflags, does its work
// and returns the process exit code.
#pragma once

#include <string>

#include "fieldcal/estimator/status.h"

namespace fieldcal::apps {

// Exit codes (README): 0 success.
constexpr int kExitUsage = 1;       ///< unknown subcommand, flag or argument
constexpr int kExitBadInput = 2;    ///< malformed or unusable input data
constexpr int kExitDegenerate = 3;  ///< data that cannot determine the result
constexpr int kExitFitFailed = 4;   ///< a fit that failed or did not converge
constexpr int kExitIoError = 5;     ///< a file that cannot be read or written

/// Prints "fieldcal: <message>" on stderr; returns the status's exit code.
int Fail(const Status& status);

int RunCalibrate();
int RunApply();
int RunReport();
int RunCompare();
int RunSimulate();
int RunCrlb();
/// `montecarlo` (not RunMonteCarlo: that is the library's harness).
int RunMonteCarloCommand();

}  // namespace fieldcal::apps
