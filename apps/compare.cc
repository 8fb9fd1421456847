// fieldcal compare: how consistent calibrated readings are, for several
// calibrations of one recording, the raw readings and optionally a peer's
// calibrated magnetometer stream; and, with a reference attitude (motion
// capture), the TRIAD attitude error on still samples after fitting the two
// constant frame rotations (estimator/attitude.h).
#include <gflags/gflags.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "apps/commands.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/io/table.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/estimator/attitude.h"
#include "fieldcal/estimator/diagnosis.h"

namespace fieldcal::apps {
namespace {

// A reference frame is used for a sample only this close in time (s): half
// a frame at 60 Hz, plus slack.
constexpr double kReferenceTolerance = 0.01;

struct Method {
  std::string name;
  Calibration calibration;  ///< identity for raw and peer
  Samples3 mag;             ///< the magnetometer readings it applies to
};

struct Reference {
  std::vector<double> time;
  std::vector<Eigen::Matrix3d> rotation;  ///< sensor -> world; NaN: lost
};

std::vector<std::string> Split(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream in(list);
  for (std::string item; std::getline(in, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// Frames with "nan" (markers lost) are left out: the table reader takes
// finite numbers only.
StatusOr<Reference> LoadReference(const std::string& path, int* lost) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path + ": cannot open");
  std::string text, line;
  *lost = 0;
  while (std::getline(in, line)) {
    std::string lower = line;
    std::transform(lower.begin(), lower.end(), lower.begin(), ::tolower);
    if (lower.find("nan") != std::string::npos) {
      ++*lost;
      line = "# lost: " + line;  // keeps the line numbers
    }
    text += line + "\n";
  }
  StatusOr<io::Table> table = io::ParseTable(text, path);
  if (!table.ok()) return table.status();
  StatusOr<std::vector<int>> columns = io::ResolveColumns(
      *table, FLAGS_reference_columns, 10, "--reference_columns");
  if (!columns.ok()) return columns.status();
  Reference r;
  for (size_t i = 0; i < table->num_rows(); ++i) {
    const double* row = table->row(i);
    Eigen::Matrix3d R;
    for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = row[(*columns)[k + 1]];
    r.time.push_back(row[(*columns)[0]]);
    r.rotation.push_back(R);
  }
  return r;
}

// The reference rotation nearest in time to t, if close enough and valid.
bool ReferenceAt(const Reference& r, double t, Eigen::Matrix3d* R) {
  const auto it = std::lower_bound(r.time.begin(), r.time.end(), t);
  int best = -1;
  double best_gap = kReferenceTolerance;
  for (auto candidate : {it, it == r.time.begin() ? it : it - 1}) {
    if (candidate == r.time.end()) continue;
    const double gap = std::abs(*candidate - t);
    if (gap <= best_gap) {
      best_gap = gap;
      best = static_cast<int>(candidate - r.time.begin());
    }
  }
  if (best < 0 || !r.rotation[best].allFinite()) return false;
  *R = NearestProperRotation(r.rotation[best]);  // re-orthogonalise the export
  return true;
}

// The peer's readings at the recording's sample times, and which samples
// the peer has (its stream may start later or end sooner).
struct PeerReadings {
  Samples3 mag;  ///< zero where the peer has no sample
  std::vector<bool> present;
  int count = 0;
};

StatusOr<PeerReadings> AtSameTimes(const io::Recording& peer,
                                   const io::Recording& recording) {
  constexpr double kSameTime = 1e-6;  // seconds
  const double* begin = peer.time.data();
  const double* end = begin + peer.time.size();
  PeerReadings out{Samples3::Zero(3, recording.time.size()),
                   std::vector<bool>(recording.time.size(), false), 0};
  for (int i = 0; i < recording.time.size(); ++i) {
    const double t = recording.time[i];
    const double* it = std::lower_bound(begin, end, t - kSameTime);
    if (it == end || std::abs(*it - t) > kSameTime) continue;
    out.mag.col(i) = peer.mag.col(it - begin);
    out.present[i] = true;
    ++out.count;
  }
  if (out.count == 0) {
    return InvalidInput(FLAGS_peer_input + ": no sample at the times of " +
                        FLAGS_input);
  }
  return out;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(p * (v.size() - 1) + 0.5)];
}

// Over the samples flagged in `compared` (every method over the same ones).
nlohmann::json Evaluate(const Method& m, const io::Recording& recording,
                        const SampleSelection& selection,
                        const std::vector<bool>& compared,
                        const Reference* reference) {
  const Samples3 v_m = m.calibration.mag.Apply(m.mag);
  const Samples3 v_a = m.calibration.acc.Apply(recording.acc);
  // Norms over the unclipped samples, angles over the still ones of those.
  const int n = static_cast<int>(v_m.cols());
  std::vector<bool> unclipped(n), still(n);
  int still_samples = 0;
  for (int i = 0; i < n; ++i) {
    unclipped[i] = compared[i] && !selection.mag_saturated[i];
    still[i] = unclipped[i] && selection.still[i];
    still_samples += still[i];
  }
  const Consistency consistency =
      ComputeConsistency(v_m, v_a, unclipped, still);
  std::vector<Eigen::Matrix3d> ref, est;
  for (int i = 0; i < n; ++i) {
    if (!still[i]) continue;
    Eigen::Matrix3d R_ref, R_triad;
    if (reference != nullptr && recording.time.size() > 0 &&
        ReferenceAt(*reference, recording.time[i], &R_ref) &&
        Triad(v_a.col(i), v_m.col(i), &R_triad)) {
      ref.push_back(R_ref);
      est.push_back(R_triad);
    }
  }
  nlohmann::json out = {{"method", m.name},
                        {"field_norm_mean", consistency.field_norm_mean},
                        {"field_norm_spread", consistency.field_norm_spread},
                        {"still_samples", still_samples},
                        {"angle_mean_deg", consistency.angle_mean_deg},
                        {"angle_spread_deg", consistency.angle_spread_deg},
                        {"hard_iron",
                         {m.calibration.mag.b[0], m.calibration.mag.b[1],
                          m.calibration.mag.b[2]}}};
  if (!ref.empty()) {
    const FrameAlignment a = AlignFrames(ref, est);
    double sum_squares = 0;
    for (double e : a.error_deg) sum_squares += e * e;
    const Eigen::AngleAxisd body(a.body);
    out["attitude"] = {{"samples", ref.size()},
                       {"rms_deg", std::sqrt(sum_squares / a.error_deg.size())},
                       {"median_deg", Percentile(a.error_deg, 0.5)},
                       {"p90_deg", Percentile(a.error_deg, 0.9)},
                       {"body_rotation_deg", body.angle() * kRadToDeg}};
  }
  return out;
}

std::string Row(const nlohmann::json& r) {
  char line[256];
  std::snprintf(
      line, sizeof line, "%-22s %9.4f %8.3f %% %7d %9.3f %8.3f",
      r["method"].get<std::string>().c_str(),
      r["field_norm_mean"].get<double>(),
      100 * r["field_norm_spread"].get<double>(), r["still_samples"].get<int>(),
      r["angle_mean_deg"].get<double>(), r["angle_spread_deg"].get<double>());
  std::string s = line;
  if (r.contains("attitude")) {
    const nlohmann::json& a = r["attitude"];
    std::snprintf(line, sizeof line, "   %6d %8.2f %8.2f %8.2f",
                  a["samples"].get<int>(), a["rms_deg"].get<double>(),
                  a["median_deg"].get<double>(), a["p90_deg"].get<double>());
    s += line;
  }
  return s + "\n";
}

}  // namespace

int RunCompare() {
  if (FLAGS_input.empty()) return Fail(InvalidInput("compare needs --input"));
  const io::InputOptions input = InputOptionsFromFlags();
  StatusOr<io::Recording> recording = io::LoadRecording(input);
  if (!recording.ok()) return Fail(recording.status());
  StatusOr<SampleSelection> selection = SelectFromFlags(*recording);
  if (!selection.ok()) return Fail(selection.status());

  std::vector<Method> methods;
  Calibration identity;
  if (Status s = io::CheckFiniteReadings(identity, *recording, FLAGS_input);
      !s.ok()) {
    return Fail(s);
  }
  methods.push_back({"raw", identity, recording->mag});
  std::vector<bool> compared(recording->mag.cols(), true);
  if (!FLAGS_peer_input.empty()) {
    io::InputOptions peer = input;
    peer.mag_path = FLAGS_peer_input;
    peer.mag_columns = FLAGS_peer_columns;
    if (peer.acc_path.empty()) peer.acc_path = input.mag_path;
    StatusOr<io::Recording> peer_recording = io::LoadRecording(peer);
    if (!peer_recording.ok()) return Fail(peer_recording.status());
    StatusOr<PeerReadings> readings = AtSameTimes(*peer_recording, *recording);
    if (!readings.ok()) return Fail(readings.status());
    methods.push_back({"peer", identity, readings->mag});
    compared = readings->present;
    if (readings->count < recording->mag.cols()) {
      std::cout << "peer: " << readings->count << " of "
                << recording->mag.cols()
                << " samples at the recording's times; every method is "
                   "compared over those\n";
    }
  }
  for (const std::string& path : Split(FLAGS_calibrations)) {
    StatusOr<nlohmann::json> file = io::ReadJsonFile(path);
    if (!file.ok()) return Fail(file.status());
    StatusOr<Calibration> c = io::CalibrationFromJson(*file, path);
    if (!c.ok()) return Fail(c.status());
    if (Status s = io::CheckFiniteReadings(*c, *recording, FLAGS_input);
        !s.ok()) {
      return Fail(s);
    }
    methods.push_back({path, *c, recording->mag});
  }
  std::optional<Reference> reference;
  if (!FLAGS_reference_attitude.empty()) {
    int lost = 0;
    StatusOr<Reference> r = LoadReference(FLAGS_reference_attitude, &lost);
    if (!r.ok()) return Fail(r.status());
    reference = *r;
    std::cout << "reference: " << r->time.size() << " frames (" << lost
              << " lost, left out)\n";
  }

  nlohmann::json results = nlohmann::json::array();
  std::cout << "method                 |v_m| mean   spread   still   angle  "
               "+- std"
            << (reference ? "   triad  rms(deg)   median      p90" : "")
            << "\n";
  for (const Method& m : methods) {
    results.push_back(
        Evaluate(m, *recording, *selection, compared,
                 reference ? &*reference : nullptr));
    std::cout << Row(results.back());
  }
  nlohmann::json out = {
      {"input", FLAGS_input},
      {"samples_compared",
       std::count(compared.begin(), compared.end(), true)},
      {"methods", results}};
  if (!FLAGS_peer_bias_columns.empty()) {
    StatusOr<io::Table> table = io::ReadTable(FLAGS_input);
    if (!table.ok()) return Fail(table.status());
    StatusOr<std::vector<int>> columns = io::ResolveColumns(
        *table, FLAGS_peer_bias_columns, 3, "--peer_bias_columns");
    if (!columns.ok()) return Fail(columns.status());
    const double* last = table->row(table->num_rows() - 1);
    out["peer_hard_iron_final"] = {last[(*columns)[0]], last[(*columns)[1]],
                                   last[(*columns)[2]]};
    std::cout << "peer hard iron (last row): " << last[(*columns)[0]] << " "
              << last[(*columns)[1]] << " " << last[(*columns)[2]] << "\n";
  }
  if (!FLAGS_output.empty()) {
    if (Status s = WriteOutputs({{FLAGS_output, out.dump(2) + "\n"}});
        !s.ok()) {
      return Fail(s);
    }
  }
  return 0;
}

}  // namespace fieldcal::apps
