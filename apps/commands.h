// The subcommands of the fieldcal tool. Each reads its gflags, does its work
// and returns the process exit code.
#pragma once

#include <string>
#include <vector>

#include "apps/exit.h"

namespace fieldcal::apps {

int RunCalibrate();
int RunApply();
int RunReport();
int RunCompare();
int RunSimulate();
int RunCrlb();
int RunExport();
int RunBatch();
/// `montecarlo` (not RunMonteCarlo: that is the library's harness).
int RunMonteCarloCommand();

/// Equal for two paths exactly when they name one file: its device and inode
/// if it exists (symbolic and hard links alike), else its canonical path.
std::string FileIdentity(const std::string& path);

/// The flags that name files a subcommand reads.
const std::vector<std::string>& FileInputFlags();

/// The flags of the subcommand `name` (main.cc's table; none if unknown).
const std::vector<std::string>& SubcommandFlags(const std::string& name);

}  // namespace fieldcal::apps
