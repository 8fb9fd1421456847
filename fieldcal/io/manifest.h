// The manifest of `fieldcal batch`: the devices of a batch, one per row.
#pragma once

#include <string>
#include <vector>

#include "fieldcal/estimator/status.h"

namespace fieldcal::io {

/// One device of a batch.
struct ManifestDevice {
  std::string name;       ///< names its outputs, <name>.json and <name>.html
  std::string input;      ///< its recording (the magnetometer's file)
  std::string acc_input;  ///< its accelerometer's file; empty: in `input`
  /// Its own `calibrate` flags, the `flags` cell split at white space
  /// ("--mag_model diagonal --field_norm=47.06").
  std::vector<std::string> flags;
  int line = 0;  ///< 1-based line of the manifest
};

/// Reads a manifest: a comma-separated table whose header names the columns
/// `device` and `input` and, optionally, `acc_input` and `flags`, in any
/// order; one row per device. A cell may be double-quoted ("" inside for a
/// quote); blank lines and lines starting with '#' are skipped. Relative
/// paths are taken from the manifest's folder. Device names are unique, of
/// letters, digits, '.', '_' and '-', and do not start with '.'; "summary"
/// is reserved (the batch's own table). InvalidInput naming the file and
/// the line for anything else; IoError if the file cannot be read.
StatusOr<std::vector<ManifestDevice>> ReadManifest(const std::string& path);

/// The same from the text of a manifest; `path` names it in the messages
/// and its folder resolves relative paths.
StatusOr<std::vector<ManifestDevice>> ParseManifest(const std::string& text,
                                                    const std::string& path);

}  // namespace fieldcal::io
