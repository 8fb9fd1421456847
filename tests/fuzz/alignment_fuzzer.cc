// libFuzzer target: the two-file time alignment (fieldcal/io/recording.h).
// The input is two tables separated by a form feed ('\f'): the
// magnetometer's and the accelerometer's, each "t,x,y,z" with arbitrary
// times, read from files as the tool reads them. A crash, a sanitizer report
// or a recording that breaks LoadRecording's promises (as many magnetometer
// as accelerometer samples, times strictly increasing and within the
// accelerometer's span, finite readings, one-line errors) aborts.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <string>

#include "fieldcal/io/recording.h"

namespace fieldcal::io {
namespace {

void Require(bool condition) {
  if (!condition) std::abort();
}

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

// This process's scratch file `name`, removed at exit.
struct TempPath {
  explicit TempPath(const char* name)
      : path("/tmp/alignment_fuzzer." + std::to_string(getpid()) + "." +
             name) {}
  ~TempPath() { unlink(path.c_str()); }
  const std::string path;
};

}  // namespace
}  // namespace fieldcal::io

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fieldcal::io;
  const std::string contents(reinterpret_cast<const char*>(data), size);
  const size_t split = contents.find('\f');
  if (split == std::string::npos) return 0;
  static const TempPath mag_file("mag.csv"), acc_file("acc.csv");
  const std::string& mag_path = mag_file.path;
  const std::string& acc_path = acc_file.path;
  std::ofstream(mag_path, std::ios::binary) << contents.substr(0, split);
  std::ofstream(acc_path, std::ios::binary) << contents.substr(split + 1);
  InputOptions options;
  options.mag_path = mag_path;
  options.acc_path = acc_path;
  options.mag_columns = "1,2,3";
  options.acc_columns = "1,2,3";
  options.time_column = "0";
  const fieldcal::StatusOr<Recording> recording = LoadRecording(options);
  if (recording.ok()) {
    CheckRecording(*recording);
  } else {
    const std::string& message = recording.status().message();
    Require(!message.empty() && message.find('\n') == std::string::npos);
  }
  return 0;
}
