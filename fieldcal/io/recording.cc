#include "fieldcal/io/recording.h"

#include <algorithm>
#include <charconv>
#include <cmath>

#include "fieldcal/io/table.h"

namespace fieldcal::io {
namespace {

// One sensor's readings from one table.
struct Stream {
  const Table* table = nullptr;
  Samples3 xyz;
  std::vector<double> time;  ///< seconds; empty if no time column
};

StatusOr<Stream> ExtractStream(const Table& table, const std::string& xyz_spec,
                               const std::string& xyz_flag,
                               const std::string& time_spec) {
  StatusOr<std::vector<int>> xyz_columns =
      ResolveColumns(table, xyz_spec, 3, xyz_flag);
  if (!xyz_columns.ok()) return xyz_columns.status();
  Stream stream;
  stream.table = &table;
  stream.xyz.resize(3, table.rows.size());
  for (size_t i = 0; i < table.rows.size(); ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      stream.xyz(axis, i) = table.rows[i][(*xyz_columns)[axis]];
    }
  }
  if (time_spec.empty()) return stream;
  StatusOr<std::vector<int>> time_column =
      ResolveColumns(table, time_spec, 1, "--time_column");
  if (!time_column.ok()) return time_column.status();
  for (const std::vector<double>& row : table.rows) {
    stream.time.push_back(row[(*time_column)[0]]);
  }
  return stream;
}

// Shortest text that reads back as `seconds`.
std::string FormatSeconds(double seconds) {
  char text[32];
  return std::string(text,
                     std::to_chars(text, text + sizeof(text), seconds).ptr);
}

std::string Span(const Stream& stream) {
  return stream.table->path + " (" + FormatSeconds(stream.time.front()) + ".." +
         FormatSeconds(stream.time.back()) + " s)";
}

Status CheckIncreasing(const Stream& stream) {
  const std::vector<double>& time = stream.time;
  const std::vector<int>& lines = stream.table->line_numbers;
  for (size_t i = 1; i < time.size(); ++i) {
    if (!(time[i] > time[i - 1])) {
      return InvalidInput(stream.table->path + ":" + std::to_string(lines[i]) +
                          ": time " + FormatSeconds(time[i]) +
                          " s is not after " + FormatSeconds(time[i - 1]) +
                          " s on line " + std::to_string(lines[i - 1]) +
                          "; times must be strictly increasing");
    }
  }
  return Status::Ok();
}

// The stream's reading at time t, linear between samples; t within its span.
Eigen::Vector3d Interpolate(const Stream& stream, double t) {
  const std::vector<double>& time = stream.time;
  const size_t after =
      std::upper_bound(time.begin(), time.end(), t) - time.begin();
  if (after == time.size()) return stream.xyz.col(after - 1);
  double offset = t - time[after - 1], span = time[after] - time[after - 1];
  if (!std::isfinite(span)) {  // two finite times that far apart: in halves
    offset = t / 2 - time[after - 1] / 2;
    span = time[after] / 2 - time[after - 1] / 2;
  }
  const double w = offset / span;
  return (1 - w) * stream.xyz.col(after - 1) + w * stream.xyz.col(after);
}

StatusOr<Recording> Align(const Stream& mag, const Stream& acc) {
  Recording recording;
  std::vector<int> kept;
  for (size_t i = 0; i < mag.time.size(); ++i) {
    if (mag.time[i] < acc.time.front() || mag.time[i] > acc.time.back()) {
      ++recording.dropped_outside_overlap;
    } else {
      kept.push_back(i);
    }
  }
  if (kept.empty()) {
    return InvalidInput("no time overlap between " + Span(mag) + " and " +
                        Span(acc));
  }
  recording.mag.resize(3, kept.size());
  recording.acc.resize(3, kept.size());
  recording.time.resize(kept.size());
  for (size_t k = 0; k < kept.size(); ++k) {
    const double t = mag.time[kept[k]];
    recording.mag.col(k) = mag.xyz.col(kept[k]);
    recording.acc.col(k) = Interpolate(acc, t);
    recording.time(k) = t;
    recording.mag_lines.push_back(mag.table->line_numbers[kept[k]]);
  }
  return recording;
}

Eigen::VectorXd TimeVector(const Stream& stream) {
  return Eigen::Map<const Eigen::VectorXd>(stream.time.data(),
                                           stream.time.size());
}

// The gyroscope of the accelerometer's table, at the table's rate, into
// `inertial` (whose accelerometer is the table's, already set for a table of
// its own).
Status AddGyroscope(const Table& table, const InputOptions& options,
                    Recording* recording) {
  if (options.gyro_columns.empty()) return Status::Ok();
  StatusOr<Stream> gyro =
      ExtractStream(table, options.gyro_columns, "--gyro_columns", "");
  if (!gyro.ok()) return gyro.status();
  InertialStream& inertial = recording->inertial;
  if (inertial.acc.size() == 0) {
    inertial.acc = recording->acc;
    inertial.time = recording->time;
  }
  inertial.gyro = std::move(gyro->xyz);
  return Status::Ok();
}

}  // namespace

StatusOr<Recording> LoadRecording(const InputOptions& options) {
  const StatusOr<Table> mag_table = ReadTable(options.mag_path);
  if (!mag_table.ok()) return mag_table.status();
  const StatusOr<Stream> mag = ExtractStream(
      *mag_table, options.mag_columns, "--mag_columns", options.time_column);
  if (!mag.ok()) return mag.status();

  if (options.acc_path.empty() || options.acc_path == options.mag_path) {
    const StatusOr<Stream> acc =
        ExtractStream(*mag_table, options.acc_columns, "--acc_columns", "");
    if (!acc.ok()) return acc.status();
    if (Status s = CheckIncreasing(*mag); !s.ok()) return s;
    Recording recording;
    recording.mag = mag->xyz;
    recording.acc = acc->xyz;
    recording.time = TimeVector(*mag);
    recording.mag_lines = mag_table->line_numbers;
    if (Status s = AddGyroscope(*mag_table, options, &recording); !s.ok()) {
      return s;
    }
    return recording;
  }

  if (options.time_column.empty()) {
    return InvalidInput(options.mag_path + " and " + options.acc_path +
                        " are separate files; pass --time_column (a name or "
                        "0-based index) to align them in time");
  }
  const StatusOr<Table> acc_table = ReadTable(options.acc_path);
  if (!acc_table.ok()) return acc_table.status();
  const StatusOr<Stream> acc = ExtractStream(
      *acc_table, options.acc_columns, "--acc_columns", options.time_column);
  if (!acc.ok()) return acc.status();
  for (const Stream* stream : {&*mag, &*acc}) {
    const Status increasing = CheckIncreasing(*stream);
    if (!increasing.ok()) return increasing;
  }
  StatusOr<Recording> recording = Align(*mag, *acc);
  if (!recording.ok()) return recording;
  recording->inertial.acc = acc->xyz;
  recording->inertial.time = TimeVector(*acc);
  if (Status s = AddGyroscope(*acc_table, options, &*recording); !s.ok()) {
    return s;
  }
  return recording;
}

}  // namespace fieldcal::io
