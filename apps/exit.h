// How the fieldcal programs end (the tool and benchmarks/paper_figures): an
// exit code and, on failure, one line on stderr.
#pragma once

#include "fieldcal/estimator/status.h"

namespace fieldcal::apps {

// Exit codes (README): 0 success.
constexpr int kExitUsage = 1;       ///< unknown subcommand, flag or argument
constexpr int kExitBadInput = 2;    ///< malformed or unusable input data
constexpr int kExitDegenerate = 3;  ///< data that cannot determine the result
constexpr int kExitFitFailed = 4;   ///< a fit that failed or did not converge
constexpr int kExitIoError = 5;     ///< a file that cannot be read or written
constexpr int kExitSomeFailed = 6;  ///< batch: some devices failed, the rest done

/// Prints "fieldcal: <message>" on stderr; returns the status's exit code
/// (a Cancelled one: 128 + the signal, apps/interrupt.h).
int Fail(const Status& status);

}  // namespace fieldcal::apps
