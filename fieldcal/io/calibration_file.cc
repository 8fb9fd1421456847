#include "fieldcal/io/calibration_file.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "fieldcal/estimator/parameters.h"

namespace fieldcal::io {
namespace {

using nlohmann::json;

json MatrixToJson(const Eigen::MatrixXd& m) {
  json rows = json::array();
  for (int r = 0; r < m.rows(); ++r) {
    json row = json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

json SensorToJson(const SensorCalibration& s) {
  return {{"K", MatrixToJson(s.K)},
          {"b", json::array({s.b[0], s.b[1], s.b[2]})}};
}

// Reads a finite number at json[key], or says what is wrong with it.
Status ReadNumber(const json& object, const std::string& key,
                  const std::string& where, double* value) {
  if (!object.is_object() || !object.contains(key)) {
    return InvalidInput(where + ": missing key '" + key + "'");
  }
  const json& v = object.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>())) {
    return InvalidInput(where + ": '" + key + "' is not a finite number");
  }
  *value = v.get<double>();
  return Status::Ok();
}

Status ReadSensor(const json& root, const std::string& key,
                  const std::string& path, SensorCalibration* sensor) {
  const std::string where = path + ": " + key;
  if (!root.contains(key) || !root.at(key).is_object()) {
    return InvalidInput(path + ": missing key '" + key + "'");
  }
  const json& s = root.at(key);
  if (!s.contains("K") || !s.at("K").is_array() || s.at("K").size() != 3) {
    return InvalidInput(where + ".K must be a 3x3 array of rows");
  }
  for (int r = 0; r < 3; ++r) {
    const json& row = s.at("K").at(r);
    if (!row.is_array() || row.size() != 3) {
      return InvalidInput(where + ".K must be a 3x3 array of rows");
    }
    for (int c = 0; c < 3; ++c) {
      if (!row.at(c).is_number() || !std::isfinite(row.at(c).get<double>())) {
        return InvalidInput(where + ".K has a non-finite or non-numeric entry");
      }
      sensor->K(r, c) = row.at(c).get<double>();
    }
  }
  if (!s.contains("b") || !s.at("b").is_array() || s.at("b").size() != 3) {
    return InvalidInput(where + ".b must be an array of 3 numbers");
  }
  for (int i = 0; i < 3; ++i) {
    const json& v = s.at("b").at(i);
    if (!v.is_number() || !std::isfinite(v.get<double>())) {
      return InvalidInput(where + ".b has a non-finite or non-numeric entry");
    }
    sensor->b[i] = v.get<double>();
  }
  // Relative to its own size, a determinant this small means K is singular.
  const double det = sensor->K.determinant();
  const double size = sensor->K.norm();
  if (!(std::abs(det) > 1e-12 * size * size * size)) {
    return InvalidInput(where + ".K is singular");
  }
  return Status::Ok();
}

}  // namespace

json CalibrationToJson(const Calibration& c) {
  return {{"gauge", GaugeName(c.gauge)},
          {"mag_model", SensorModelName(c.mag_model)},
          {"acc_model", SensorModelName(c.acc_model)},
          {"magnetometer", SensorToJson(c.mag)},
          {"accelerometer", SensorToJson(c.acc)},
          {"field_norm", c.field_norm},
          {"gravity_norm", c.gravity_norm},
          {"angle_deg", c.angle_rad * kRadToDeg}};
}

json TruthToJson(const Simulation& simulation) {
  json truth = CalibrationToJson(simulation.truth);
  truth["method"] = "truth";
  truth["noise"] = {{"mag", simulation.mag_noise},
                    {"acc", simulation.acc_noise}};
  truth["samples"] = {{"used", simulation.mag.cols()}, {"rejected", 0}};
  return truth;
}

json UncertaintyToJson(const Uncertainty& u) {
  const Eigen::VectorXd stddev = u.Stddev();
  return {{"names", u.names},
          {"covariance", MatrixToJson(u.covariance)},
          {"stddev", std::vector<double>(stddev.data(),
                                         stddev.data() + stddev.size())}};
}

StatusOr<json> ReadJsonFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path + ": cannot open");
  std::stringstream text;
  text << in.rdbuf();
  json parsed = json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  if (parsed.is_discarded()) {
    return InvalidInput(path + ": not valid JSON");
  }
  if (!parsed.is_object()) {
    return InvalidInput(path + ": expected a JSON object");
  }
  return parsed;
}

StatusOr<Calibration> CalibrationFromJson(const json& root,
                                          const std::string& path) {
  Calibration c;
  if (Status s = ReadSensor(root, "magnetometer", path, &c.mag); !s.ok()) return s;
  if (Status s = ReadSensor(root, "accelerometer", path, &c.acc); !s.ok()) {
    return s;
  }
  double angle_deg = 0.0;
  if (Status s = ReadNumber(root, "field_norm", path, &c.field_norm); !s.ok()) {
    return s;
  }
  if (Status s = ReadNumber(root, "gravity_norm", path, &c.gravity_norm);
      !s.ok()) {
    return s;
  }
  if (Status s = ReadNumber(root, "angle_deg", path, &angle_deg); !s.ok()) {
    return s;
  }
  if (!(c.field_norm > 0) || !(c.gravity_norm > 0)) {
    return InvalidInput(path + ": field_norm and gravity_norm must be positive");
  }
  c.angle_rad = angle_deg / kRadToDeg;
  c.gauge = Gauge::kMagUpper;
  if (root.contains("gauge")) {
    if (!root.at("gauge").is_string() ||
        !ParseGauge(root.at("gauge").get<std::string>(), &c.gauge)) {
      return InvalidInput(path + ": unknown gauge (mag_upper, acc_upper, "
                                 "mag_symmetric, mag_frame, acc_frame)");
    }
  }
  for (const auto& [key, model] :
       {std::pair<const char*, SensorModel*>{"mag_model", &c.mag_model},
        {"acc_model", &c.acc_model}}) {
    if (!root.contains(key)) continue;
    if (!root.at(key).is_string() ||
        !ParseSensorModel(root.at(key).get<std::string>(), model)) {
      return InvalidInput(path + ": unknown " + key + " (full, symmetric, "
                                 "diagonal, sphere, bias, fixed)");
    }
  }
  const bool frame_gauge =
      c.gauge == Gauge::kMagFrame || c.gauge == Gauge::kAccFrame;
  const bool restricted = c.mag_model != SensorModel::kFull ||
                          c.acc_model != SensorModel::kFull;
  if (frame_gauge != restricted) {
    return InvalidInput(path + ": the gauge '" + GaugeName(c.gauge) +
                        "' does not go with the sensor models");
  }
  return c;
}

StatusOr<std::optional<Uncertainty>> UncertaintyFromJson(
    const json& root, const std::string& path) {
  if (!root.contains("uncertainty")) return std::optional<Uncertainty>();
  const json& u = root.at("uncertainty");
  const Status bad =
      InvalidInput(path +
                   ": 'uncertainty' needs 'names' and a square 'covariance' of "
                   "finite numbers, one row per name");
  if (!u.is_object() || !u.contains("names") || !u.contains("covariance") ||
      !u.at("names").is_array() || !u.at("covariance").is_array()) {
    return bad;
  }
  Uncertainty out;
  const size_t n = u.at("names").size();
  if (u.at("covariance").size() != n) return bad;
  out.covariance.resize(n, n);
  for (size_t r = 0; r < n; ++r) {
    if (!u.at("names").at(r).is_string()) return bad;
    out.names.push_back(u.at("names").at(r).get<std::string>());
    const json& row = u.at("covariance").at(r);
    if (!row.is_array() || row.size() != n) return bad;
    for (size_t c = 0; c < n; ++c) {
      if (!row.at(c).is_number() || !std::isfinite(row.at(c).get<double>())) {
        return bad;
      }
      out.covariance(r, c) = row.at(c).get<double>();
    }
  }
  return std::optional<Uncertainty>(out);
}

StatusOr<std::vector<std::string>> WithoutSigmaFromJson(
    const json& root, const std::string& path) {
  std::vector<std::string> names;
  if (!root.is_object() || !root.contains("uncertainty")) return names;
  const json& u = root.at("uncertainty");
  if (!u.is_object() || !u.contains("without_sigma")) return names;
  const json& list = u.at("without_sigma");
  const Status bad = InvalidInput(
      path + ": 'uncertainty.without_sigma' must be a list of names");
  if (!list.is_array()) return bad;
  for (const json& name : list) {
    if (!name.is_string()) return bad;
    names.push_back(name.get<std::string>());
  }
  return names;
}

StatusOr<std::optional<SurveyOptions>> SurveyAxisFromJson(
    const json& root, const std::string& path) {
  if (!root.is_object() || !root.contains("survey")) {
    return std::optional<SurveyOptions>();
  }
  const json& survey = root.at("survey");
  const Status bad = InvalidInput(
      path + ": 'survey' needs 'pointing_axis', three finite numbers of unit "
             "length, and 'acc_reads_gravity', true or false");
  if (!survey.is_object() || !survey.contains("pointing_axis") ||
      !survey.contains("acc_reads_gravity") ||
      !survey.at("acc_reads_gravity").is_boolean()) {
    return bad;
  }
  const json& axis = survey.at("pointing_axis");
  if (!axis.is_array() || axis.size() != 3) return bad;
  SurveyOptions out;
  for (int k = 0; k < 3; ++k) {
    if (!axis.at(k).is_number()) return bad;
    out.pointing_axis[k] = axis.at(k).get<double>();
  }
  if (!(std::abs(out.pointing_axis.norm() - 1.0) < 1e-6)) return bad;
  out.reads_gravity = survey.at("acc_reads_gravity").get<bool>();
  return std::optional<SurveyOptions>(out);
}

StatusOr<std::optional<GyroCalibration>> GyroFromJson(
    const json& root, const std::string& path) {
  if (!root.is_object() || !root.contains("gyroscope")) {
    return std::optional<GyroCalibration>();
  }
  const json& gyro = root.at("gyroscope");
  const Status bad = InvalidInput(
      path + ": 'gyroscope' needs 'bias', three finite numbers; 'model', "
             "bias or full, with 'matrix', three rows of three, where full; "
             "and finite 'time_offset_s' and 'acc_shift_s' where given");
  const auto number = [](const json& v, double* out) {
    if (!v.is_number()) return false;
    *out = v.get<double>();
    return std::isfinite(*out);
  };
  const auto numbers = [&](const json& v, double* out) {
    if (!v.is_array() || v.size() != 3) return false;
    for (int k = 0; k < 3; ++k) {
      if (!number(v.at(k), out + k)) return false;
    }
    return true;
  };
  GyroCalibration out;
  if (!gyro.is_object() || !gyro.contains("bias") ||
      !numbers(gyro.at("bias"), out.bias.data())) {
    return bad;
  }
  SensorModel model = SensorModel::kBias;
  if (gyro.contains("model") && gyro.at("model").is_string() &&
      !ParseSensorModel(gyro.at("model").get<std::string>(), &model)) {
    return bad;
  }
  if (model == SensorModel::kFull) {
    const json& matrix = gyro.contains("matrix") ? gyro.at("matrix") : json();
    if (!matrix.is_array() || matrix.size() != 3) return bad;
    for (int r = 0; r < 3; ++r) {
      Eigen::Vector3d row;
      if (!numbers(matrix.at(r), row.data())) return bad;
      out.matrix.row(r) = row;
    }
  } else if (model != SensorModel::kBias) {
    return bad;
  }
  for (const auto& [key, value] : {std::pair{"time_offset_s", &out.time_offset},
                                   std::pair{"acc_shift_s", &out.acc_shift}}) {
    if (gyro.contains(key) && !number(gyro.at(key), value)) return bad;
  }
  return std::optional<GyroCalibration>(out);
}

StatusOr<ParameterPrior> PriorFromJson(const json& root,
                                       const std::string& path,
                                       const Calibration& like) {
  StatusOr<Calibration> c = CalibrationFromJson(root, path);
  if (!c.ok()) return c.status();
  if (c->gauge != like.gauge || c->mag_model != like.mag_model ||
      c->acc_model != like.acc_model) {
    return InvalidInput(path + ": the prior is in gauge " +
                        GaugeName(c->gauge) + " (" +
                        SensorModelName(c->mag_model) + "/" +
                        SensorModelName(c->acc_model) +
                        " models); this calibration is in " +
                        GaugeName(like.gauge) + " (" +
                        SensorModelName(like.mag_model) + "/" +
                        SensorModelName(like.acc_model) + ")");
  }
  StatusOr<std::optional<Uncertainty>> u = UncertaintyFromJson(root, path);
  if (!u.ok()) return u.status();
  if (!u->has_value()) {
    return InvalidInput(path + ": a prior needs 'uncertainty' with 'names' "
                               "and 'covariance'");
  }
  StatusOr<std::vector<std::string>> without_sigma =
      WithoutSigmaFromJson(root, path);
  if (!without_sigma.ok()) return without_sigma.status();
  const CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(*c);
  const std::vector<std::string> names = blocks.Names();
  const Eigen::VectorXd values = blocks.Pack();
  for (const std::string& name : (*u)->names) {
    if (std::find(names.begin(), names.end(), name) == names.end()) {
      return InvalidInput(path + ": uncertainty names '" + name +
                          "', not a parameter of its gauge");
    }
  }
  const std::vector<int> kept = IndicesNotIn((*u)->names, *without_sigma);
  if (kept.empty()) {
    return InvalidInput(path + ": the data support no parameter's sigma "
                               "(uncertainty.without_sigma), so it is no prior");
  }
  ParameterPrior prior;
  prior.mean.resize(kept.size());
  for (size_t k = 0; k < kept.size(); ++k) {
    prior.names.push_back((*u)->names[kept[k]]);
    prior.mean[k] = values[std::find(names.begin(), names.end(),
                                     prior.names[k]) - names.begin()];
  }
  prior.covariance = (*u)->covariance(kept, kept);
  return prior;
}

StatusOr<Calibration> ReadCalibrationFile(const std::string& path) {
  StatusOr<json> root = ReadJsonFile(path);
  if (!root.ok()) return root.status();
  return CalibrationFromJson(*root, path);
}

}  // namespace fieldcal::io
