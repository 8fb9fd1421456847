// Ctrl-C (SIGINT) and SIGTERM: the tool stops at once and leaves no file.
#pragma once

#include <sys/types.h>

#include <vector>

#include "fieldcal/estimator/status.h"
#include "fieldcal/io/atomic_file.h"

namespace fieldcal::apps {

/// Installs the handler of SIGINT and SIGTERM. Until the outputs are
/// written, nothing is on disk yet: the handler prints one line
/// ("fieldcal: interrupted (SIGINT)") and ends the process with 128 + the
/// signal (130, 143). While WriteOutputs writes the temporaries it only
/// records the signal, and WriteOutputs removes them and returns Cancelled.
/// From the first rename on, the command runs to its end.
void InstallInterruptHandler();

/// The child processes a command runs (batch's devices): before it ends the
/// process the handler passes the signal on to each and waits for it to end
/// (leaving no temporary), so none goes on alone.
/// Slot `slot` (0 .. kMaxChildren - 1) holds `pid`; pid 0 empties it.
constexpr int kMaxChildren = 64;
void SetChild(int slot, pid_t pid);

/// io::WriteFilesAtomically, stopped by a signal as above.
Status WriteOutputs(const std::vector<io::OutputFile>& files);

/// The exit code of a Cancelled status: 128 + the signal received.
int InterruptExitCode();

}  // namespace fieldcal::apps
