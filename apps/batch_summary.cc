#include "apps/batch_summary.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>

#include <nlohmann/json.hpp>

#include "apps/exit.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/plot/svg.h"

namespace fieldcal::apps {
namespace {

using nlohmann::json;

// The parameters shown with their one sigma: the magnetometer's hard iron
// and scales, the accelerometer's bias and scales, the rotation between the
// sensors and the field-gravity angle.
const char* const kParameters[] = {
    "mag.b0",      "mag.b1",      "mag.b2",      "mag.scale_x",
    "mag.scale_y", "mag.scale_z", "acc.b0",      "acc.b1",
    "acc.b2",      "acc.scale_x", "acc.scale_y", "acc.scale_z",
    "misalignment_x_deg", "misalignment_y_deg", "misalignment_z_deg",
    "angle_deg"};

// A row's cells by column; std::nullopt: no value (shown empty).
struct Row {
  std::string device, status, error, verdict, reliable, method, models;
  std::optional<double> exit_code, used, still, field_spread_pct,
      gravity_spread_pct, angle_spread_deg;
  std::vector<std::optional<double>> values, sigmas;  // per kParameters
};

std::optional<double> Number(const json& j) {
  if (j.is_number() && std::isfinite(j.get<double>())) return j.get<double>();
  return std::nullopt;
}

// j[a][b]... or null.
const json& At(const json& j, std::initializer_list<const char*> keys) {
  static const json kNull;
  const json* at = &j;
  for (const char* key : keys) {
    if (!at->is_object() || !at->contains(key)) return kNull;
    at = &(*at)[key];
  }
  return *at;
}

std::string Text(const json& j) {
  return j.is_string() ? j.get<std::string>() : j.is_boolean() ? (j.get<bool>() ? "true" : "false") : "";
}

// A parameter's value and sigma: a derived quantity {value, stddev}, else a
// bias entry of the file's sensor with its sigma from the uncertainty block.
void ReadParameter(const json& file, const std::string& name,
                   std::optional<double>* value, std::optional<double>* sigma) {
  const json& derived = At(file, {"derived"});
  if (derived.is_object() && derived.contains(name)) {
    *value = Number(At(derived[name], {"value"}));
    *sigma = Number(At(derived[name], {"stddev"}));
    return;
  }
  const bool mag = name.rfind("mag.b", 0) == 0;
  const json& b = At(file, {mag ? "magnetometer" : "accelerometer", "b"});
  const int axis = name.back() - '0';
  if (b.is_array() && b.size() == 3) *value = Number(b[axis]);
  const json& names = At(file, {"uncertainty", "names"});
  const json& stddev = At(file, {"uncertainty", "stddev"});
  if (!names.is_array() || !stddev.is_array()) return;
  for (size_t i = 0; i < names.size() && i < stddev.size(); ++i) {
    if (names[i] == name) *sigma = Number(stddev[i]);
  }
}

Row MakeRow(const std::string& dir, const DeviceOutcome& outcome) {
  Row row;
  row.device = outcome.name;
  row.values.resize(std::size(kParameters));
  row.sigmas.resize(std::size(kParameters));
  const auto failed = [&](int code, const std::string& error) {
    row.status = "failed";
    if (code > 0) row.exit_code = code;
    row.error = error;
    return row;
  };
  if (outcome.exit_code != 0) return failed(outcome.exit_code, outcome.error);
  const std::string path =
      (std::filesystem::path(dir) / (outcome.name + ".json")).string();
  StatusOr<json> read = io::ReadJsonFile(path);
  if (!read.ok()) return failed(kExitBadInput, read.status().message());
  const json& file = *read;
  if (!io::CalibrationFromJson(file, path).ok()) {
    return failed(kExitBadInput, path + ": not a calibration file");
  }
  row.status = "ok";
  row.exit_code = 0;
  row.verdict = Text(At(file, {"diagnosis", "verdict"}));
  row.reliable = Text(At(file, {"uncertainty", "reliable"}));
  row.method = Text(At(file, {"method"}));
  row.models = Text(At(file, {"mag_model"})) + "/" + Text(At(file, {"acc_model"}));
  row.used = Number(At(file, {"samples", "used"}));
  row.still = Number(At(file, {"samples", "still"}));
  const json& consistency = At(file, {"diagnosis", "consistency"});
  const auto percent = [](std::optional<double> v) {
    return v ? std::optional<double>(100.0 * *v) : v;
  };
  row.field_spread_pct = percent(Number(At(consistency, {"field_norm_spread"})));
  row.gravity_spread_pct =
      percent(Number(At(consistency, {"gravity_norm_spread"})));
  row.angle_spread_deg = Number(At(consistency, {"angle_spread_deg"}));
  for (size_t p = 0; p < std::size(kParameters); ++p) {
    ReadParameter(file, kParameters[p], &row.values[p], &row.sigmas[p]);
    // A sigma of 0: the model holds the parameter, it is not estimated.
    if (row.sigmas[p] == 0.0) row.sigmas[p].reset();
  }
  return row;
}

// The column names and a row's cells, as text (numbers to 7 digits).
std::vector<std::string> Header() {
  std::vector<std::string> h = {
      "device",  "status", "exit_code", "error", "verdict", "reliable",
      "method",  "models", "samples",   "still", "field_norm_spread_pct",
      "gravity_norm_spread_pct", "angle_spread_deg"};
  for (const char* p : kParameters) {
    h.push_back(p);
    h.push_back(std::string(p) + "_sigma");
  }
  return h;
}

std::string Cell(std::optional<double> v) {
  if (!v) return "";
  char text[32];
  std::snprintf(text, sizeof text, "%.7g", *v);
  return text;
}

std::vector<std::string> Cells(const Row& r) {
  std::vector<std::string> c = {
      r.device, r.status, Cell(r.exit_code), r.error, r.verdict, r.reliable,
      r.method, r.models, Cell(r.used), Cell(r.still),
      Cell(r.field_spread_pct), Cell(r.gravity_spread_pct),
      Cell(r.angle_spread_deg)};
  for (size_t p = 0; p < r.values.size(); ++p) {
    c.push_back(Cell(r.values[p]));
    c.push_back(Cell(r.sigmas[p]));
  }
  return c;
}

// RFC 4180: quoted when it holds a comma, a quote or a line break.
std::string CsvCell(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string quoted = "\"";
  for (char c : s) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

std::string CsvLine(const std::vector<std::string>& cells) {
  std::string line;
  for (size_t i = 0; i < cells.size(); ++i) {
    line += (i ? "," : "") + CsvCell(cells[i]);
  }
  return line + "\n";
}

// Clicking a column's header sorts the rows by it (numbers as numbers).
const char* const kSortScript =
    "document.querySelectorAll('th').forEach((th,i)=>th.onclick=()=>{"
    "const b=th.closest('table').tBodies[0],up=th.dataset.up!=='1';"
    "th.dataset.up=up?'1':'0';const key=r=>{const t=r.cells[i].textContent,"
    "n=parseFloat(t);return isNaN(n)?t:n};"
    "[...b.rows].sort((x,y)=>{const p=key(x),q=key(y);"
    "const c=typeof p===typeof q?(p<q?-1:p>q?1:0):(typeof p==='number'?-1:1);"
    "return up?c:-c}).forEach(r=>b.appendChild(r))});";

const char* const kStyle =
    "body{font-family:sans-serif;margin:16px;color:#222}"
    "table{border-collapse:collapse;font-size:12px}"
    "td,th{border:1px solid #ccc;padding:2px 6px;text-align:left;"
    "white-space:nowrap}th{cursor:pointer;background:#f4f4f4}"
    ".good{background:#c8e6c9}.usable{background:#ffe0b2}"
    ".poor,.failed{background:#ffcdd2}";

std::string Html(const std::vector<Row>& rows) {
  using report::Escape;
  std::string page =
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
      "<title>fieldcal batch</title><style>" + std::string(kStyle) +
      "</style></head><body>\n<h1>fieldcal batch: " +
      std::to_string(rows.size()) +
      " devices</h1>\n<p>Click a column's header to sort by it; a device's "
      "name opens its report. A sigma is one standard deviation; none is "
      "given for a parameter the model holds. Where 'reliable' is false the "
      "data contradict the model and the sigmas understate the errors.</p>\n<table><thead><tr>";
  for (const std::string& h : Header()) page += "<th>" + Escape(h) + "</th>";
  page += "</tr></thead><tbody>\n";
  for (const Row& r : rows) {
    const std::vector<std::string> cells = Cells(r);
    page += "<tr>";
    for (size_t i = 0; i < cells.size(); ++i) {
      const std::string& text = cells[i];
      std::string cls = i == 1 && r.status == "failed" ? "failed"
                        : i == 4                         ? r.verdict
                                                         : "";
      page += cls.empty() ? "<td>" : "<td class=\"" + Escape(cls) + "\">";
      page += i == 0 && r.status == "ok"
                  ? "<a href=\"" + Escape(text) + ".html\">" + Escape(text) +
                        "</a>"
                  : Escape(text);
      page += "</td>";
    }
    page += "</tr>\n";
  }
  return page + "</tbody></table>\n<script>" + kSortScript +
         "</script>\n</body></html>\n";
}

}  // namespace

std::vector<io::OutputFile> SummaryFiles(
    const std::string& dir, const std::vector<DeviceOutcome>& outcomes) {
  std::vector<Row> rows;
  for (const DeviceOutcome& outcome : outcomes) {
    rows.push_back(MakeRow(dir, outcome));
  }
  std::string csv = CsvLine(Header());
  for (const Row& r : rows) csv += CsvLine(Cells(r));
  namespace fs = std::filesystem;
  return {{(fs::path(dir) / "summary.csv").string(), csv},
          {(fs::path(dir) / "summary.html").string(), Html(rows)}};
}

}  // namespace fieldcal::apps
