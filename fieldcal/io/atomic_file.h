// Output files that are either complete or absent.
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include "fieldcal/estimator/status.h"

namespace fieldcal::io {

/// Writes `contents` to a temporary file next to `path`, then renames it into
/// place, so `path` is never seen half-written. The file gets the usual mode
/// (0666 less the umask). On failure the temporary is removed and the error is
/// IoError("PATH: cannot write: <reason>"). See WriteFilesAtomically for
/// symbolic links, pipes, devices and "-".
Status WriteFileAtomically(const std::string& path,
                           const std::string& contents);

/// One output file of a command: where it goes and what it holds.
struct OutputFile {
  std::string path;
  std::string contents;
};

/// The outputs of one command, all or none: every file is written to its
/// temporary first (written, flushed to disk with fsync and closed, each
/// step checked), and only when all are written are they renamed into
/// place. On failure no temporary is left and the files already renamed are
/// removed. Errors as WriteFileAtomically's.
///
/// A regular file reached through a symbolic link is replaced at the link's
/// target (the link stays). "-" is standard output, and an existing path
/// that is not a regular file (a named pipe, a character device) is written
/// through, not replaced: these streams are written after every temporary
/// and before the first rename, so a failure before them leaves nothing.
///
/// If `cancel` is set by the time the temporaries are written, they are
/// removed and nothing is written: Cancelled("cancelled").
Status WriteFilesAtomically(const std::vector<OutputFile>& files,
                            const std::atomic<bool>* cancel = nullptr);

}  // namespace fieldcal::io
