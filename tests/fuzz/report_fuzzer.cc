// libFuzzer target: the calibration report (apps/report/page.h) built in
// memory from arbitrary inputs. The input is one options character, a
// calibration file, a form feed ('\f') and a table:
//   - the options character's low three bits: 1 the table's column 0 is the
//     time in seconds (else there is no time column), 2 average each still
//     interval into one pose, 4 no still selection (every sample carries the
//     accelerometer residuals); '0' to '7' in the seed corpus;
//   - the calibration file is parsed as the tool reads one (io::ReadJsonFile);
//   - the table is read as the tool reads --input (io::LoadRecording, one
//     file), columns 1-3 the magnetometer, 4-6 the accelerometer, the
//     simulator's layout.
// When both parse, report::BuildReport builds the page. A crash, a sanitizer
// report, a CHECK failure, an exception, a page missing a section or a plot
// drawing a number that is not finite (tests/report_page.h) aborts; so does
// an error that is not one line.
//
// Seeds (corpus/report_fuzzer/): `fieldcal simulate` rows (t, m, a, to 5
// digits) under the recording's `calibrate` files (joint with covariance,
// noise and rejected counts; two-step) and its truth; the identity on three
// rows; 60 rows of data/nexus5/calib_mag_Nexus5_d1 (the accelerometer
// interpolated to the magnetometer's times) under its calibration; and the
// inputs of report_test's regression cases (noise levels of 1e-300, times
// spanning every double, times one resolution step apart at 1e20 s).
#include <cstdint>
#include <string>

#include "apps/report/page.h"
#include "fieldcal/io/calibration_file.h"
#include "tests/fuzz/fuzzing.h"
#include "tests/report_page.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fieldcal;           // NOLINT: the target's own project
  using namespace fieldcal::fuzzing;  // NOLINT
  const std::string contents(reinterpret_cast<const char*>(data), size);
  const size_t split = contents.find('\f');
  if (contents.empty() || split == std::string::npos) return 0;
  const int options = contents[0];
  static const ScratchFile calibration_file("report_fuzzer", "cal.json");
  static const ScratchFile table_file("report_fuzzer", "rec.csv");
  const std::string& calibration_path =
      calibration_file.Write(contents.substr(1, split - 1));
  const std::string& table_path = table_file.Write(contents.substr(split + 1));

  const StatusOr<nlohmann::json> file = io::ReadJsonFile(calibration_path);
  if (!file.ok()) {
    RequireOneLine(file.status().message());
    return 0;
  }
  io::InputOptions input;
  input.mag_path = table_path;
  input.mag_columns = "1,2,3";
  input.acc_columns = "4,5,6";
  if (options & 1) input.time_column = "0";
  const StatusOr<io::Recording> recording = io::LoadRecording(input);
  if (!recording.ok()) {
    RequireOneLine(recording.status().message());
    return 0;
  }
  SelectionOptions selection;
  selection.average_static = (options & 2) != 0;
  selection.select_static = (options & 4) == 0;
  const StatusOr<std::string> page = apps::report::BuildReport(
      *file, calibration_path, *recording, table_path, selection);
  if (page.ok()) {
    Require(testing::HasEverySection(*page) && testing::PlotsAreFinite(*page));
  } else {
    RequireOneLine(page.status().message());
  }
  return 0;
}
