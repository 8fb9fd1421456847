// What the libFuzzer targets share: checks that abort (libFuzzer reports an
// abort as a crash and keeps the input) and a scratch file for the readers
// that take a path.
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

namespace fieldcal::fuzzing {

inline void Require(bool condition) {
  if (!condition) std::abort();
}

/// An error message as every reader promises one: not empty, one line.
inline void RequireOneLine(const std::string& message) {
  Require(!message.empty() && message.find('\n') == std::string::npos);
}

/// The file "<prefix>.<pid>.<suffix>" in the temporary directory, removed
/// when this is destroyed (at exit for a static one).
class ScratchFile {
 public:
  ScratchFile(const std::string& prefix, const std::string& suffix)
      : path_((std::filesystem::temp_directory_path() /
               (prefix + "." + std::to_string(getpid()) + "." + suffix))
                  .string()) {}
  ~ScratchFile() {
    std::error_code ignored;
    std::filesystem::remove(path_, ignored);
  }
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;

  /// Replaces the file's contents; returns its path.
  const std::string& Write(const std::string& contents) const {
    std::ofstream(path_, std::ios::binary | std::ios::trunc) << contents;
    return path_;
  }

 private:
  const std::string path_;
};

}  // namespace fieldcal::fuzzing
