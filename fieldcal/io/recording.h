// A recording: simultaneous magnetometer and accelerometer readings, read from
// one table or aligned in time from two.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "fieldcal/estimator/recording.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal::io {

/// Where the readings are. Column specs are header names or 0-based indices
/// (see ResolveColumns).
struct InputOptions {
  /// Table holding the magnetometer readings.
  std::string mag_path;
  /// Table holding the accelerometer readings; empty: the same as mag_path.
  std::string acc_path;
  /// The three magnetometer columns.
  std::string mag_columns = "mx,my,mz";
  /// The three accelerometer columns.
  std::string acc_columns = "ax,ay,az";
  /// Time column, in seconds, in each file; empty: none. Required when the
  /// sensors are in two files.
  std::string time_column;
  /// Gyroscope columns in the accelerometer's table, or in gyro_path's;
  /// empty: none.
  std::string gyro_columns;
  /// Table holding the gyroscope readings at their own times (time_column,
  /// on the accelerometer's clock); empty: none, or in the accelerometer's.
  /// Needs acc_path: the gyroscope is interpolated to the accelerometer's
  /// times, and the accelerometer's readings outside its span are dropped.
  std::string gyro_path;
  /// Seconds added to the accelerometer's times before the two files are
  /// aligned (positive: its readings were taken later than its clock says,
  /// as when the magnetometer's stream lags); two files only.
  double acc_time_offset = 0.0;
  /// true: a row whose time is not after the one before is an error; false:
  /// the fewest rows are dropped that leave the times increasing.
  bool strict_time = false;
  /// Survey shots (one file, both sensors): the column whose equal values
  /// mark shots pointed in one direction; empty: none. Its value
  /// `free_group`, or an empty field, marks a shot of no group.
  std::string group_column;
  std::string free_group = "free";
  /// "COLUMN=VALUE": only the rows whose text COLUMN is VALUE (one file of
  /// several devices); empty: every row.
  std::string where;
};

/// The readings (fieldcal/estimator/recording.h) and where they came from.
struct Recording : fieldcal::Recording {
  /// 1-based line of each sample in the magnetometer file.
  std::vector<int> mag_lines;
  /// Magnetometer samples dropped for lying outside the accelerometer's span.
  int dropped_outside_overlap = 0;
  /// Rows dropped, over both files, so that the times increase (out of order
  /// or repeated), and what was dropped where ("" for none).
  int dropped_time_order = 0;
  std::string time_order_note;
};

/// One sensor's readings in time order, as read from a table or handed in
/// by a caller (the Python module).
struct Stream {
  std::string name;        ///< names the source in messages (the file's path)
  Samples3 xyz;            ///< one reading per column
  Eigen::VectorXd time;    ///< seconds; empty: none
  /// Where each reading is in its source: a file's 1-based line (the
  /// Python module: the array's 0-based row).
  std::vector<int> lines;
};

/// Both sensors' readings before they are paired. With `acc.time` empty the
/// accelerometer's readings are the magnetometer's rows' (one table);
/// otherwise they are a stream of their own, at their own times.
struct Streams {
  Stream mag;
  Stream acc;
  Samples3 gyro;  ///< the accelerometer's table's gyroscope; empty: none
  /// Per magnetometer row, its group_column field; empty: no such column.
  std::vector<std::string> group;
  /// What ReadStreams dropped to keep the times increasing (as in
  /// Recording).
  int dropped_time_order = 0;
  std::string time_order_note;
};

/// What LoadRecording reads: each table's rows in time order (see below),
/// the accelerometer's times shifted by acc_time_offset.
StatusOr<Streams> ReadStreams(const InputOptions& options);

/// The recording of two streams, as LoadRecording makes it: the rows paired
/// as they are (`acc.time` empty: as many accelerometer as magnetometer
/// readings), or the accelerometer interpolated linearly to each
/// magnetometer time within its span, the magnetometer readings outside it
/// dropped and counted. Times must be finite and strictly increasing, as
/// many as the readings: InvalidInput naming the stream and the reading.
StatusOr<Recording> PairStreams(Streams streams);

/// Reads the recording (ReadStreams, then PairStreams). From one file, both
/// sensors come from the same rows.
/// From two, each needs a time column; the accelerometer
/// is interpolated linearly to each magnetometer time, and magnetometer
/// samples outside the accelerometer's time span are dropped. The
/// accelerometer's own stream is kept in `inertial` when it comes from a file
/// of its own or with gyroscope columns. A time column must increase: rows
/// out of order or repeated (a duplicated row, a clock that jumped) are
/// dropped, the fewest that leave it increasing, and counted; with
/// `strict_time` they are an error naming the line.
StatusOr<Recording> LoadRecording(const InputOptions& options);

/// InvalidInput naming the first line of `path`, the magnetometer file the
/// recording was read from, whose raw or calibrated (by `c`) reading has no
/// finite norm (a raw value too large), else ok.
Status CheckFiniteReadings(const Calibration& c, const Recording& recording,
                           const std::string& path);

}  // namespace fieldcal::io
