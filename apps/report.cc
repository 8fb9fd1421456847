// fieldcal report: a calibration file and a recording in, one self-contained
// HTML page out (apps/report/page.h).
#include <gflags/gflags.h>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "apps/report/page.h"
#include "fieldcal/io/calibration_file.h"

namespace fieldcal::apps {

int RunReport() {
  if (FLAGS_calibration.empty() || FLAGS_input.empty() ||
      FLAGS_output.empty()) {
    return Fail(
        InvalidInput("report needs --calibration, --input and --output"));
  }
  StatusOr<nlohmann::json> file = io::ReadJsonFile(FLAGS_calibration);
  if (!file.ok()) return Fail(file.status());
  StatusOr<io::Recording> recording = io::LoadRecording(InputOptionsFromFlags());
  if (!recording.ok()) return Fail(recording.status());
  StatusOr<SelectionOptions> selection = SelectionOptionsFromFlags();
  if (!selection.ok()) return Fail(selection.status());
  StatusOr<std::string> page = report::BuildReport(
      *file, FLAGS_calibration, *recording, FLAGS_input, *selection);
  if (!page.ok()) return Fail(page.status());
  if (Status s = WriteOutputs({{FLAGS_output, *page}}); !s.ok()) return Fail(s);
  return 0;
}

}  // namespace fieldcal::apps
