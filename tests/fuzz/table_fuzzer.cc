// libFuzzer target: the delimited-table parser (fieldcal/io/table.h) on
// arbitrary bytes, as numbers and with a text column ("group", as survey
// shots have), then column specs resolved against what it parsed. A
// crash, a sanitizer report or a table that breaks the parser's promises
// (rows of one width, finite values, increasing line numbers, one-line
// errors) aborts.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "fieldcal/io/table.h"
#include "tests/fuzz/fuzzing.h"

namespace fieldcal::io {
namespace {

using fuzzing::Require;

void RequireOneLine(const Status& status) {
  Require(!status.ok());
  fuzzing::RequireOneLine(status.message());
}

void CheckTable(const Table& table) {
  Require(table.num_rows() > 0);
  const size_t width = table.width;
  Require(width > 0);
  Require(table.values.size() == table.num_rows() * width);
  Require(table.header.empty() || table.header.size() == width);
  for (size_t r = 1; r < table.num_rows(); ++r) {
    Require(table.line_numbers[r] > table.line_numbers[r - 1]);
  }
  const std::vector<int>& text = table.text_columns;
  Require(table.text.size() == table.num_rows() * text.size());
  for (size_t i = 0; i < table.values.size(); ++i) {
    const int column = static_cast<int>(i % width);
    const bool is_text =
        std::find(text.begin(), text.end(), column) != text.end();
    Require(is_text ? std::isnan(table.values[i])
                    : std::isfinite(table.values[i]));
  }
  // Column specs as the apps pass them, and the header's own names.
  std::string names;
  for (size_t i = 0; i < table.header.size() && i < 3; ++i) {
    names += (i ? "," : "") + table.header[i];
  }
  for (const std::string& spec : {std::string("mx,my,mz"), std::string("0,1,2"),
                                  std::string("1,2,3"), names}) {
    const StatusOr<std::vector<int>> columns = ResolveColumns(table, spec, 3);
    if (!columns.ok()) {
      RequireOneLine(columns.status());
      continue;
    }
    for (int c : *columns) Require(c >= 0 && static_cast<size_t>(c) < width);
  }
}

}  // namespace
}  // namespace fieldcal::io

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using fieldcal::io::ParseTable;
  const std::string contents(reinterpret_cast<const char*>(data), size);
  for (const std::vector<std::string>& text :
       {std::vector<std::string>{}, std::vector<std::string>{"group"}}) {
    const fieldcal::StatusOr<fieldcal::io::Table> table =
        ParseTable(contents, "fuzz.csv", text);
    if (table.ok()) {
      fieldcal::io::CheckTable(*table);
    } else {
      fieldcal::io::RequireOneLine(table.status());
    }
  }
  return 0;
}
