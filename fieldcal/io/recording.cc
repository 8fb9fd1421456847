#include "fieldcal/io/recording.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <functional>

#include "fieldcal/estimator/samples.h"
#include "fieldcal/io/table.h"

namespace fieldcal::io {
namespace {

// The table's time column, in seconds.
StatusOr<std::vector<double>> TimeColumn(const Table& table,
                                         const std::string& spec) {
  StatusOr<std::vector<int>> column =
      ResolveColumns(table, spec, 1, "--time_column");
  if (!column.ok()) return column.status();
  std::vector<double> time;
  for (size_t r = 0; r < table.num_rows(); ++r) {
    time.push_back(table.row(r)[(*column)[0]]);
  }
  return time;
}

StatusOr<Stream> ExtractStream(const Table& table, const std::string& xyz_spec,
                               const std::string& xyz_flag,
                               const std::string& time_spec) {
  StatusOr<std::vector<int>> xyz_columns =
      ResolveColumns(table, xyz_spec, 3, xyz_flag);
  if (!xyz_columns.ok()) return xyz_columns.status();
  Stream stream;
  stream.name = table.path;
  stream.lines = table.line_numbers;
  stream.xyz.resize(3, table.num_rows());
  for (size_t i = 0; i < table.num_rows(); ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      stream.xyz(axis, i) = table.row(i)[(*xyz_columns)[axis]];
    }
  }
  if (time_spec.empty()) return stream;
  StatusOr<std::vector<double>> time = TimeColumn(table, time_spec);
  if (!time.ok()) return time.status();
  stream.time = Eigen::Map<const Eigen::VectorXd>(time->data(), time->size());
  return stream;
}

// Shortest text that reads back as `seconds`.
std::string FormatSeconds(double seconds) {
  char text[32];
  return std::string(text,
                     std::to_chars(text, text + sizeof(text), seconds).ptr);
}

std::string Span(const Stream& stream) {
  return stream.name + " (" + FormatSeconds(stream.time[0]) + ".." +
         FormatSeconds(stream.time[stream.time.size() - 1]) + " s)";
}

// InvalidInput naming the first row whose time is not after the one before.
Status CheckIncreasing(const Table& table, const std::vector<double>& time) {
  const std::vector<int>& lines = table.line_numbers;
  for (size_t i = 1; i < time.size(); ++i) {
    if (!(time[i] > time[i - 1])) {
      return InvalidInput(table.path + ":" + std::to_string(lines[i]) +
                          ": time " + FormatSeconds(time[i]) +
                          " s is not after " + FormatSeconds(time[i - 1]) +
                          " s on line " + std::to_string(lines[i - 1]) +
                          "; times must be strictly increasing");
    }
  }
  return Status::Ok();
}

// InvalidInput unless the stream has a time per reading, finite and
// strictly increasing (or no times); readings counted from 0.
Status CheckStreamTimes(const Stream& stream) {
  const Eigen::VectorXd& time = stream.time;
  if (time.size() == 0) return Status::Ok();
  if (time.size() != stream.xyz.cols()) {
    return InvalidInput(stream.name + ": " + std::to_string(time.size()) +
                        " times for " + std::to_string(stream.xyz.cols()) +
                        " readings");
  }
  for (Eigen::Index i = 0; i < time.size(); ++i) {
    if (!std::isfinite(time[i])) {
      return InvalidInput(stream.name + ": the time of reading " +
                          std::to_string(i) + " is not finite");
    }
    if (i > 0 && !(time[i] > time[i - 1])) {
      return InvalidInput(stream.name + ": time " + FormatSeconds(time[i]) +
                          " s (reading " + std::to_string(i) +
                          ") is not after " + FormatSeconds(time[i - 1]) +
                          " s; times must be strictly increasing");
    }
  }
  return Status::Ok();
}

// The earliest of the longest strictly increasing subsequences of `time`:
// the most rows an increasing clock can keep, preferring earlier rows, so that
// a row whose time went back, or jumped ahead, costs only itself. O(n log n).
std::vector<size_t> IncreasingRows(const std::vector<double>& time) {
  const size_t n = time.size();
  // run[i]: the length of the longest increasing run that starts at row i;
  // heads[k]: the latest start time of a run of length k + 1 seen so far
  // (decreasing in k).
  std::vector<size_t> run(n);
  std::vector<double> heads;
  for (size_t i = n; i-- > 0;) {
    const auto at = std::lower_bound(heads.begin(), heads.end(), time[i],
                                     std::greater<double>());
    run[i] = static_cast<size_t>(at - heads.begin()) + 1;
    if (at == heads.end()) {
      heads.push_back(time[i]);
    } else {
      *at = time[i];
    }
  }
  std::vector<size_t> rows;
  for (size_t i = 0, need = heads.size(); i < n && need > 0; ++i) {
    if (run[i] == need && (rows.empty() || time[i] > time[rows.back()])) {
      rows.push_back(i);
      --need;
    }
  }
  return rows;
}

// Makes the table's times increase (see LoadRecording), counting in
// `recording` what was dropped.
Status OrderInTime(const InputOptions& options, Table* table,
                   Recording* recording) {
  if (options.time_column.empty()) return Status::Ok();
  StatusOr<std::vector<double>> time = TimeColumn(*table, options.time_column);
  if (!time.ok()) return time.status();
  const Status increasing = CheckIncreasing(*table, *time);
  if (increasing.ok() || options.strict_time) return increasing;
  const std::vector<size_t> kept = IncreasingRows(*time);
  const int dropped = static_cast<int>(table->num_rows() - kept.size());
  *table = table->Rows(kept);
  recording->dropped_time_order += dropped;
  const std::string& first = increasing.message();
  std::string& note = recording->time_order_note;
  note += (note.empty() ? "" : "; ") + std::to_string(dropped) +
          " rows dropped to keep the times increasing (first: " +
          first.substr(0, first.find(';')) + ")";
  return Status::Ok();
}

// The stream's reading at time t, linear between samples; t within its span.
Eigen::Vector3d Interpolate(const Stream& stream, double t) {
  return InterpolateReading(stream.time, stream.xyz, t);
}

// Both sensors from the same rows.
StatusOr<Recording> Pair(Stream mag, Stream acc) {
  if (acc.xyz.cols() != mag.xyz.cols()) {
    return InvalidInput(mag.name + " has " + std::to_string(mag.xyz.cols()) +
                        " readings and " + acc.name + " " +
                        std::to_string(acc.xyz.cols()) +
                        "; without accelerometer times they pair row by row");
  }
  Recording recording;
  recording.mag = std::move(mag.xyz);
  recording.acc = std::move(acc.xyz);
  recording.time = std::move(mag.time);
  recording.mag_lines = std::move(mag.lines);
  return recording;
}

// The accelerometer interpolated to each magnetometer time within its span.
StatusOr<Recording> Align(const Stream& mag, Stream acc) {
  if (mag.time.size() == 0) {
    return InvalidInput(mag.name + " has no times to align " + acc.name +
                        " to");
  }
  const Eigen::Index n = mag.time.size();
  const double first = acc.time[0], last = acc.time[acc.time.size() - 1];
  Recording recording;
  std::vector<int> kept;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (mag.time[i] < first || mag.time[i] > last) {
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
    recording.mag_lines.push_back(mag.lines[kept[k]]);
  }
  recording.inertial.acc = std::move(acc.xyz);
  recording.inertial.time = std::move(acc.time);
  return recording;
}

// The text columns the survey options name: the group column, then the
// --where column.
StatusOr<std::vector<std::string>> TextColumns(const InputOptions& options) {
  std::vector<std::string> names;
  if (!options.group_column.empty()) names.push_back(options.group_column);
  if (options.where.empty()) return names;
  const size_t equals = options.where.find('=');
  if (equals == 0 || equals == std::string::npos) {
    return InvalidInput("--where '" + options.where +
                        "' is not COLUMN=VALUE (e.g. device=BB)");
  }
  names.push_back(options.where.substr(0, equals));
  return names;
}

// Keeps the rows whose --where column (the table's last text column) is
// its value.
Status KeepWhere(const InputOptions& options, Table* table) {
  if (options.where.empty()) return Status::Ok();
  const std::string value = options.where.substr(options.where.find('=') + 1);
  const size_t column = table->text_columns.size() - 1;
  std::vector<size_t> rows;
  std::vector<std::string> seen;
  for (size_t r = 0; r < table->num_rows(); ++r) {
    const std::string& field = table->text_field(r, column);
    if (field == value) rows.push_back(r);
    if (seen.size() < 10 &&
        std::find(seen.begin(), seen.end(), field) == seen.end()) {
      seen.push_back(field);
    }
  }
  if (rows.empty()) {
    std::string values;
    for (const std::string& v : seen) values += (values.empty() ? "" : ", ") + v;
    return InvalidInput(table->path + ": no row matches --where '" +
                        options.where + "' (values: " + values + ")");
  }
  *table = table->Rows(rows);
  return Status::Ok();
}

// The gyroscope's file, interpolated to the accelerometer's times; the
// accelerometer's readings outside the gyroscope's span are dropped.
Status ReadGyroStream(const InputOptions& options, Recording* order,
                      Streams* streams) {
  Stream& acc = streams->acc;
  if (acc.time.size() == 0 || options.gyro_columns.empty()) {
    return InvalidInput("--gyro_input needs the accelerometer in a file of "
                        "its own (--acc_input, with --time_column) and "
                        "--gyro_columns");
  }
  StatusOr<Table> table = ReadTable(options.gyro_path);
  if (!table.ok()) return table.status();
  if (Status s = OrderInTime(options, &*table, order); !s.ok()) return s;
  StatusOr<Stream> gyro = ExtractStream(*table, options.gyro_columns,
                                        "--gyro_columns", options.time_column);
  if (!gyro.ok()) return gyro.status();
  if (Status s = CheckStreamTimes(*gyro); !s.ok()) return s;
  if (Status s = CheckStreamTimes(acc); !s.ok()) return s;
  if (gyro->time.size() == 0) {
    return InvalidInput(options.gyro_path + " has no readings");
  }
  gyro->time.array() += options.acc_time_offset;
  const double first = gyro->time[0], last = gyro->time[gyro->time.size() - 1];
  std::vector<int> kept;
  for (Eigen::Index k = 0; k < acc.time.size(); ++k) {
    if (acc.time[k] >= first && acc.time[k] <= last) kept.push_back(k);
  }
  if (kept.empty()) {
    return InvalidInput("no time overlap between " + Span(acc) + " and " +
                        Span(*gyro));
  }
  Stream inside{acc.name, Samples3(3, kept.size()),
                Eigen::VectorXd(kept.size()), {}};
  streams->gyro.resize(3, kept.size());
  for (size_t j = 0; j < kept.size(); ++j) {
    inside.xyz.col(j) = acc.xyz.col(kept[j]);
    inside.time[j] = acc.time[kept[j]];
    inside.lines.push_back(acc.lines[kept[j]]);
    streams->gyro.col(j) = Interpolate(*gyro, inside.time[j]);
  }
  acc = std::move(inside);
  return Status::Ok();
}

}  // namespace

StatusOr<Streams> ReadStreams(const InputOptions& options) {
  Streams streams;
  const bool one_file =
      options.acc_path.empty() || options.acc_path == options.mag_path;
  if (!one_file && !(options.group_column.empty() && options.where.empty())) {
    return InvalidInput("--group_column and --where need both sensors in one "
                        "file (survey shots), not --acc_input");
  }
  StatusOr<std::vector<std::string>> text = TextColumns(options);
  if (!text.ok()) return text.status();
  StatusOr<Table> mag_table = ReadTable(options.mag_path, *text);
  if (!mag_table.ok()) return mag_table.status();
  if (Status s = KeepWhere(options, &*mag_table); !s.ok()) return s;
  Recording order;  // what ordering the tables in time dropped
  if (Status s = OrderInTime(options, &*mag_table, &order); !s.ok()) return s;
  StatusOr<Stream> mag = ExtractStream(*mag_table, options.mag_columns,
                                       "--mag_columns", options.time_column);
  if (!mag.ok()) return mag.status();
  streams.mag = std::move(*mag);
  if (!options.group_column.empty()) {
    for (size_t r = 0; r < mag_table->num_rows(); ++r) {
      const std::string& group = mag_table->text_field(r, 0);
      streams.group.push_back(group == options.free_group ? "" : group);
    }
  }
  if (!one_file && options.time_column.empty()) {
    return InvalidInput(options.mag_path + " and " + options.acc_path +
                        " are separate files; pass --time_column (a name or "
                        "0-based index) to align them in time");
  }
  if (!std::isfinite(options.acc_time_offset) ||
      (one_file && options.acc_time_offset != 0.0)) {
    return InvalidInput("--acc_time_offset must be finite and needs the "
                        "accelerometer in a file of its own (--acc_input)");
  }
  StatusOr<Table> acc_file = one_file ? Table() : ReadTable(options.acc_path);
  if (!acc_file.ok()) return acc_file.status();
  if (!one_file) {
    if (Status s = OrderInTime(options, &*acc_file, &order); !s.ok()) return s;
  }
  const Table& acc_table = one_file ? *mag_table : *acc_file;
  StatusOr<Stream> acc =
      ExtractStream(acc_table, options.acc_columns, "--acc_columns",
                    one_file ? "" : options.time_column);
  if (!acc.ok()) return acc.status();
  streams.acc = std::move(*acc);
  streams.acc.time.array() += options.acc_time_offset;
  if (!options.gyro_path.empty()) {
    if (Status s = ReadGyroStream(options, &order, &streams); !s.ok()) return s;
  } else if (!options.gyro_columns.empty()) {
    StatusOr<Stream> gyro =
        ExtractStream(acc_table, options.gyro_columns, "--gyro_columns", "");
    if (!gyro.ok()) return gyro.status();
    streams.gyro = std::move(gyro->xyz);
  }
  streams.dropped_time_order = order.dropped_time_order;
  streams.time_order_note = order.time_order_note;
  return streams;
}

StatusOr<Recording> PairStreams(Streams streams) {
  for (const Stream* stream : {&streams.mag, &streams.acc}) {
    if (Status s = CheckStreamTimes(*stream); !s.ok()) return s;
  }
  const bool own_times = streams.acc.time.size() > 0;
  const Eigen::Index inertial_count =
      own_times ? streams.acc.xyz.cols() : streams.mag.xyz.cols();
  if (streams.gyro.size() != 0 && streams.gyro.cols() != inertial_count) {
    return InvalidInput(streams.acc.name + ": " +
                        std::to_string(streams.gyro.cols()) +
                        " gyroscope readings for " +
                        std::to_string(inertial_count) +
                        " accelerometer readings");
  }
  StatusOr<Recording> recording =
      own_times ? Align(streams.mag, std::move(streams.acc))
                : Pair(std::move(streams.mag), std::move(streams.acc));
  if (!recording.ok()) return recording;
  if (streams.gyro.size() != 0) {
    InertialStream& inertial = recording->inertial;
    if (inertial.acc.size() == 0) {
      inertial.acc = recording->acc;
      inertial.time = recording->time;
    }
    inertial.gyro = std::move(streams.gyro);
  }
  recording->dropped_time_order = streams.dropped_time_order;
  recording->time_order_note = std::move(streams.time_order_note);
  for (const std::string& name : streams.group) {
    std::vector<std::string>& names = recording->group_names;
    if (name.empty()) {
      recording->group.push_back(-1);
      continue;
    }
    const auto at = std::find(names.begin(), names.end(), name);
    recording->group.push_back(static_cast<int>(at - names.begin()));
    if (at == names.end()) names.push_back(name);
  }
  return recording;
}

StatusOr<Recording> LoadRecording(const InputOptions& options) {
  StatusOr<Streams> streams = ReadStreams(options);
  if (!streams.ok()) return streams.status();
  return PairStreams(std::move(*streams));
}

Status CheckFiniteReadings(const Calibration& c, const Recording& recording,
                           const std::string& path) {
  const Samples3 v_m = c.mag.Apply(recording.mag);
  const Samples3 v_a = c.acc.Apply(recording.acc);
  for (int i = 0; i < v_m.cols(); ++i) {
    if (!std::isfinite(recording.mag.col(i).norm()) ||
        !std::isfinite(recording.acc.col(i).norm()) ||
        !std::isfinite(v_m.col(i).norm()) || !std::isfinite(v_a.col(i).norm())) {
      return InvalidInput(
          path + ":" + std::to_string(recording.mag_lines[i]) +
          ": the calibrated reading overflows (raw values too large)");
    }
  }
  return Status::Ok();
}

}  // namespace fieldcal::io
