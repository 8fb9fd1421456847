// libFuzzer target: the two-file time alignment (fieldcal/io/recording.h).
// The input is two tables separated by a form feed ('\f'): the
// magnetometer's and the accelerometer's, each "t,x,y,z" with arbitrary
// times, read from files as the tool reads them. A crash, a sanitizer report
// or a recording that breaks LoadRecording's promises (as many magnetometer
// as accelerometer samples, times strictly increasing and within the
// accelerometer's span, finite readings, one-line errors) aborts.
#include <cstdint>
#include <string>

#include "fieldcal/io/recording.h"
#include "tests/fuzz/fuzzing.h"

namespace fieldcal::io {
namespace {

using fuzzing::Require;

void CheckRecording(const Recording& r) {
  const Eigen::Index n = r.mag.cols();
  Require(n > 0 && r.acc.cols() == n && r.time.size() == n);
  Require(static_cast<Eigen::Index>(r.mag_lines.size()) == n);
  Require(r.mag.allFinite() && r.acc.allFinite());
  const Eigen::VectorXd& acc_time = r.inertial.time;
  Require(acc_time.size() > 0 && acc_time.size() == r.inertial.acc.cols());
  for (Eigen::Index i = 0; i < n; ++i) {
    Require(i == 0 || r.time[i] > r.time[i - 1]);
    Require(r.time[i] >= acc_time[0] && r.time[i] <= acc_time.tail<1>()[0]);
  }
  Require(r.dropped_outside_overlap >= 0);
}

}  // namespace
}  // namespace fieldcal::io

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fieldcal::io;
  const std::string contents(reinterpret_cast<const char*>(data), size);
  const size_t split = contents.find('\f');
  if (split == std::string::npos) return 0;
  static const fieldcal::fuzzing::ScratchFile mag_file("alignment_fuzzer",
                                                      "mag.csv");
  static const fieldcal::fuzzing::ScratchFile acc_file("alignment_fuzzer",
                                                      "acc.csv");
  InputOptions options;
  options.mag_path = mag_file.Write(contents.substr(0, split));
  options.acc_path = acc_file.Write(contents.substr(split + 1));
  options.mag_columns = "1,2,3";
  options.acc_columns = "1,2,3";
  options.time_column = "0";
  const fieldcal::StatusOr<Recording> recording = LoadRecording(options);
  if (recording.ok()) {
    CheckRecording(*recording);
  } else {
    fieldcal::fuzzing::RequireOneLine(recording.status().message());
  }
  return 0;
}
