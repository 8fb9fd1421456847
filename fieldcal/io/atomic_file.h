// Output files that are either complete or absent.
#pragma once

#include <string>
#include <vector>

#include "fieldcal/estimator/status.h"

namespace fieldcal::io {

/// Writes `contents` to a temporary file next to `path`, then renames it into
/// place, so `path` is never seen half-written. The file gets the usual mode
/// (0666 less the umask). On failure the temporary is removed and the error is
/// IoError("PATH: cannot write: <reason>").
Status WriteFileAtomically(const std::string& path,
                           const std::string& contents);

/// One output file of a command: where it goes and what it holds.
struct OutputFile {
  std::string path;
  std::string contents;
};

/// The outputs of one command, all or none: every file is written to its
/// temporary first, and only when all are written are they renamed into
/// place. On failure no temporary is left and the files already renamed are
/// removed. Errors as WriteFileAtomically's.
Status WriteFilesAtomically(const std::vector<OutputFile>& files);

}  // namespace fieldcal::io
