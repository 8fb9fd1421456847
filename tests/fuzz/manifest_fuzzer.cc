// libFuzzer target: the batch manifest's parser (fieldcal/io/manifest.h) on
// arbitrary bytes. A crash, a sanitizer report or devices that break the
// parser's promises (names of the allowed characters, unique and not
// reserved; an input; paths taken from the manifest's folder, so absolute; flags without
// white space; lines in order; one-line errors) aborts.
#include <cstdint>
#include <set>
#include <string>

#include "fieldcal/io/manifest.h"
#include "tests/fuzz/fuzzing.h"

namespace fieldcal::io {
namespace {

using fuzzing::Require;

// An absolute folder: every path resolved from it is absolute.
constexpr char kPath[] = "/lot/devices.csv";

bool NameCharacter(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
         (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
}

bool Resolved(const std::string& path) {
  return path.empty() || path[0] == '/';
}

void CheckDevices(const std::vector<ManifestDevice>& devices) {
  Require(!devices.empty());
  std::set<std::string> names;
  int line = 0;
  for (const ManifestDevice& device : devices) {
    Require(!device.name.empty() && device.name[0] != '.' &&
            device.name != "summary");
    for (char c : device.name) Require(NameCharacter(c));
    Require(names.insert(device.name).second);
    Require(!device.input.empty() && Resolved(device.input));
    Require(Resolved(device.acc_input));
    for (const std::string& flag : device.flags) {
      Require(!flag.empty() &&
              flag.find_first_of(" \t\r\n\v\f") == std::string::npos);
    }
    Require(device.line > line);
    line = device.line;
  }
}

}  // namespace
}  // namespace fieldcal::io

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fieldcal;
  const std::string text(reinterpret_cast<const char*>(data), size);
  const StatusOr<std::vector<io::ManifestDevice>> devices =
      io::ParseManifest(text, io::kPath);
  if (devices.ok()) {
    io::CheckDevices(*devices);
  } else {
    fuzzing::Require(devices.status().code() == StatusCode::kInvalidInput);
    fuzzing::RequireOneLine(devices.status().message());
  }
  return 0;
}
