// Delimited numeric tables: the text files the sensors are read from.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "fieldcal/estimator/status.h"

namespace fieldcal::io {

/// A numeric table read from a delimited text file.
struct Table {
  std::string path;                 ///< the file it was read from
  std::vector<std::string> header;  ///< column names; empty if none
  size_t width = 0;                 ///< values in each row
  std::vector<double> values;       ///< the data rows, one after another
  std::vector<int> line_numbers;    ///< 1-based source line of each row
  /// Columns read as text (their values are NaN), in the order asked for,
  /// and their fields, row after row.
  std::vector<int> text_columns;
  std::vector<std::string> text;

  size_t num_rows() const { return line_numbers.size(); }
  /// The `width` values of row `r`.
  const double* row(size_t r) const { return values.data() + r * width; }
  /// Row `r`'s field of text column `k` (an index into text_columns).
  const std::string& text_field(size_t r, size_t k) const {
    return text[r * text_columns.size() + k];
  }
  /// The rows listed, in that order.
  Table Rows(const std::vector<size_t>& rows) const;
};

/// Reads a table of finite numbers, but for the columns named in
/// `text_columns` (header names; the file needs a header then), read as text. The delimiter (comma, else semicolon,
/// else tab, else runs of whitespace) is taken from the first line that is
/// neither blank nor a '#' comment; that line is a header if any of its fields
/// is not a number. Errors name the file, the line and the 1-based field.
StatusOr<Table> ReadTable(const std::string& path,
                          const std::vector<std::string>& text_columns = {});

/// The same from the text of a file; `path` only names it, in the table and
/// in the messages. ReadTable reads the file block by block into this parser.
StatusOr<Table> ParseTable(std::string_view contents, const std::string& path,
                           const std::vector<std::string>& text_columns = {});

/// Column indices of `table` given by `spec`: `count` comma-separated entries,
/// each a header name or a 0-based index ("mx,my,mz" or "1,2,3"). `flag`, the
/// command-line flag that gave `spec` (e.g. "--mag_columns"), is named in the
/// error messages if non-empty.
StatusOr<std::vector<int>> ResolveColumns(const Table& table,
                                          const std::string& spec, int count,
                                          const std::string& flag = "");

}  // namespace fieldcal::io
