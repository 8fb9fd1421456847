#include "fieldcal/io/table.h"

#include <algorithm>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fieldcal::io {
namespace {

constexpr char kSpaces[] = " \t\r\v\f";
constexpr char kWhitespaceDelimiter = ' ';  // stands for runs of whitespace
constexpr char kUtf8ByteOrderMark[] = "\xEF\xBB\xBF";
constexpr size_t kMaxQuotedField = 32;

std::string Trim(const std::string& s) {
  const size_t first = s.find_first_not_of(kSpaces);
  if (first == std::string::npos) return "";
  return s.substr(first, s.find_last_not_of(kSpaces) - first + 1);
}

char DetectDelimiter(const std::string& line) {
  for (const char delimiter : {',', ';', '\t'}) {
    if (line.find(delimiter) != std::string::npos) return delimiter;
  }
  return kWhitespaceDelimiter;
}

std::vector<std::string> SplitFields(const std::string& line, char delimiter) {
  std::vector<std::string> fields;
  if (delimiter == kWhitespaceDelimiter) {
    size_t begin = line.find_first_not_of(kSpaces);
    while (begin != std::string::npos) {
      const size_t end = line.find_first_of(kSpaces, begin);
      fields.push_back(line.substr(begin, end - begin));
      begin = line.find_first_not_of(kSpaces, end);
    }
    return fields;
  }
  size_t begin = 0;
  while (true) {
    const size_t end = line.find(delimiter, begin);
    fields.push_back(Trim(line.substr(begin, end - begin)));
    if (end == std::string::npos) return fields;
    begin = end + 1;
  }
}

// True if the whole of `field` is one number (strtod syntax, "C" locale: the
// apps never call setlocale). NaN and infinities count as numbers here.
bool ParseNumber(const std::string& field, double* value) {
  if (field.empty() || std::strchr(kSpaces, field[0]) != nullptr) return false;
  const char* begin = field.c_str();
  char* end = nullptr;
  *value = std::strtod(begin, &end);
  return end == begin + field.size();
}

bool AllNumbers(const std::vector<std::string>& fields) {
  double unused;
  for (const std::string& field : fields) {
    if (!ParseNumber(field, &unused)) return false;
  }
  return true;
}

// `field` fit for a one-line message: unprintable bytes as '?', truncated.
std::string Quoted(const std::string& field) {
  std::string shown = field.substr(0, kMaxQuotedField);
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

}  // namespace

StatusOr<Table> ReadTable(const std::string& path) {
  std::error_code ignored;
  if (std::filesystem::is_directory(path, ignored)) {
    return IoError(path + ": cannot open: is a directory");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path + ": cannot open: " + std::strerror(errno));
  std::ostringstream contents;
  contents << in.rdbuf();
  if (in.bad()) return IoError(path + ": cannot read");
  return ParseTable(contents.str(), path);
}

StatusOr<Table> ParseTable(const std::string& contents,
                           const std::string& path) {
  std::istringstream in(contents);
  Table table;
  table.path = path;
  char delimiter = 0;  // 0 until the first content line
  size_t width = 0;
  std::string line;
  for (int line_number = 1; std::getline(in, line); ++line_number) {
    if (line_number == 1 && line.rfind(kUtf8ByteOrderMark, 0) == 0) {
      line.erase(0, std::strlen(kUtf8ByteOrderMark));
    }
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string content = Trim(line);
    if (content.empty() || content[0] == '#') continue;

    if (delimiter == 0) delimiter = DetectDelimiter(content);
    std::vector<std::string> fields = SplitFields(content, delimiter);
    if (width == 0) {
      width = fields.size();
      if (!AllNumbers(fields)) {
        table.header = std::move(fields);
        continue;
      }
    }
    if (fields.size() != width) {
      return InvalidInput(At(path, line_number) + "expected " +
                          std::to_string(width) + " fields, found " +
                          std::to_string(fields.size()));
    }
    std::vector<double> row(width);
    for (size_t i = 0; i < width; ++i) {
      const auto field = [&] {
        return At(path, line_number) + "field " + std::to_string(i + 1);
      };
      if (!ParseNumber(fields[i], &row[i])) {
        return InvalidInput(field() + " " + Quoted(fields[i]) +
                            " is not a number");
      }
      if (!std::isfinite(row[i])) {
        return InvalidInput(field() + " is NaN or infinite");
      }
    }
    table.rows.push_back(std::move(row));
    table.line_numbers.push_back(line_number);
  }
  if (width == 0) return InvalidInput(path + ": file is empty");
  if (table.rows.empty()) {
    return InvalidInput(path + ": header only, no data rows");
  }
  return table;
}

StatusOr<std::vector<int>> ResolveColumns(const Table& table,
                                          const std::string& spec, int count,
                                          const std::string& flag) {
  const std::string source =
      (flag.empty() ? "column spec" : flag) + " '" + spec + "'";
  const std::vector<std::string> entries = SplitFields(spec, ',');
  if (static_cast<int>(entries.size()) != count) {
    return InvalidInput(table.path + ": " + source + " gives " +
                        std::to_string(entries.size()) + " columns, expected " +
                        std::to_string(count));
  }
  const int width = static_cast<int>(
      !table.header.empty() ? table.header.size()
                            : (table.rows.empty() ? 0 : table.rows[0].size()));
  std::vector<int> columns;
  for (const std::string& entry : entries) {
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
