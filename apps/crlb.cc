// fieldcal crlb: the Cramer-Rao bound (estimator/bound.h) of a recording's
// attitudes for a known truth: the covariance no unbiased estimate of the 22
// parameters can beat.
#include <gflags/gflags.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/io/table.h"
#include "fieldcal/estimator/bound.h"

namespace fieldcal::apps {
namespace {

using nlohmann::json;

// Attitude columns (R: sensor -> world) as simulate writes them.
const char kAttitudeColumns[] = "qw,qx,qy,qz";

// A noise level: the flag's value where given (which must be positive),
// else the truth file's noise.<key>.
StatusOr<double> ReadNoise(const json& truth, const std::string& key,
                           double flag) {
  double level = 0;
  if (Status s = NoiseFromFlag((key + "_noise").c_str(), flag, &level);
      !s.ok()) {
    return s;
  }
  if (level == 0) {
    const json* noise = truth.contains("noise") ? &truth.at("noise") : nullptr;
    if (noise == nullptr || !noise->is_object() || !noise->contains(key) ||
        !noise->at(key).is_number()) {
      return InvalidInput(FLAGS_truth + ": no noise." + key +
                          " level; pass --" + key + "_noise (raw units)");
    }
    level = noise->at(key).get<double>();
  }
  if (!(level > 0) || !std::isfinite(level)) {
    return InvalidInput("the " + key +
                        " noise level must be positive and "
                        "finite");
  }
  return level;
}

// The recorded attitudes of the recording's samples from the attitude
// columns of the --input table; an empty vector if it has none.
StatusOr<std::vector<Eigen::Quaterniond>> ReadAttitudes(
    const io::Recording& recording) {
  StatusOr<io::Table> table = io::ReadTable(FLAGS_input);
  if (!table.ok()) return table.status();
  for (const char* column : {"qw", "qx", "qy", "qz"}) {
    if (std::find(table->header.begin(), table->header.end(), column) ==
        table->header.end()) {
      return std::vector<Eigen::Quaterniond>();
    }
  }
  StatusOr<std::vector<int>> columns =
      io::ResolveColumns(*table, kAttitudeColumns, 4);
  if (!columns.ok()) return columns.status();
  std::map<int, int> row_of_line;
  for (size_t r = 0; r < table->line_numbers.size(); ++r) {
    row_of_line[table->line_numbers[r]] = static_cast<int>(r);
  }
  std::vector<Eigen::Quaterniond> attitudes;
  for (int line : recording.mag_lines) {
    const double* row = table->row(row_of_line.at(line));
    Eigen::Quaterniond q(row[(*columns)[0]], row[(*columns)[1]],
                         row[(*columns)[2]], row[(*columns)[3]]);
    if (!(q.norm() > 0.5 && q.norm() < 2.0)) {
      return InvalidInput(FLAGS_input + ":" + std::to_string(line) +
                          ": the attitude quaternion is not a unit quaternion");
    }
    attitudes.push_back(q.normalized());
  }
  return attitudes;
}

}  // namespace

int RunCrlb() {
  if (FLAGS_truth.empty()) return Fail(InvalidInput("--truth is required"));
  if (FLAGS_input.empty()) return Fail(InvalidInput("--input is required"));
  if (FLAGS_output.empty()) return Fail(InvalidInput("--output is required"));
  Gauge gauge;
  if (!ParseGauge(FLAGS_gauge, &gauge)) {
    return Fail(InvalidInput("unknown --gauge '" + FLAGS_gauge +
                             "' (mag_upper, acc_upper, mag_symmetric)"));
  }
  StatusOr<json> truth_json = io::ReadJsonFile(FLAGS_truth);
  if (!truth_json.ok()) return Fail(truth_json.status());
  StatusOr<Calibration> truth =
      io::CalibrationFromJson(*truth_json, FLAGS_truth);
  if (!truth.ok()) return Fail(truth.status());
  StatusOr<double> mag_noise = ReadNoise(*truth_json, "mag", FLAGS_mag_noise);
  if (!mag_noise.ok()) return Fail(mag_noise.status());
  StatusOr<double> acc_noise = ReadNoise(*truth_json, "acc", FLAGS_acc_noise);
  if (!acc_noise.ok()) return Fail(acc_noise.status());
  StatusOr<io::Recording> recording =
      io::LoadRecording(InputOptionsFromFlags());
  if (!recording.ok()) return Fail(recording.status());

  StatusOr<std::vector<Eigen::Quaterniond>> attitudes =
      ReadAttitudes(*recording);
  if (!attitudes.ok()) return Fail(attitudes.status());
  const bool recorded = !attitudes->empty();
  if (!recorded) {
    if (Status s = io::CheckFiniteReadings(*truth, *recording, FLAGS_input);
        !s.ok()) {
      return Fail(s);
    }
    *attitudes = TriadAttitudes(*truth, recording->mag, recording->acc);
  }
  StatusOr<Uncertainty> bound =
      CramerRaoBound(*truth, *attitudes, *mag_noise, *acc_noise, gauge);
  if (!bound.ok()) return Fail(bound.status());

  json out = io::UncertaintyToJson(*bound);
  const double total_stddev = std::sqrt(bound->covariance.trace());
  out["total_stddev"] = total_stddev;
  out["gauge"] = GaugeName(gauge);
  out["attitudes"] = recorded ? "true" : "triad";
  out["samples"] = attitudes->size();
  out["noise"] = {{"mag", *mag_noise}, {"acc", *acc_noise}};
  if (Status s = WriteOutputs({{FLAGS_output, out.dump(2) + "\n"}});
      !s.ok()) {
    return Fail(s);
  }
  std::cout << "Cramer-Rao bound of " << attitudes->size() << " samples ("
            << (recorded ? "recorded attitudes" : "attitudes by TRIAD")
            << ", gauge " << GaugeName(gauge) << "): total stddev "
            << total_stddev << "\n";
  return 0;
}

}  // namespace fieldcal::apps
