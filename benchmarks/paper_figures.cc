// The seed paper's Figures 1 and 2 reproduced with the Monte Carlo harness,
// plus the accuracy over sample counts, as SVG files and a Markdown summary
// (benchmarks/RESULTS.md quotes it).
//
// Figure 1: error of the accelerometer matrix (Frobenius norm) when the
// magnetometer matrix is taken upper triangular, lower triangular or
// symmetric; (a) each estimate against the truth moved into its own form,
// (b) all in one gauge, (c) against the truth as simulated, entry by entry.
// Figure 2: TRIAD attitude error with no calibration, an ellipsoid fit per
// sensor, the two-step and the joint estimate.
// Figure 3: total RMSE over the Cramer-Rao bound against N.
//
// The files are written together at the end, all or none, as the tool
// writes its outputs; Ctrl-C or SIGTERM stops it as it stops the tool
// (apps/interrupt.h): one line, exit 130 or 143, no file left.
#include <gflags/gflags.h>
#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "apps/exit.h"
#include "apps/interrupt.h"
#include "benchmarks/svg_plot.h"
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/io/atomic_file.h"

DEFINE_int32(runs, 10000, "Monte Carlo runs of Figures 1 and 2");
DEFINE_int32(samples, 300, "samples per run of Figures 1 and 2");
DEFINE_uint64(seed, 1, "run r uses seed + r");
DEFINE_int32(num_threads, 2, "runs in parallel");
DEFINE_int32(gauge_runs, 10000,
             "runs of the joint re-solved in the "
             "mag_symmetric and acc_upper gauges (Figure 1b)");
DEFINE_string(sample_counts, "50,100,300,1000,3000,10000,30000,100000",
              "Figure 3: sample counts (empty: skip Figure 3)");
DEFINE_int32(sweep_runs, 100, "Figure 3: most runs per sample count");
DEFINE_int32(sweep_sample_budget, 1000000,
             "Figure 3: runs per sample count "
             "N at most this / N (but at least 20)");
DEFINE_int32(sweep_ml_max, 100000,
             "Figure 3: largest sample count the "
             "latent ML is run at (it is the slowest)");
DEFINE_bool(known_noise, true,
            "Figures 1-2: the joint is given the noise "
            "levels (one solve; false: estimated, several)");
DEFINE_string(output_dir, "benchmarks/figures",
              "where the SVG files and "
              "summary.md go");

namespace fieldcal::benchmarks {
namespace {

using Frame = std::function<Calibration(const Calibration&)>;

// Figure 3 runs at least this many simulations per sample count.
constexpr int kFewestSweepRuns = 20;

// The same calibration with K_m lower triangular, positive diagonal: not a
// gauge the estimator offers, so made here. With J the order-reversing
// permutation, J (K^T K) J = U^T U (Cholesky) gives L = J U J, lower
// triangular with L^T L = K^T K, and R = L K^-1 is a rotation.
Calibration ToMagLower(const Calibration& c) {
  const Eigen::Matrix3d J = Eigen::Matrix3d::Identity().rowwise().reverse();
  const Eigen::Matrix3d U =
      Eigen::LLT<Eigen::Matrix3d>(J * c.mag.K.transpose() * c.mag.K * J)
          .matrixU();
  const Eigen::Matrix3d R = J * U * J * c.mag.K.inverse();
  Calibration out = c;
  out.mag.K = R * c.mag.K;
  out.acc.K = R * c.acc.K;
  return out;
}

struct NamedFrame {
  std::string name;
  Frame frame;
};

std::vector<NamedFrame> MagForms() {
  return {{"K_m upper",
           [](const Calibration& c) { return ToGauge(c, Gauge::kMagUpper); }},
          {"K_m lower", ToMagLower},
          {"K_m symmetric", [](const Calibration& c) {
             return ToGauge(c, Gauge::kMagSymmetric);
           }}};
}

double AccMatrixError(const Calibration& estimate, const Calibration& truth) {
  return (estimate.acc.K - truth.acc.K).norm();  // Frobenius
}

struct Stats {
  double mean = 0, median = 0, p95 = 0, max = 0;
};

Stats Describe(std::vector<double> v) {
  Stats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  for (double x : v) s.mean += x / v.size();
  s.median = v[v.size() / 2];
  s.p95 = v[std::min(v.size() - 1, static_cast<size_t>(0.95 * v.size()))];
  s.max = v.back();
  return s;
}

// value with `digits` decimals.
std::string Fixed(double value, int digits) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", digits, value);
  return buffer;
}

std::string Row(const std::string& label, const Stats& s, int digits) {
  return "| " + label + " | " + Fixed(s.mean, digits) + " | " +
         Fixed(s.median, digits) + " | " + Fixed(s.p95, digits) + " | " +
         Fixed(s.max, digits) + " |\n";
}

MonteCarloResult MustRun(const MonteCarloOptions& options,
                         const std::string& what) {
  MonteCarloOptions with_progress = options;
  with_progress.progress = [&](int done, int total) {
    if (done % std::max(1, total / 10) == 0 || done == total) {
      std::cerr << what << ": " << done << "/" << total << "\n";
    }
  };
  StatusOr<MonteCarloResult> result = RunMonteCarlo(with_progress);
  CHECK(result.ok()) << result.status().message();
  return *std::move(result);
}

// Values of one method over the runs it succeeded in.
std::vector<double> Collect(
    const MonteCarloResult& result, int method,
    const std::function<double(const MethodRun&, const RunRecord&)>& f) {
  std::vector<double> values;
  for (const RunRecord& run : result.runs) {
    const MethodRun& m = run.methods[method];
    if (m.estimate.status.ok()) values.push_back(f(m, run));
  }
  return values;
}

// A plot titled and labelled so.
Plot LabelledPlot(const std::string& title, const std::string& x_label,
                  const std::string& y_label) {
  Plot plot;
  plot.title = title;
  plot.x_label = x_label;
  plot.y_label = y_label;
  return plot;
}

// The same with a log x axis and the legend at the top left (the CDF and
// sweep figures).
Plot LogXPlot(const std::string& title, const std::string& x_label,
              const std::string& y_label) {
  Plot plot = LabelledPlot(title, x_label, y_label);
  plot.log_x = true;
  plot.legend = apps::report::Corner::kTopLeft;
  return plot;
}

Plot Histograms(
    const std::string& title,
    const std::vector<std::pair<std::string, std::vector<double>>>& data,
    double hi) {
  Plot plot = LabelledPlot(title, "||K_a estimated - K_a true||_F",
                           "probability density");
  bool dashed = false;
  for (const auto& [label, values] : data) {
    plot.series.push_back(HistogramSeries(label, values, 0.0, hi, 60));
    plot.series.back().dashed = dashed;
    dashed = !dashed;  // coinciding curves stay visible
  }
  return plot;
}

// Figure 1 and 2 from one set of runs, added to `files`; returns the
// Markdown summary.
std::string PaperFigures(const std::string& dir,
                         std::vector<io::OutputFile>* files) {
  std::ostringstream md;
  MonteCarloOptions options;
  options.simulation = FindScenario("seed_paper")->simulation;
  options.simulation.samples = FLAGS_samples;
  options.runs = FLAGS_runs;
  options.seed = FLAGS_seed;
  options.methods = {Method::kNone, Method::kSeparate, Method::kTwoStep,
                     Method::kJoint};
  options.method.compute_covariance = false;
  options.method.known_noise = FLAGS_known_noise;
  options.compute_bound = false;
  options.num_threads = FLAGS_num_threads;
  const MonteCarloResult runs = MustRun(options, "figures 1-2");
  md << "Figures 1 and 2: " << options.runs
     << " runs of seed_paper at N = " << options.simulation.samples << " in "
     << Fixed(runs.wall_seconds, 1) << " s on " << options.num_threads
     << " threads (none, separate, two-step, joint "
     << (FLAGS_known_noise ? "given" : "estimating")
     << " the noise levels; no covariance, no bound).\n\n";
  md << "| method | failed runs | ms / run | CPU ms / run "
        "|\n|---|---|---|---|\n";
  for (const MethodSummary& s : runs.methods) {
    char line[128];
    std::snprintf(line, sizeof line, "| %s | %d | %.3f | %.3f |\n",
                  MethodName(s.method), s.failures, 1e3 * s.seconds_per_run,
                  1e3 * s.cpu_seconds_per_run);
    md << line;
  }

  // Figure 1 (two-step, index 2, and joint, index 3).
  const std::vector<NamedFrame> forms = MagForms();
  std::vector<std::pair<std::string, std::vector<double>>> own, naive, one;
  for (const NamedFrame& form : forms) {
    own.emplace_back(
        form.name,
        Collect(runs, 2, [&](const MethodRun& m, const RunRecord& r) {
          return AccMatrixError(form.frame(m.estimate.calibration),
                                form.frame(r.truth));
        }));
    naive.emplace_back(
        form.name,
        Collect(runs, 2, [&](const MethodRun& m, const RunRecord& r) {
          return AccMatrixError(form.frame(m.estimate.calibration), r.truth);
        }));
    one.emplace_back(
        "two-step, " + form.name + ", moved to mag_upper",
        Collect(runs, 2, [&](const MethodRun& m, const RunRecord& r) {
          return AccMatrixError(
              ToGauge(form.frame(m.estimate.calibration), Gauge::kMagUpper),
              r.truth);
        }));
  }
  // The joint re-solved in two other gauges: a real re-estimate, not a
  // rotation of the same numbers.
  MonteCarloOptions joint_options = options;
  joint_options.runs = std::min(FLAGS_gauge_runs, FLAGS_runs);
  joint_options.methods = {Method::kJoint};
  std::vector<std::pair<std::string, std::vector<double>>> joint_one;
  if (joint_options.runs > 0) joint_one.emplace_back("joint in mag_upper", 0);
  for (int r = 0; r < joint_options.runs; ++r) {
    const MethodRun& m = runs.runs[r].methods[3];
    if (m.estimate.status.ok()) {
      joint_one[0].second.push_back(
          AccMatrixError(m.estimate.calibration, runs.runs[r].truth));
    }
  }
  double largest_difference = 0.0;
  for (Gauge gauge : {Gauge::kMagSymmetric, Gauge::kAccUpper}) {
    if (joint_one.empty()) break;
    joint_options.method.gauge = gauge;
    const MonteCarloResult other =
        MustRun(joint_options, std::string("joint in ") + GaugeName(gauge));
    std::vector<double> errors;
    for (int r = 0; r < joint_options.runs; ++r) {
      const MethodRun& a = runs.runs[r].methods[3];
      const MethodRun& b = other.runs[r].methods[0];
      if (!a.estimate.status.ok() || !b.estimate.status.ok()) continue;
      const Calibration moved =
          ToGauge(b.estimate.calibration, Gauge::kMagUpper);
      errors.push_back(AccMatrixError(moved, runs.runs[r].truth));
      largest_difference =
          std::max(largest_difference,
                   (moved.acc.K - a.estimate.calibration.acc.K).norm());
    }
    joint_one.emplace_back(
        std::string("joint in ") + GaugeName(gauge) + ", moved to mag_upper",
        errors);
  }
  double hi = 0.0;
  for (const auto& data : {own, one}) {
    for (const auto& [label, values] : data)
      hi = std::max(hi, Describe(values).p95);
  }
  hi *= 1.5;
  files->push_back(
      {dir + "/fig1a_per_gauge.svg",
       RenderSvg(Histograms("Figure 1a: two-step, each compared in its "
                            "own form of K_m",
                            own, hi))});
  std::vector<std::pair<std::string, std::vector<double>>> one_all = one;
  one_all.insert(one_all.end(), joint_one.begin(), joint_one.end());
  files->push_back(
      {dir + "/fig1b_one_gauge.svg",
       RenderSvg(Histograms("Figure 1b: the same estimates compared "
                            "in one gauge (mag_upper)",
                            one_all, hi))});
  double naive_hi = 0.0;
  for (const auto& [label, values] : naive) {
    naive_hi = std::max(naive_hi, Describe(values).p95);
  }
  files->push_back(
      {dir + "/fig1c_mismatched.svg",
       RenderSvg(Histograms("Figure 1c: each form against the truth "
                            "as simulated (mag_upper), entry by entry",
                            naive, 1.2 * naive_hi))});
  md << "\nFigure 1: ||K_a estimated - K_a true||_F over the runs.\n\n"
        "| comparison | mean | median | 95 % | max |\n|---|---|---|---|---|\n";
  for (const auto& [label, values] : own) {
    md << Row("(a) two-step, " + label + ", truth in the same form",
              Describe(values), 5);
  }
  for (const auto& [label, values] : one_all) {
    md << Row("(b) " + label, Describe(values), 5);
  }
  for (const auto& [label, values] : naive) {
    md << Row("(c) two-step, " + label + ", truth as simulated",
              Describe(values), 5);
  }
  if (!joint_one.empty()) {
    md << "\nLargest difference of K_a (Frobenius) between the joint solved in "
          "mag_upper and in another gauge, moved to mag_upper, over "
       << joint_options.runs << " runs: " << largest_difference << "\n";
  }

  // Figure 2: attitude errors.
  Plot attitude =
      LogXPlot("Figure 2: TRIAD attitude error, noise-free readings",
               "RMS attitude error of a run (degrees, log scale)",
               "fraction of runs");
  md << "\nFigure 2: RMS TRIAD attitude error per run (degrees), noise-free "
        "readings at the run's attitudes, in the frame of the truth "
        "(mag_upper).\n\n| calibration | mean | median | 95 % | max |\n"
        "|---|---|---|---|---|\n";
  const char* labels[] = {"no calibration", "ellipsoid fit per sensor",
                          "two-step", "joint"};
  for (int k = 0; k < 4; ++k) {
    const std::vector<double> errors =
        Collect(runs, k, [](const MethodRun& m, const RunRecord&) {
          return m.attitude_error_deg;
        });
    attitude.series.push_back(CdfSeries(labels[k], errors));
    md << Row(labels[k], Describe(errors), 4);
  }
  files->push_back({dir + "/fig2_attitude.svg", RenderSvg(attitude)});
  return md.str();
}

// Figure 3: RMSE over the bound against the number of samples, added to
// `files`; returns the Markdown summary.
std::string SampleSweep(const std::string& dir,
                        std::vector<io::OutputFile>* files) {
  std::vector<int> counts;
  std::stringstream in(FLAGS_sample_counts);
  for (std::string item; std::getline(in, item, ',');) {
    counts.push_back(std::stoi(item));
  }
  if (counts.empty()) return "";
  Plot plot = LogXPlot("Figure 3: total RMSE / Cramer-Rao bound, seed_paper",
                       "samples N (log scale)", "RMSE / bound");
  for (Method m : {Method::kTwoStep, Method::kJoint, Method::kMl}) {
    plot.series.emplace_back();
    plot.series.back().label = MethodName(m);
  }
  // The joint without its second-order correction, on the same runs.
  plot.series.emplace_back();
  plot.series.back().label = "joint, uncorrected";
  plot.series.back().dashed = true;
  std::ostringstream md;
  md << "\nFigure 3: total RMSE / bound (in brackets the mean over the 22 "
        "parameters of RMSE / bound), seed_paper, noise estimated; CPU ms "
        "per run of one thread.\n\n"
        "| N | runs | two_step | joint | ml | joint uncorrected | joint NEES / "
        "dof (median) | uncorrected NEES / dof (median) | joint CPU ms | ml "
        "CPU ms |\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (int n : counts) {
    MonteCarloOptions options;
    options.simulation = FindScenario("seed_paper")->simulation;
    options.simulation.samples = n;
    options.runs = std::clamp(FLAGS_sweep_sample_budget / n,
                              std::min(kFewestSweepRuns, FLAGS_sweep_runs),
                              FLAGS_sweep_runs);
    options.seed = FLAGS_seed;
    options.num_threads = FLAGS_num_threads;
    options.methods = {Method::kTwoStep, Method::kJoint};
    if (n <= FLAGS_sweep_ml_max) options.methods.push_back(Method::kMl);
    const MonteCarloResult result =
        MustRun(options, "figure 3, N = " + std::to_string(n));
    options.methods = {Method::kJoint};
    options.method.correct_bias = false;
    const MonteCarloResult uncorrected = MustRun(
        options, "figure 3, uncorrected joint, N = " + std::to_string(n));
    std::vector<const MethodSummary*> summaries;
    for (const MethodSummary& s : result.methods) summaries.push_back(&s);
    summaries.resize(3, nullptr);
    summaries.push_back(&uncorrected.methods[0]);
    std::string cells[4] = {"-", "-", "-", "-"};
    for (size_t k = 0; k < summaries.size(); ++k) {
      if (summaries[k] == nullptr) continue;
      const MethodSummary& s = *summaries[k];
      plot.series[k].x.push_back(n);
      plot.series[k].y.push_back(s.total_ratio);
      cells[k] = Fixed(s.total_ratio, 3) + " (" +
                 Fixed(s.mean_parameter_ratio, 3) + ")";
    }
    const auto nees = [](const MethodSummary& s) {
      return Fixed(s.nees_per_dof, 3) + " (" + Fixed(s.nees_median_per_dof, 3) +
             ")";
    };
    const MethodSummary& joint = result.methods[1];
    md << "| " << n << " | " << options.runs << " | " << cells[0] << " | "
       << cells[1] << " | " << cells[2] << " | " << cells[3] << " | "
       << nees(joint) << " | " << nees(uncorrected.methods[0]) << " | "
       << Fixed(1e3 * joint.cpu_seconds_per_run, 2) << " | "
       << (result.methods.size() > 2
               ? Fixed(1e3 * result.methods[2].cpu_seconds_per_run, 2)
               : "-")
       << " |\n";
  }
  Series bound;
  bound.label = "the bound";
  bound.x = {static_cast<double>(counts.front()),
             static_cast<double>(counts.back())};
  bound.y = {1.0, 1.0};
  bound.colour = "#7f7f7f";
  bound.dashed = true;
  plot.series.push_back(bound);
  files->push_back({dir + "/fig3_samples.svg", RenderSvg(plot)});
  return md.str();
}

}  // namespace
}  // namespace fieldcal::benchmarks

int main(int argc, char** argv) {
  gflags::SetUsageMessage("paper_figures [--runs N] [--output_dir DIR]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  FLAGS_logtostderr = true;
  google::InitGoogleLogging(argv[0]);
  fieldcal::apps::InstallInterruptHandler();
  // Figures 1 and 2 first, then 3 (the order of the progress lines).
  std::vector<fieldcal::io::OutputFile> files;
  std::string summary =
      fieldcal::benchmarks::PaperFigures(FLAGS_output_dir, &files);
  summary += fieldcal::benchmarks::SampleSweep(FLAGS_output_dir, &files);
  files.push_back({FLAGS_output_dir + "/summary.md", summary});
  std::error_code ignored;  // a folder that cannot be made fails the writes
  std::filesystem::create_directories(FLAGS_output_dir, ignored);
  if (fieldcal::Status s = fieldcal::apps::WriteOutputs(files); !s.ok()) {
    return fieldcal::apps::Fail(s);
  }
  std::cout << summary;
  return 0;
}
