// The Python module `fieldcal` (docs/DESIGN.md §10): numpy arrays in, the
// calibration file's contents out, through the library's own entry points
// (io::ReadStreams and io::PairStreams, Calibrate, io::ResultToJson, the
// simulator, the bound, the Monte Carlo harness). A Status becomes an
// exception: InvalidInput ValueError, IoError OSError, the others
// RuntimeError, each with the library's message. The GIL is released while
// the library works.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/estimator/parallel.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/io/montecarlo_file.h"
#include "fieldcal/io/recording.h"
#include "fieldcal/io/result_file.h"

namespace fieldcal::python {
namespace {

namespace py = pybind11;
using nlohmann::json;

[[noreturn]] void Raise(const Status& status) {
  switch (status.code()) {
    case StatusCode::kInvalidInput:
      throw py::value_error(status.message());
    case StatusCode::kIoError:
      PyErr_SetString(PyExc_OSError, status.message().c_str());
      throw py::error_already_set();
    default:
      throw std::runtime_error(status.message());
  }
}

template <typename T>
T ValueOrRaise(StatusOr<T> value) {
  if (!value.ok()) Raise(value.status());
  return std::move(*value);
}

// JSON as Python objects (dict, list, float, ...), by Python's json module.
py::object ToPython(const json& value) {
  return py::module_::import("json").attr("loads")(value.dump());
}

std::string TypeName(const py::handle& object) {
  return py::str(py::type::of(object).attr("__name__"));
}

// A float64 numpy array, reading i (row i) seen as column i of an Eigen
// matrix in place, whatever its strides (a negative one, as in a reversed
// view, gets a contiguous copy).
class Array {
 public:
  using View = Eigen::Map<const Eigen::MatrixXd, 0,
                          Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;

  // `columns` per reading (0: a one-dimensional array); TypeError for
  // another type or dtype, ValueError for another shape, naming `name`.
  Array(const py::object& object, const std::string& name, int columns)
      : array_(Checked(object, name, columns)),
        view_(static_cast<const double*>(array_.data()),
              std::max(columns, 1), array_.shape(0),
              {Stride(0), columns == 0 ? 1 : Stride(1)}) {}

  const View& view() const { return view_; }

 private:
  static py::array Checked(const py::object& object, const std::string& name,
                           int columns) {
    const std::string wanted = columns == 0 ? "shape (N,)"
                                            : "shape (N, " +
                                                  std::to_string(columns) + ")";
    if (!py::isinstance<py::array>(object)) {
      throw py::type_error(name + " must be a numpy array of float64, " +
                           wanted + "; got " + TypeName(object));
    }
    py::array array = py::reinterpret_borrow<py::array>(object);
    if (!array.dtype().is(py::dtype::of<double>())) {
      throw py::type_error(name + " must be a numpy array of float64, " +
                           wanted + "; got dtype " +
                           std::string(py::str(array.dtype())) +
                           " (convert with .astype(numpy.float64))");
    }
    const int ndim = columns == 0 ? 1 : 2;
    if (array.ndim() != ndim || (columns > 0 && array.shape(1) != columns)) {
      throw py::value_error(name + " must have " + wanted + "; got shape " +
                            std::string(py::str(object.attr("shape"))));
    }
    for (int d = 0; d < ndim; ++d) {
      if (array.strides(d) < 0 || array.strides(d) % sizeof(double) != 0) {
        return py::array_t<double, py::array::c_style>::ensure(array);
      }
    }
    return array;
  }
  // Stride of dimension d, in elements.
  Eigen::Index Stride(int d) const {
    return array_.strides(d) / static_cast<py::ssize_t>(sizeof(double));
  }

  py::array array_;  // keeps the data alive; before view_
  View view_;
};

// An N x 3 array from readings, one per column.
py::array_t<double> ToArray(const Samples3& readings) {
  py::array_t<double> out({readings.cols(), Eigen::Index{3}});
  Eigen::Map<Samples3>(out.mutable_data(), 3, readings.cols()) = readings;
  return out;
}

py::array_t<double> ToArray(const Eigen::VectorXd& v) {
  py::array_t<double> out(v.size());
  Eigen::Map<Eigen::VectorXd>(out.mutable_data(), v.size()) = v;
  return out;
}

py::array_t<double> ToArray(const Eigen::MatrixXd& m) {
  py::array_t<double> out({m.rows(), m.cols()});
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                 Eigen::RowMajor>;
  Eigen::Map<RowMajor>(out.mutable_data(), m.rows(), m.cols()) = m;
  return out;
}

// One sensor's stream from an N x 3 array and optional times (N,).
io::Stream StreamOf(const py::object& readings, const py::object& times,
                    const std::string& name) {
  io::Stream stream;
  stream.name = name;
  stream.xyz = Array(readings, name, 3).view();
  if (!times.is_none()) {
    stream.time = Array(times, name + "_times", 0).view().transpose();
  }
  stream.lines.resize(stream.xyz.cols());
  for (size_t i = 0; i < stream.lines.size(); ++i) stream.lines[i] = i;
  return stream;
}

// Keyword options taken one by one by name, None meaning not given; the
// ones no Take asked for are an error naming them.
class Keywords {
 public:
  Keywords(py::kwargs kwargs, std::string function)
      : kwargs_(std::move(kwargs)), function_(std::move(function)) {}

  template <typename T>
  std::optional<T> Take(const char* name, const char* expected) {
    taken_.push_back(name);
    if (!kwargs_.contains(name)) return std::nullopt;
    py::object value = kwargs_[name];
    if (value.is_none()) return std::nullopt;
    try {
      return value.cast<T>();
    } catch (const py::cast_error&) {
      throw py::type_error(function_ + "(): " + name + " must be " + expected +
                           ", got " + TypeName(value));
    }
  }
  std::optional<double> Number(const char* name) {
    return Take<double>(name, "a number");
  }
  std::optional<int> Integer(const char* name) {
    return Take<int>(name, "an integer");
  }
  std::optional<bool> Bool(const char* name) {
    return Take<bool>(name, "True or False");
  }
  std::optional<std::string> String(const char* name) {
    return Take<std::string>(name, "a string");
  }

  // Whether the caller gave `name` (not None).
  bool Given(const char* name) const {
    return kwargs_.contains(name) && !kwargs_[name].is_none();
  }

  // TypeError naming the keywords no Take asked for.
  void Done() const {
    std::vector<std::string> unknown;
    for (const auto& item : kwargs_) {
      const std::string name = py::str(item.first);
      if (std::find(taken_.begin(), taken_.end(), name) == taken_.end()) {
        unknown.push_back(name);
      }
    }
    if (unknown.empty()) return;
    std::string names;
    for (const std::string& name : unknown) {
      names += (names.empty() ? "" : ", ") + name;
    }
    throw py::type_error(function_ + "() got unexpected keyword argument" +
                         (unknown.size() > 1 ? "s: " : ": ") + names);
  }

 private:
  py::kwargs kwargs_;
  std::string function_;
  std::vector<std::string> taken_;
};

// A noise option: positive and finite when given (raw units); 0 when not.
double NoiseOption(Keywords& kw, const char* name) {
  const std::optional<double> noise = kw.Number(name);
  if (!noise) return 0.0;
  if (!(*noise > 0) || !std::isfinite(*noise)) {
    throw py::value_error(std::string(name) +
                          " must be positive and finite, raw units (None: "
                          "estimated)");
  }
  return *noise;
}

int ThreadsOption(Keywords& kw) {
  const int threads = kw.Integer("num_threads").value_or(0);
  if (threads < 0) {
    throw py::value_error("num_threads must be >= 0 (0: all cores)");
  }
  return ThreadCount(threads);
}

Gauge GaugeOption(Keywords& kw) {
  Gauge gauge = Gauge::kMagUpper;
  const std::string name = kw.String("gauge").value_or("mag_upper");
  if (!ParseGauge(name, &gauge) || gauge == Gauge::kMagFrame ||
      gauge == Gauge::kAccFrame) {
    throw py::value_error("unknown gauge '" + name +
                          "' (mag_upper, acc_upper, mag_symmetric)");
  }
  return gauge;
}

LossType LossOption(Keywords& kw) {
  LossType loss = LossType::kHuber;
  const std::string name = kw.String("loss").value_or("huber");
  if (!ParseLoss(name, &loss)) {
    throw py::value_error("unknown loss '" + name +
                          "' (none, huber, cauchy, soft_l1, arctan)");
  }
  return loss;
}

// A calibration file's contents: the file itself and what the project's
// reader reads from it. Every Calibration object is made from a file, so a
// result and the same file read back are the same object.
struct PyCalibration {
  json file;
  Calibration calibration;
  std::optional<Uncertainty> uncertainty;
};

std::optional<PyCalibration> CalibrationOption(Keywords& kw, const char* name) {
  return kw.Take<PyCalibration>(name, "a fieldcal.Calibration");
}

// calibrate's options, as the tool's flags of the same names build them
// (apps/flags.cc); the ranges are checked by CalibrationOptions::Check.
CalibrationOptions CalibrationOptionsFrom(const std::string& method,
                                          Keywords& kw, bool has_times) {
  CalibrationOptions o;
  if (!ParseMethod(method, &o.method) || o.method == Method::kNone ||
      o.method == Method::kSeparate) {
    throw py::value_error("unknown method '" + method +
                          "' (two_step, joint, ml)");
  }
  o.two_step.gauge = GaugeOption(kw);
  o.two_step.field_norm = kw.Number("field_norm").value_or(1.0);
  o.two_step.gravity_norm = kw.Number("gravity_norm").value_or(1.0);
  RefinementOptions& r = o.refinement;
  r.loss = LossOption(kw);
  r.loss_scale = kw.Number("loss_scale").value_or(r.loss_scale);
  r.mag_noise = NoiseOption(kw, "mag_noise");
  r.acc_noise = NoiseOption(kw, "acc_noise");
  r.num_threads = ThreadsOption(kw);

  // --model auto leaves a sensor whose model is given alone.
  const std::optional<std::string> model = kw.String("model");
  if (model && *model != "auto") {
    throw py::value_error("unknown model '" + *model + "' (auto)");
  }
  // Models the caller names are kept even where they fail.
  o.choose_when_full_fails = !model;
  for (auto [name, sensor, choose] :
       {std::tuple("mag_model", &o.models.mag_model, &o.choice.choose_mag),
        std::tuple("acc_model", &o.models.acc_model, &o.choice.choose_acc)}) {
    const std::optional<std::string> given = kw.String(name);
    *choose = given ? *given == "auto" : model.has_value();
    if (given) o.choose_when_full_fails = false;
    if (given && !*choose && !ParseSensorModel(*given, sensor)) {
      throw py::value_error(std::string("unknown ") + name + " '" + *given +
                            "' (full, symmetric, diagonal, sphere, bias, "
                            "fixed, auto)");
    }
  }
  // The tool's --mag_calibration, --acc_calibration: a Calibration's sensor.
  for (auto [name, given, magnetometer] :
       {std::tuple("mag_calibration", &o.models.mag_given, true),
        std::tuple("acc_calibration", &o.models.acc_given, false)}) {
    if (std::optional<PyCalibration> c = CalibrationOption(kw, name)) {
      *given = magnetometer ? c->calibration.mag : c->calibration.acc;
    }
  }
  const std::string robust = kw.String("robust_init").value_or("auto");
  if (!ParseRobustInit(robust, &o.robust.mode)) {
    throw py::value_error("unknown robust_init '" + robust +
                          "' (auto, always, never)");
  }

  SelectionOptions& s = o.selection;
  StaticDetectorOptions& d = s.detector;
  s.select_static = kw.Bool("select_static").value_or(s.select_static);
  const double window = kw.Number("static_window").value_or(0.0);
  if (!(window >= 0) || !std::isfinite(window)) {
    throw py::value_error("static_window must be >= 0");
  }
  if (window > 0) {
    if (has_times) {
      d.window_seconds = window;
    } else {
      d.window_samples = static_cast<int>(std::lround(window));
    }
  }
  d.stddev_threshold =
      kw.Number("static_threshold").value_or(d.stddev_threshold);
  d.norm_threshold =
      kw.Number("static_norm_threshold").value_or(d.norm_threshold);
  s.average_static = kw.Bool("average_static").value_or(s.average_static);
  s.saturation_repeats =
      kw.Integer("saturation_repeats").value_or(s.saturation_repeats);
  // The tool's survey flags.
  if (const std::optional<std::string> axis = kw.String("pointing_axis")) {
    SurveyOptions& survey = o.survey;
    if (!ParsePointingAxis(*axis, &survey.pointing_axis)) {
      throw py::value_error("unknown pointing_axis '" + *axis +
                            "' (x, y, z, -x, -y, -z)");
    }
    survey.reads_gravity =
        kw.Bool("acc_reads_gravity").value_or(survey.reads_gravity);
    survey.estimate_axis =
        kw.Bool("estimate_pointing_axis").value_or(survey.estimate_axis);
    survey.fit_groups = kw.Bool("fit_groups").value_or(survey.fit_groups);
    survey.hold_out = kw.Bool("hold_out_groups").value_or(survey.hold_out);
    o.SetSurveyDefaults(kw.Given("gauge"), kw.Given("robust_init"));
  }
  const std::optional<PyCalibration> prior = CalibrationOption(kw, "prior");
  kw.Done();
  if (prior) {
    // As --prior: whether a prior fits the method and models first, then
    // the prior in the gauge and models of the start.
    o.prior = ParameterPrior();
    if (Status status = o.Check(); !status.ok()) Raise(status);
    o.prior = ValueOrRaise(io::PriorFromJson(prior->file, "prior",
                                             o.PriorLike()));
  }
  return o;
}


PyCalibration FromFile(json file, const std::string& source) {
  PyCalibration out;
  out.calibration = ValueOrRaise(io::CalibrationFromJson(file, source));
  out.uncertainty = ValueOrRaise(io::UncertaintyFromJson(file, source));
  out.file = std::move(file);
  return out;
}

PyCalibration FromJson(const std::string& text) {
  json file = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (file.is_discarded() || !file.is_object()) {
    throw py::value_error("from_json: not a JSON object");
  }
  return FromFile(std::move(file), "from_json");
}

py::array_t<double> ApplySensor(const SensorCalibration& sensor,
                                const py::object& raw,
                                const std::string& name) {
  const Array in(raw, name, 3);
  const Eigen::Index n = in.view().cols();
  py::array_t<double> out({n, Eigen::Index{3}});
  Eigen::Map<Samples3>(out.mutable_data(), 3, n) =
      sensor.K * (in.view().colwise() - sensor.b);
  return out;
}

py::object Apply(const PyCalibration& c, const py::object& mag,
                 const py::object& acc) {
  if (mag.is_none() && acc.is_none()) {
    throw py::value_error("apply: give mag=, acc= or both");
  }
  if (acc.is_none()) return ApplySensor(c.calibration.mag, mag, "mag");
  if (mag.is_none()) return ApplySensor(c.calibration.acc, acc, "acc");
  return py::make_tuple(ApplySensor(c.calibration.mag, mag, "mag"),
                        ApplySensor(c.calibration.acc, acc, "acc"));
}

// Survey shots' groups, one name or None per magnetometer row.
std::vector<std::string> GroupsOf(const py::object& groups, Eigen::Index rows) {
  std::vector<std::string> out;
  if (groups.is_none()) return out;
  for (const py::handle& group : groups) {
    if (group.is_none()) {
      out.emplace_back();
    } else if (py::isinstance<py::str>(group)) {
      out.push_back(group.cast<std::string>());
    } else {
      throw py::type_error("calibrate(): groups must hold strings or None, got " +
                           TypeName(py::reinterpret_borrow<py::object>(group)));
    }
  }
  if (static_cast<Eigen::Index>(out.size()) != rows) {
    throw py::value_error("calibrate(): " + std::to_string(out.size()) +
                          " groups for " + std::to_string(rows) +
                          " magnetometer rows");
  }
  return out;
}

PyCalibration CalibrateArrays(const py::object& mag, const py::object& acc,
                              const py::object& acc_times,
                              const py::object& mag_times,
                              const py::object& groups,
                              const std::string& method,
                              const py::kwargs& kwargs) {
  Keywords kw(kwargs, "calibrate");
  const CalibrationOptions options =
      CalibrationOptionsFrom(method, kw, !mag_times.is_none());
  io::Streams streams;
  streams.mag = StreamOf(mag, mag_times, "mag");
  streams.acc = StreamOf(acc, acc_times, "acc");
  streams.group = GroupsOf(groups, streams.mag.xyz.cols());
  std::optional<StatusOr<io::Recording>> recording;
  std::optional<StatusOr<CalibrationResult>> result;
  {
    py::gil_scoped_release release;
    recording = io::PairStreams(std::move(streams));
    if (recording->ok()) result = Calibrate(**recording, options);
  }
  if (!recording->ok()) Raise(recording->status());
  if (!result->ok()) Raise(result->status());
  json file = io::ResultToJson(**result, options);
  io::AddReadingNotes(**recording, &file);
  return FromFile(std::move(file), "calibrate");
}

py::dict LoadRecording(const std::string& input, const std::string& acc_input,
                       const std::string& mag_columns,
                       const std::string& acc_columns,
                       const std::string& time_column, double acc_time_offset,
                       bool strict_time, const std::string& group_column,
                       const std::string& free_group,
                       const std::string& where) {
  io::InputOptions options;
  options.group_column = group_column;
  options.free_group = free_group;
  options.where = where;
  options.mag_path = input;
  options.acc_path = acc_input;
  options.mag_columns = mag_columns;
  options.acc_columns = acc_columns;
  options.time_column = time_column;
  options.acc_time_offset = acc_time_offset;
  options.strict_time = strict_time;
  std::optional<StatusOr<io::Streams>> read;
  {
    py::gil_scoped_release release;
    read = io::ReadStreams(options);
  }
  const io::Streams streams = ValueOrRaise(std::move(*read));
  if (!streams.time_order_note.empty() &&
      PyErr_WarnEx(PyExc_UserWarning, streams.time_order_note.c_str(), 1) < 0) {
    throw py::error_already_set();
  }
  const auto times = [](const Eigen::VectorXd& t) -> py::object {
    return t.size() ? py::object(ToArray(t)) : py::object(py::none());
  };
  py::dict out;
  out["mag"] = ToArray(streams.mag.xyz);
  out["acc"] = ToArray(streams.acc.xyz);
  out["mag_times"] = times(streams.mag.time);
  out["acc_times"] = times(streams.acc.time);
  if (!group_column.empty()) {
    py::list groups;
    for (const std::string& g : streams.group) {
      groups.append(g.empty() ? py::object(py::none()) : py::object(py::str(g)));
    }
    out["groups"] = groups;
  }
  return out;
}

py::dict SimulateArrays(const py::kwargs& kwargs) {
  Keywords kw(kwargs, "simulate");
  SimulationOptions o;
  o.samples = kw.Integer("samples").value_or(o.samples);
  o.seed = kw.Take<uint64_t>("seed", "a non-negative integer").value_or(o.seed);
  o.mag_noise = kw.Number("mag_noise").value_or(o.mag_noise);
  o.acc_noise = kw.Number("acc_noise").value_or(o.acc_noise);
  o.field_norm = kw.Number("field_norm").value_or(o.field_norm);
  o.gravity_norm = kw.Number("gravity_norm").value_or(o.gravity_norm);
  o.angle_deg = kw.Number("angle_deg").value_or(o.angle_deg);
  o.tilt_limit_deg = kw.Number("tilt_limit_deg").value_or(o.tilt_limit_deg);
  o.static_poses = kw.Integer("static_poses").value_or(o.static_poses);
  o.disturbance_fraction =
      kw.Number("disturbance_fraction").value_or(o.disturbance_fraction);
  o.motion_fraction = kw.Number("motion_fraction").value_or(o.motion_fraction);
  o.random_truth = kw.Bool("random_truth").value_or(o.random_truth);
  if (const auto e = kw.Take<std::array<double, 3>>("acc_scale_error",
                                                     "three numbers")) {
    o.acc_scale_error = Eigen::Vector3d((*e)[0], (*e)[1], (*e)[2]);
  }
  const std::string trajectory = kw.String("trajectory").value_or("independent");
  if (trajectory == "handheld") {
    o.trajectory = Trajectory::kHandheld;
  } else if (trajectory != "independent") {
    throw py::value_error("trajectory must be 'independent' or 'handheld', "
                          "not '" + trajectory + "'");
  }
  o.held_fraction = kw.Number("held_fraction").value_or(o.held_fraction);
  kw.Done();
  if (Status s = o.Check(); !s.ok()) Raise(s);
  std::optional<Simulation> sim;
  {
    py::gil_scoped_release release;
    sim = Simulate(o);
  }
  const Eigen::Index n = sim->mag.cols();
  py::array_t<double> attitudes({n, Eigen::Index{4}});
  auto q = attitudes.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Quaterniond& a = sim->attitude[i];
    q(i, 0) = a.w(), q(i, 1) = a.x(), q(i, 2) = a.y(), q(i, 3) = a.z();
  }
  py::dict out;
  out["mag"] = ToArray(sim->mag);
  out["acc"] = ToArray(sim->acc);
  out["attitudes"] = attitudes;
  out["pose"] = sim->pose.empty() ? py::object(py::none())
                                  : py::object(py::array(py::cast(sim->pose)));
  out["outlier"] = py::array(py::cast(sim->outlier));
  out["truth"] = FromFile(io::TruthToJson(*sim), "simulate");
  out["mag_noise"] = sim->mag_noise;
  out["acc_noise"] = sim->acc_noise;
  if (o.trajectory == Trajectory::kHandheld) {
    out["times"] = py::array(py::cast(std::vector<double>(
        sim->time.data(), sim->time.data() + sim->time.size())));
    out["still"] = py::array(py::cast(sim->still));
    const InertialStream& inertial = sim->inertial;
    out["inertial_times"] = py::array(py::cast(std::vector<double>(
        inertial.time.data(), inertial.time.data() + inertial.time.size())));
    out["inertial_acc"] = ToArray(inertial.acc);
    out["gyro"] = ToArray(inertial.gyro);
  }
  return out;
}

py::dict Crlb(const PyCalibration& truth, const py::object& attitudes,
              double mag_noise, double acc_noise, const std::string& gauge_name) {
  Gauge gauge;
  if (!ParseGauge(gauge_name, &gauge)) {
    throw py::value_error("unknown gauge '" + gauge_name +
                          "' (mag_upper, acc_upper, mag_symmetric)");
  }
  const Array array(attitudes, "attitudes", 4);
  const Array::View& q = array.view();
  std::vector<Eigen::Quaterniond> rotations;
  for (Eigen::Index i = 0; i < q.cols(); ++i) {
    const Eigen::Quaterniond r(q(0, i), q(1, i), q(2, i), q(3, i));
    // As the tool's crlb reads its attitude columns.
    if (!(r.norm() > 0.5 && r.norm() < 2.0)) {
      throw py::value_error("attitudes: row " + std::to_string(i) +
                            " is not a unit quaternion (w, x, y, z)");
    }
    rotations.push_back(r.normalized());
  }
  std::optional<StatusOr<Uncertainty>> bound;
  {
    py::gil_scoped_release release;
    bound = CramerRaoBound(truth.calibration, rotations, mag_noise, acc_noise,
                           gauge);
  }
  const Uncertainty u = ValueOrRaise(std::move(*bound));
  py::dict out;
  out["names"] = u.names;
  out["covariance"] = ToArray(u.covariance);
  out["stddev"] = ToArray(Eigen::VectorXd(u.Stddev()));
  return out;
}

py::object MonteCarlo(const std::string& scenario_name,
                      const py::kwargs& kwargs) {
  const Scenario scenario = ValueOrRaise(FindScenario(scenario_name));
  Keywords kw(kwargs, "monte_carlo");
  MonteCarloOptions o;
  o.simulation = scenario.simulation;
  o.method.calibrate_defaults = scenario.calibrate_defaults;
  o.method.with_gyro = scenario.with_gyro;
  o.simulation.samples =
      kw.Integer("samples").value_or(o.simulation.samples);
  o.runs = kw.Integer("runs").value_or(100);
  o.seed = kw.Take<uint64_t>("seed", "a non-negative integer").value_or(1);
  o.methods.clear();
  for (const std::string& name :
       kw.Take<std::vector<std::string>>("methods", "a list of method names")
           .value_or(std::vector<std::string>{"two_step", "joint", "ml"})) {
    Method method;
    if (!ParseMethod(name, &method)) {
      throw py::value_error("unknown method '" + name +
                            "' in methods (none, separate, two_step, joint, "
                            "ml)");
    }
    o.methods.push_back(method);
  }
  o.method.gauge = GaugeOption(kw);
  o.method.loss = LossOption(kw);
  o.method.loss_scale = kw.Number("loss_scale").value_or(3.0);
  if (!(o.method.loss_scale > 0) || !std::isfinite(o.method.loss_scale)) {
    throw py::value_error("loss_scale must be positive");
  }
  o.method.known_noise = kw.Bool("known_noise").value_or(false);
  o.compute_bound = kw.Bool("bound").value_or(true);
  o.num_threads = ThreadsOption(kw);
  kw.Done();
  std::optional<StatusOr<MonteCarloResult>> result;
  {
    py::gil_scoped_release release;
    result = RunMonteCarlo(o);
  }
  return ToPython(
      io::MonteCarloToJson(scenario, o, ValueOrRaise(std::move(*result))));
}

}  // namespace
}  // namespace fieldcal::python

PYBIND11_MODULE(fieldcal, m) {
  using namespace fieldcal;
  using namespace fieldcal::python;
  m.doc() =
      "fieldcal: joint magnetometer and accelerometer calibration.\n\n"
      "A raw reading u (raw units) maps to the calibrated vector "
      "v = K (u - b) (output units, set by field_norm and gravity_norm). "
      "Arrays are numpy float64: readings N x 3 (one sample per row), "
      "times (N,) in seconds. Errors raise ValueError (invalid input), "
      "OSError (a file that cannot be read) or RuntimeError (degenerate "
      "data, a fit that failed), with the library's message.";

  py::class_<SensorCalibration>(m, "Sensor",
                                "One sensor's calibration: v = K (u - b).")
      .def_property_readonly(
          "K", [](const SensorCalibration& s) { return ToArray(Eigen::MatrixXd(s.K)); },
          "3 x 3 matrix, output units per raw unit (scale, soft iron, "
          "non-orthogonality, and for one sensor the rotation between them)")
      .def_property_readonly(
          "b", [](const SensorCalibration& s) { return ToArray(Eigen::VectorXd(s.b)); },
          "bias (hard iron), 3 values in raw units");

  py::class_<PyCalibration>(
      m, "Calibration",
      "A calibration file's contents: what `fieldcal calibrate --output` "
      "writes, returned by calibrate() and from_json().")
      .def_property_readonly(
          "mag", [](const PyCalibration& c) { return c.calibration.mag; },
          "the magnetometer's Sensor (K, b)")
      .def_property_readonly(
          "acc", [](const PyCalibration& c) { return c.calibration.acc; },
          "the accelerometer's Sensor (K, b)")
      .def_property_readonly(
          "field_norm",
          [](const PyCalibration& c) { return c.calibration.field_norm; },
          "|v_m| the calibration is scaled to, output units")
      .def_property_readonly(
          "gravity_norm",
          [](const PyCalibration& c) { return c.calibration.gravity_norm; },
          "|v_a| the calibration is scaled to, output units")
      .def_property_readonly(
          "angle_deg",
          [](const PyCalibration& c) { return c.file.at("angle_deg").get<double>(); },
          "angle between the field and the specific force, degrees (dip: "
          "angle_deg - 90)")
      .def_property_readonly(
          "method",
          [](const PyCalibration& c) { return c.file.value("method", ""); },
          "two_step, joint, ml (truth for a simulation's truth)")
      .def_property_readonly(
          "gauge",
          [](const PyCalibration& c) { return GaugeName(c.calibration.gauge); },
          "how the rotation common to both sensors is fixed (mag_upper, ...)")
      .def_property_readonly(
          "mag_model",
          [](const PyCalibration& c) { return SensorModelName(c.calibration.mag_model); },
          "the magnetometer's model (full, symmetric, diagonal, sphere, bias, "
          "fixed)")
      .def_property_readonly(
          "acc_model",
          [](const PyCalibration& c) { return SensorModelName(c.calibration.acc_model); },
          "the accelerometer's model")
      .def_property_readonly(
          "names",
          [](const PyCalibration& c) {
            return c.uncertainty ? c.uncertainty->names
                                 : std::vector<std::string>();
          },
          "the free parameters (mag.K00, ..., mag.b0, ..., angle_rad), in "
          "the order of covariance; empty without one")
      .def_property_readonly(
          "covariance",
          [](const PyCalibration& c) -> py::object {
            if (!c.uncertainty) return py::none();
            return ToArray(c.uncertainty->covariance);
          },
          "covariance of the parameters in `names` (K entries in output "
          "per raw unit, biases in raw units, angle_rad in radians), or "
          "None (two_step)")
      .def_property_readonly(
          "diagnosis",
          [](const PyCalibration& c) -> py::object {
            if (!c.file.contains("diagnosis")) return py::none();
            return ToPython(c.file.at("diagnosis"));
          },
          "the file's diagnosis as a dict (verdict, reasons, advice, "
          "coverage, weakest, consistency, outlier_fraction), or None")
      .def(
          "to_json",
          [](const PyCalibration& c) { return c.file.dump(2) + "\n"; },
          "The calibration file as text, as `fieldcal calibrate --output` "
          "writes it (read by `fieldcal apply --calibration`).")
      .def_static("from_json", &FromJson, py::arg("text"),
                  "A calibration file's text (as to_json() or `fieldcal "
                  "calibrate --output` writes it), read and checked by the "
                  "tool's reader. ValueError naming the key at fault.")
      .def("apply", &Apply, py::kw_only(), py::arg("mag") = py::none(),
           py::arg("acc") = py::none(),
           "Raw readings (N x 3 float64, raw units) to calibrated vectors "
           "(output units): K (u - b) per row. Returns the array of the "
           "sensor given, or a tuple (mag, acc) when both are.")
      .def("__repr__", [](const PyCalibration& c) {
        std::string verdict;
        if (c.file.contains("diagnosis")) {
          verdict = " verdict=" + c.file["diagnosis"].value("verdict", "");
        }
        return "<fieldcal.Calibration method=" + c.file.value("method", "") +
               " gauge=" + GaugeName(c.calibration.gauge) + verdict + ">";
      });

  m.def("calibrate", &CalibrateArrays, py::arg("mag"), py::arg("acc"),
        py::kw_only(), py::arg("acc_times") = py::none(),
        py::arg("mag_times") = py::none(), py::arg("groups") = py::none(),
        py::arg("method") = "joint",
        R"(Calibrates a recording; returns a Calibration.

mag, acc: N x 3 float64 raw readings (raw units), read in place.
mag_times: (N,) seconds, strictly increasing; optional.
acc_times: (M,) seconds: acc is then a stream of its own (M x 3), linearly
  interpolated to each magnetometer time within its span, magnetometer
  samples outside it dropped (the tool's --acc_input); needs mag_times.
  Without it, acc has one row per mag row.
method: two_step, joint (default) or ml.
Options, named as the tool's flags (docs: `fieldcal calibrate --help`):
  field_norm, gravity_norm (output units, default 1), gauge, loss,
  loss_scale (sigmas), mag_noise, acc_noise (raw units; None: estimated),
  num_threads (0: all cores), mag_model, acc_model, model ('auto'),
  robust_init, select_static, static_window (seconds with mag_times, else
  samples), static_threshold, static_norm_threshold, average_static,
  saturation_repeats; and, where the tool reads a file, a Calibration
  (from calibrate() or Calibration.from_json()): mag_calibration,
  acc_calibration (the sensor a restricted model holds or starts from) and
  prior (its values and covariance, in the same gauge and models).
Survey shots: groups (one name or None per row: shots of one name point
one way) with pointing_axis ('x', '-x', ...: the gauge is then acc_upper
and robust_init 'never' unless given), acc_reads_gravity,
estimate_pointing_axis, fit_groups, hold_out_groups; the result's
to_json() has the 'survey' block.
An unknown option raises TypeError naming it.)");

  m.def("load_recording", &LoadRecording, py::arg("input"),
        py::arg("acc_input") = "", py::kw_only(),
        py::arg("mag_columns") = "mx,my,mz",
        py::arg("acc_columns") = "ax,ay,az", py::arg("time_column") = "",
        py::arg("acc_time_offset") = 0.0, py::arg("strict_time") = false,
        py::arg("group_column") = "", py::arg("free_group") = "free",
        py::arg("where") = "",
        R"(Reads a recording with the tool's reader (--input, --acc_input and
the flags of the same names): a dict of mag (N x 3), acc, mag_times (N,)
and acc_times (seconds, or None), and with group_column the shots' groups
(a name or None per row), to pass on as calibrate(**recording).
acc_times is None for one file (acc pairs row by row), and the
accelerometer's own times, shifted by acc_time_offset seconds, for two.
Rows out of time order are dropped (a UserWarning says how many) unless
strict_time.)");

  m.def("simulate", &SimulateArrays,
        R"(A synthetic recording with known truth (`fieldcal simulate`): a
dict of mag, acc (N x 3 raw readings), attitudes (N x 4 quaternions w, x,
y, z, sensor to world), pose (static pose per sample, or None), outlier
(bool per sample), truth (a Calibration, the tool's --truth_output),
mag_noise, acc_noise (raw units).
Options, named as the tool's flags: samples, seed, mag_noise, acc_noise
(raw units, default 0.01), field_norm, gravity_norm, angle_deg,
tilt_limit_deg (degrees), static_poses, disturbance_fraction,
motion_fraction, random_truth, acc_scale_error (three numbers e: each raw
accelerometer axis reads (1 + e) times what it would), trajectory
('independent' or 'handheld': one continuous hand-held rotation at 50 Hz)
and held_fraction. A hand-held simulation adds times and still (per
sample), and the accelerometer and gyroscope at 200 Hz: inertial_times,
inertial_acc and gyro (rad/s).)");

  m.def("crlb", &Crlb, py::arg("truth"), py::arg("attitudes"), py::kw_only(),
        py::arg("mag_noise"), py::arg("acc_noise"),
        py::arg("gauge") = "mag_upper",
        R"(The Cramer-Rao bound (`fieldcal crlb`) of the free parameters in
`gauge` for one sample at each of `attitudes` (N x 4 quaternions w, x, y,
z, sensor to world) of the truth (a Calibration), with raw-noise stddev
mag_noise and acc_noise per axis (raw units): a dict of names, covariance
and stddev, in the units of Calibration.covariance.)");

  m.def("monte_carlo", &MonteCarlo, py::arg("scenario") = "seed_paper",
        R"(Seeded simulations of a scenario, every method against the
Cramer-Rao bound (`fieldcal montecarlo`): the tool's --output file as a
dict. Options, named as the tool's flags: runs (100), samples, seed (1),
methods (list, default ['two_step', 'joint', 'ml']), gauge, loss,
loss_scale, known_noise, bound (True), num_threads (0: all cores).)");
}
