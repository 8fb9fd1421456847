#include "fieldcal/io/table.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string_view>

namespace fieldcal::io {
namespace {

constexpr char kWhitespaceDelimiter = ' ';  // stands for runs of whitespace
constexpr std::string_view kUtf8ByteOrderMark = "\xEF\xBB\xBF";
constexpr size_t kMaxQuotedField = 32;
// Bytes read at a time: a block that stays in cache (and below malloc's
// mmap threshold), so that no copy of the whole file is made.
constexpr size_t kReadBlock = 1 << 16;

// The characters trimmed from lines and fields: " \t\r\v\f".
bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

std::string_view Trim(std::string_view s) {
  size_t first = 0, last = s.size();
  while (first < last && IsSpace(s[first])) ++first;
  while (last > first && IsSpace(s[last - 1])) --last;
  return s.substr(first, last - first);
}

char DetectDelimiter(std::string_view line) {
  for (const char delimiter : {',', ';', '\t'}) {
    if (line.find(delimiter) != std::string_view::npos) return delimiter;
  }
  return kWhitespaceDelimiter;
}

// The fields of `line` into `fields` (reused, so that no line allocates).
void SplitFields(std::string_view line, char delimiter,
                 std::vector<std::string_view>* fields) {
  fields->clear();
  const char* at = line.data();
  const char* const end = at + line.size();
  if (delimiter == kWhitespaceDelimiter) {
    while (true) {
      while (at != end && IsSpace(*at)) ++at;
      if (at == end) return;
      const char* const begin = at;
      while (at != end && !IsSpace(*at)) ++at;
      fields->emplace_back(begin, at - begin);
    }
  }
  while (true) {
    const void* found = std::memchr(at, delimiter, end - at);
    const char* const stop = found ? static_cast<const char*>(found) : end;
    fields->push_back(Trim(std::string_view(at, stop - at)));
    if (stop == end) return;
    at = stop + 1;
  }
}

// strtod on a copy of `field`: the syntax ParseNumber keeps.
bool ParseWithStrtod(std::string_view field, double* value) {
  if (field.empty() || IsSpace(field[0])) return false;
  const std::string copy(field);
  char* end = nullptr;
  *value = std::strtod(copy.c_str(), &end);
  return end == copy.c_str() + copy.size();
}

// The end of the number that starts at `begin`, its value in `value`; nullptr
// if from_chars reads none. from_chars reads strtod's syntax but for a leading
// '+' (skipped here) and hex, and reports overflow and underflow rather than
// giving strtod's value.
const char* ReadNumber(const char* begin, const char* end, double* value) {
  if (end - begin > 1 && begin[0] == '+' && begin[1] != '-') ++begin;
  const auto [stop, error] = std::from_chars(begin, end, *value);
  return error == std::errc() ? stop : nullptr;
}

// True if the whole of `field` is one number (strtod syntax, "C" locale: the
// apps never call setlocale). NaN and infinities count as numbers here. What
// ReadNumber does not read in full (hex, overflow, underflow, junk) goes to
// strtod.
bool ParseNumber(std::string_view field, double* value) {
  const char* const end = field.data() + field.size();
  if (ReadNumber(field.data(), end, value) == end) return true;
  return ParseWithStrtod(field, value);
}

// The common line, `width` finite numbers ReadNumber reads, into `row`, read
// without splitting it; false for any other line, which the caller then reads
// field by field (so that it gives the same values and the same errors).
bool ParsePlainRow(std::string_view line, char delimiter, size_t width,
                   double* row) {
  const char* at = line.data();
  const char* const end = at + line.size();
  const bool runs = delimiter == kWhitespaceDelimiter;
  const auto pad = [&](char c) {
    return IsSpace(c) && (runs || c != delimiter);
  };
  for (size_t i = 0; i < width; ++i) {
    while (at != end && pad(*at)) ++at;
    at = ReadNumber(at, end, &row[i]);
    if (at == nullptr || !std::isfinite(row[i])) return false;
    if (runs) {
      if (at != end && !IsSpace(*at)) return false;
      continue;
    }
    while (at != end && pad(*at)) ++at;
    if (at == end) return i + 1 == width;
    if (*at != delimiter || i + 1 == width) return false;
    ++at;
  }
  return at == end;
}

bool AllNumbers(const std::vector<std::string_view>& fields) {
  double unused;
  for (const std::string_view field : fields) {
    if (!ParseNumber(field, &unused)) return false;
  }
  return true;
}

// `field` fit for a one-line message: unprintable bytes as '?', truncated.
std::string Quoted(std::string_view field) {
  std::string shown(field.substr(0, kMaxQuotedField));
  for (char& c : shown) {
    if (c < 0x20 || c > 0x7e) c = '?';
  }
  return "'" + shown + (field.size() > kMaxQuotedField ? "...'" : "'");
}

std::string At(const std::string& path, int line) {
  return path + ":" + std::to_string(line) + ": ";
}

std::string Join(const std::vector<std::string>& names) {
  std::string joined;
  for (const std::string& name : names) {
    joined += (joined.empty() ? "" : ", ") + name;
  }
  return joined;
}

// An open file, closed when it goes.
using File = std::unique_ptr<std::FILE, int (*)(std::FILE*)>;

StatusOr<File> Open(const std::string& path) {
  std::error_code ignored;
  if (std::filesystem::is_directory(path, ignored)) {
    return IoError(path + ": cannot open: is a directory");
  }
  File file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) return IoError(path + ": cannot open: " + std::strerror(errno));
  return file;
}

// The table, one line at a time, from text given whole or in blocks.
class TableParser {
 public:
  /// `size_hint`: the bytes the text will have in all (0: unknown), to
  /// reserve the rows once.
  TableParser(const std::string& path, size_t size_hint,
              const std::vector<std::string>& text_columns)
      : size_hint_(size_hint), text_names_(text_columns) {
    table_.path = path;
  }

  /// Adds the complete lines of `text`, each ended by '\n', and with
  /// `at_end` the rest too (a leading BOM left out by the caller); returns
  /// how many bytes it used, or the first line's error.
  StatusOr<size_t> AddLines(std::string_view text, bool at_end);

  StatusOr<Table> Finish() {
    if (table_.width == 0) return InvalidInput(table_.path + ": file is empty");
    if (table_.line_numbers.empty()) {
      return InvalidInput(table_.path + ": header only, no data rows");
    }
    return std::move(table_);
  }

 private:
  Status AddLine(std::string_view line);
  // The text columns' indices from the header, or why not.
  Status FindTextColumns();
  // Room for the rows expected after the first, `line_size` bytes each.
  void ReserveRows(size_t line_size);
  // A data line field by field: its values into `row`, or the error.
  Status ParseFields(std::string_view content, double* row);

  Table table_;
  const size_t size_hint_;
  const std::vector<std::string> text_names_;
  size_t bytes_seen_ = 0;
  int line_number_ = 0;
  char delimiter_ = 0;  // 0 until the first content line
  std::vector<std::string_view> fields_;
};

StatusOr<size_t> TableParser::AddLines(std::string_view text, bool at_end) {
  size_t begin = 0;
  while (begin < text.size()) {
    const void* found =
        std::memchr(text.data() + begin, '\n', text.size() - begin);
    if (found == nullptr && !at_end) break;
    const size_t end =
        found ? static_cast<const char*>(found) - text.data() : text.size();
    if (Status s = AddLine(text.substr(begin, end - begin)); !s.ok()) return s;
    begin = end + 1;
  }
  const size_t used = std::min(begin, text.size());
  bytes_seen_ += used;
  return used;
}

void TableParser::ReserveRows(size_t line_size) {
  if (size_hint_ <= bytes_seen_) return;
  const size_t rows = (size_hint_ - bytes_seen_) / (line_size + 1) + 1;
  table_.values.reserve(rows * table_.width);
  table_.line_numbers.reserve(rows);
}

Status TableParser::AddLine(std::string_view line) {
  ++line_number_;
  const std::string_view content = Trim(line);
  if (content.empty() || content[0] == '#') return Status::Ok();
  if (delimiter_ == 0) delimiter_ = DetectDelimiter(content);
  if (table_.width == 0) {
    SplitFields(content, delimiter_, &fields_);
    table_.width = fields_.size();
    if (!AllNumbers(fields_)) {
      table_.header.assign(fields_.begin(), fields_.end());
      return FindTextColumns();
    }
    if (Status s = FindTextColumns(); !s.ok()) return s;
  }
  std::vector<double>& values = table_.values;
  if (values.empty()) ReserveRows(line.size());
  values.resize(values.size() + table_.width);
  double* const row = values.data() + values.size() - table_.width;
  if (!table_.text_columns.empty() ||
      !ParsePlainRow(content, delimiter_, table_.width, row)) {
    if (Status s = ParseFields(content, row); !s.ok()) return s;
  }
  table_.line_numbers.push_back(line_number_);
  return Status::Ok();
}

Status TableParser::FindTextColumns() {
  for (const std::string& name : text_names_) {
    const auto at =
        std::find(table_.header.begin(), table_.header.end(), name);
    if (at == table_.header.end()) {
      return InvalidInput(
          table_.path + ": no column named '" + name + "'" +
          (table_.header.empty() ? " (the file has no header row)"
                                 : " (columns: " + Join(table_.header) + ")"));
    }
    table_.text_columns.push_back(static_cast<int>(at - table_.header.begin()));
  }
  return Status::Ok();
}

Status TableParser::ParseFields(std::string_view content, double* row) {
  const int line_number = line_number_;
  SplitFields(content, delimiter_, &fields_);
  const std::string& path = table_.path;
  if (fields_.size() != table_.width) {
    return InvalidInput(At(path, line_number) + "expected " +
                        std::to_string(table_.width) + " fields, found " +
                        std::to_string(fields_.size()));
  }
  for (const int column : table_.text_columns) {
    table_.text.emplace_back(fields_[column]);
  }
  for (size_t i = 0; i < table_.width; ++i) {
    const auto field = [&] {
      return At(path, line_number) + "field " + std::to_string(i + 1) +
             (table_.header.empty() ? ""
                                    : " (" + Quoted(table_.header[i]) + ")");
    };
    const std::vector<int>& text = table_.text_columns;
    if (std::find(text.begin(), text.end(), static_cast<int>(i)) !=
        text.end()) {
      row[i] = NAN;
      continue;
    }
    if (!ParseNumber(fields_[i], &row[i])) {
      // Text on the first row under a header: a column of names (a
      // survey file's instrument or group), not a damaged number.
      const bool text_column =
          !table_.header.empty() && table_.line_numbers.empty();
      return InvalidInput(
          field() + " " + Quoted(fields_[i]) + " is not a number" +
          (text_column ? "; a column of text is read only where a flag "
                         "names it (--where " +
                             table_.header[i] + "=VALUE, --group_column)"
                       : ""));
    }
    if (!std::isfinite(row[i])) {
      return InvalidInput(field() + " is NaN or infinite");
    }
  }
  return Status::Ok();
}

}  // namespace

Table Table::Rows(const std::vector<size_t>& rows) const {
  Table kept;
  kept.path = path;
  kept.header = header;
  kept.width = width;
  kept.text_columns = text_columns;
  for (size_t r : rows) {
    kept.values.insert(kept.values.end(), row(r), row(r) + width);
    kept.line_numbers.push_back(line_numbers[r]);
    for (size_t k = 0; k < text_columns.size(); ++k) {
      kept.text.push_back(text_field(r, k));
    }
  }
  return kept;
}

StatusOr<Table> ReadTable(const std::string& path,
                          const std::vector<std::string>& text_columns) {
  StatusOr<File> file = Open(path);
  if (!file.ok()) return file.status();
  std::error_code unknown;
  const std::uintmax_t size = std::filesystem::file_size(path, unknown);
  TableParser parser(path, unknown ? 0 : size, text_columns);
  // Block by block; a line cut by a block's end is carried to the next one
  // (the buffer grows for a line longer than itself).
  std::string buffer(kReadBlock, '\0');
  size_t carried = 0;
  for (bool first = true;; first = false) {
    if (carried == buffer.size()) buffer.resize(2 * buffer.size());
    const size_t wanted = buffer.size() - carried;
    const size_t got = std::fread(&buffer[carried], 1, wanted, file->get());
    if (std::ferror(file->get())) return IoError(path + ": cannot read");
    const bool at_end = got < wanted;
    std::string_view text(buffer.data(), carried + got);
    if (first && text.substr(0, 3) == kUtf8ByteOrderMark) text.remove_prefix(3);
    StatusOr<size_t> used = parser.AddLines(text, at_end);
    if (!used.ok()) return used.status();
    if (at_end) return parser.Finish();
    carried = text.size() - *used;
    std::memmove(buffer.data(), text.data() + *used, carried);
  }
}

StatusOr<Table> ParseTable(std::string_view contents, const std::string& path,
                           const std::vector<std::string>& text_columns) {
  if (contents.substr(0, 3) == kUtf8ByteOrderMark) contents.remove_prefix(3);
  TableParser parser(path, contents.size(), text_columns);
  if (StatusOr<size_t> used = parser.AddLines(contents, true); !used.ok()) {
    return used.status();
  }
  return parser.Finish();
}

StatusOr<std::vector<int>> ResolveColumns(const Table& table,
                                          const std::string& spec, int count,
                                          const std::string& flag) {
  const std::string source =
      (flag.empty() ? "column spec" : flag) + " '" + spec + "'";
  std::vector<std::string_view> entries;
  SplitFields(spec, ',', &entries);
  if (static_cast<int>(entries.size()) != count) {
    return InvalidInput(table.path + ": " + source + " gives " +
                        std::to_string(entries.size()) + " columns, expected " +
                        std::to_string(count));
  }
  const int width = static_cast<int>(
      table.header.empty() ? table.width : table.header.size());
  std::vector<int> columns;
  for (const std::string_view field : entries) {
    const std::string entry(field);
    int index = 0;
    const char* end = entry.data() + entry.size();
    const auto [parsed_end, error] = std::from_chars(entry.data(), end, index);
    if (error == std::errc() && parsed_end == end) {
      if (index < 0 || index >= width) {
        return InvalidInput(table.path + ": column index " + entry + " in " +
                            source + " is out of range; the file has " +
                            std::to_string(width) + " columns (0.." +
                            std::to_string(width - 1) + ")");
      }
      columns.push_back(index);
      continue;
    }
    if (table.header.empty()) {
      std::string example = flag.empty() ? "" : flag + " ";
      for (int i = 0; i < count; ++i) {
        example += (i > 0 ? "," : "") + std::to_string(count == 1 ? i : i + 1);
      }
      return InvalidInput(table.path +
                          ": has no header row; give columns by 0-based "
                          "index, e.g. " +
                          example);
    }
    std::vector<int> matches;
    for (int i = 0; i < width; ++i) {
      if (table.header[i] == entry) matches.push_back(i);
    }
    if (matches.empty()) {
      return InvalidInput(table.path + ": no column named '" + entry +
                          "' (columns: " + Join(table.header) + ")");
    }
    if (matches.size() > 1) {
      return InvalidInput(table.path + ": " + std::to_string(matches.size()) +
                          " columns are named '" + entry +
                          "'; give columns by 0-based index");
    }
    columns.push_back(matches[0]);
  }
  for (const int column : columns) {
    const std::vector<int>& text = table.text_columns;
    if (std::find(text.begin(), text.end(), column) != text.end()) {
      return InvalidInput(table.path + ": " + source + " names column " +
                          std::to_string(column) + ", which holds text");
    }
  }
  for (size_t i = 1; i < columns.size(); ++i) {
    if (std::find(columns.begin(), columns.begin() + i, columns[i]) !=
        columns.begin() + i) {
      return InvalidInput(table.path + ": " + source + " names column " +
                          std::to_string(columns[i]) +
                          " twice; each axis needs a column of its own");
    }
  }
  return columns;
}

}  // namespace fieldcal::io
