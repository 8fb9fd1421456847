#include "fieldcal/io/manifest.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace fieldcal::io {
namespace {

const char* const kColumns[] = {"device", "input", "acc_input", "flags"};

// The cells of one comma-separated line; InvalidInput for a quote left open
// or text after a closing quote.
StatusOr<std::vector<std::string>> SplitCells(const std::string& line,
                                              const std::string& where) {
  std::vector<std::string> cells(1);
  bool quoted = false, closed = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c != '"') {
        cells.back() += c;
      } else if (i + 1 < line.size() && line[i + 1] == '"') {
        cells.back() += '"';
        ++i;
      } else {
        quoted = false;
        closed = true;
      }
    } else if (c == ',') {
      cells.emplace_back();
      closed = false;
    } else if (closed) {
      return InvalidInput(where + ": text after a closing quote");
    } else if (c == '"' && cells.back().empty()) {
      quoted = true;
    } else {
      cells.back() += c;
    }
  }
  if (quoted) return InvalidInput(where + ": a quote is not closed");
  return cells;
}

std::string Trim(const std::string& s) {
  const size_t begin = s.find_first_not_of(" \t\r");
  if (begin == std::string::npos) return "";
  return s.substr(begin, s.find_last_not_of(" \t\r") - begin + 1);
}

bool ValidName(const std::string& name) {
  return !name.empty() && name[0] != '.' && name != "summary" &&
         std::all_of(name.begin(), name.end(), [](char c) {
           return std::isalnum(static_cast<unsigned char>(c)) || c == '.' ||
                  c == '_' || c == '-';
         });
}

std::vector<std::string> SplitWhiteSpace(const std::string& text) {
  std::istringstream in(text);
  std::vector<std::string> words;
  for (std::string word; in >> word;) words.push_back(word);
  return words;
}

// Column index of each name in kColumns (-1: absent) from the header.
StatusOr<std::map<std::string, int>> HeaderColumns(
    const std::vector<std::string>& header, const std::string& where) {
  std::map<std::string, int> columns;
  for (const char* name : kColumns) columns[name] = -1;
  for (size_t i = 0; i < header.size(); ++i) {
    const std::string name = Trim(header[i]);
    auto it = columns.find(name);
    if (it == columns.end()) {
      return InvalidInput(where + ": unknown column '" + name +
                          "' (the columns are device, input, acc_input, "
                          "flags)");
    }
    if (it->second >= 0) {
      return InvalidInput(where + ": column '" + name + "' twice");
    }
    it->second = static_cast<int>(i);
  }
  for (const char* name : {"device", "input"}) {
    if (columns[name] < 0) {
      return InvalidInput(where + ": no column '" + name +
                          "' (the header must name device and input)");
    }
  }
  return columns;
}

}  // namespace

StatusOr<std::vector<ManifestDevice>> ParseManifest(const std::string& text,
                                                    const std::string& path) {
  namespace fs = std::filesystem;
  const fs::path folder = fs::path(path).parent_path();
  const auto resolved = [&](const std::string& file) {
    return file.empty() || fs::path(file).is_absolute()
               ? file
               : (folder / file).lexically_normal().string();
  };
  std::istringstream lines(text);
  std::map<std::string, int> columns;
  std::map<std::string, int> first_line;  // of each device name
  std::vector<ManifestDevice> devices;
  int number = 0;
  for (std::string line; std::getline(lines, line);) {
    ++number;
    const std::string where = path + ":" + std::to_string(number);
    if (Trim(line).empty() || Trim(line)[0] == '#') continue;
    StatusOr<std::vector<std::string>> cells = SplitCells(line, where);
    if (!cells.ok()) return cells.status();
    if (columns.empty()) {
      StatusOr<std::map<std::string, int>> header =
          HeaderColumns(*cells, where);
      if (!header.ok()) return header.status();
      columns = *header;
      continue;
    }
    const size_t width = std::count_if(
        columns.begin(), columns.end(), [](const auto& c) { return c.second >= 0; });
    if (cells->size() != width) {
      return InvalidInput(where + ": " + std::to_string(cells->size()) +
                          " cells where the header has " +
                          std::to_string(width));
    }
    const auto cell = [&](const char* name) {
      return columns[name] < 0 ? std::string() : Trim((*cells)[columns[name]]);
    };
    ManifestDevice device{cell("device"), resolved(cell("input")),
                          resolved(cell("acc_input")),
                          SplitWhiteSpace(cell("flags")), number};
    if (!ValidName(device.name)) {
      return InvalidInput(where + ": device name '" + device.name +
                          "' must be letters, digits, '.', '_' or '-', not "
                          "start with '.' and not be 'summary'");
    }
    if (device.input.empty()) {
      return InvalidInput(where + ": device '" + device.name +
                          "' has no input");
    }
    if (auto [it, inserted] = first_line.emplace(device.name, number);
        !inserted) {
      return InvalidInput(where + ": device '" + device.name +
                          "' is also on line " + std::to_string(it->second));
    }
    devices.push_back(std::move(device));
  }
  if (columns.empty()) return InvalidInput(path + ": no header row");
  if (devices.empty()) return InvalidInput(path + ": no devices");
  return devices;
}

StatusOr<std::vector<ManifestDevice>> ReadManifest(const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    return IoError(path + ": cannot open: is a directory");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path + ": cannot open: " + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return IoError(path + ": read error");
  return ParseManifest(text.str(), path);
}

}  // namespace fieldcal::io
