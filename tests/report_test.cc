// fieldcal report: simulate, calibrate, report; the page is self-contained
// and has every section; headless Chromium renders it (skipped when
// Chromium is not installed). The page built in memory from what a file may
// hold (bad optional keys, extreme residuals and times), and the plots of
// extreme ranges.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "apps/report/page.h"
#include "fieldcal/estimator/montecarlo.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/estimator/survey.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/plot/svg.h"
#include "tests/report_page.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

using apps::report::Plot;
using apps::report::Range;
using apps::report::RangeOf;

namespace fs = std::filesystem;

// A rendered 1200 x 3000 page of plots compresses to hundreds of kB; a blank
// or error page to a few kB.
constexpr std::uintmax_t kMinScreenshotBytes = 50000;

std::string Quote(const std::string& s) { return "'" + s + "'"; }

int RunShell(const std::string& command) {
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string Read(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

class ReportTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("report_test_" + std::to_string(::getpid())));
    fs::create_directories(*dir_);
    const std::string fieldcal = Quote(FIELDCAL_BINARY);
    const std::string csv = Quote((*dir_ / "sim.csv").string());
    const std::string cal = Quote((*dir_ / "cal.json").string());
    // 20 poses held for 0.4 s each (the simulator writes 100 samples/s):
    // the static selection finds them.
    ASSERT_EQ(RunShell(fieldcal +
                       " simulate --samples 800 --static_poses 20 "
                       "--seed 3 --output " +
                       csv),
              0);
    ASSERT_EQ(RunShell(fieldcal + " calibrate --input " + csv +
                       " --time_column t --output " + cal + " > /dev/null"),
              0);
    ASSERT_EQ(RunShell(fieldcal + " report --calibration " + cal + " --input " +
                       csv + " --time_column t --output " +
                       Quote((*dir_ / "report.html").string())),
              0);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static fs::path* dir_;
};

fs::path* ReportTest::dir_ = nullptr;

TEST_F(ReportTest, PageHasEverySectionAndNeedsNothingElse) {
  const std::string html = Read(*dir_ / "report.html");
  ASSERT_FALSE(html.empty());
  EXPECT_TRUE(testing::HasEverySection(html));
  EXPECT_TRUE(testing::PlotsAreFinite(html));
  EXPECT_NE(html.find("<svg"), std::string::npos);
  EXPECT_NE(html.find("verdict: "), std::string::npos);
  // Self-contained: no scripts, nothing loaded from anywhere.
  for (const char* forbidden :
       {"<script", "http://", "https://", " src=", "<link", "@import"}) {
    EXPECT_EQ(html.find(forbidden), std::string::npos) << forbidden;
  }
}

TEST_F(ReportTest, CalibrationFileHasCountsAndDiagnosis) {
  const std::string json = Read(*dir_ / "cal.json");
  for (const char* key : {"\"still\"", "\"saturated\"", "\"diagnosis\"",
                          "\"verdict\"", "\"coverage\""}) {
    EXPECT_NE(json.find(key), std::string::npos) << key;
  }
}

TEST_F(ReportTest, ChromiumRendersThePage) {
  if (RunShell("command -v chromium > /dev/null 2>&1") != 0) {
    GTEST_SKIP() << "chromium is not installed (Debian: apt-get install "
                    "chromium); the page was not rendered";
  }
  const fs::path png = *dir_ / "report.png";
  const fs::path profile = *dir_ / "chromium-profile";
  const std::string command =
      "timeout 120 chromium --headless --no-sandbox --disable-gpu "
      "--disable-background-networking --disable-component-update "
      "--disable-sync --no-first-run --user-data-dir=" +
      Quote(profile.string()) + " --screenshot=" + Quote(png.string()) +
      " --window-size=1200,3000 " +
      Quote("file://" + (*dir_ / "report.html").string()) + " > /dev/null 2>&1";
  EXPECT_EQ(RunShell(command), 0) << command;
  ASSERT_TRUE(fs::exists(png)) << "no screenshot: " << command;
  const std::string bytes = Read(png);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  EXPECT_GT(fs::file_size(png), kMinScreenshotBytes)
      << "the screenshot is nearly empty";
}

// The page of a simulated recording (200 samples in 5 still poses, 100 per
// second) under its truth, built in memory.
class BuildReportTest : public ::testing::Test {
 protected:
  BuildReportTest() {
    const Simulation sim =
        Simulate(testing::Sim().Samples(kSamples).StaticPoses(5));
    recording_.mag = sim.mag;
    recording_.acc = sim.acc;
    recording_.time = 0.01 * Eigen::VectorXd::LinSpaced(kSamples, 0,
                                                        kSamples - 1);
    for (int i = 0; i < kSamples; ++i) recording_.mag_lines.push_back(i + 2);
    file_ = io::CalibrationToJson(sim.truth);
  }

  StatusOr<std::string> Build() const {
    return apps::report::BuildReport(file_, "cal.json", recording_, "rec.csv",
                                     SelectionOptions());
  }

  // Build() fails with bad input naming `text`.
  void ExpectBadInput(const std::string& text) const {
    const StatusOr<std::string> page = Build();
    ASSERT_FALSE(page.ok()) << file_.dump();
    EXPECT_EQ(page.status().code(), StatusCode::kInvalidInput);
    EXPECT_NE(page.status().message().find(text), std::string::npos)
        << page.status().message();
  }

  static constexpr int kSamples = 200;
  io::Recording recording_;
  nlohmann::json file_;
};

// The page's own checks hold on a plain case, so that the cases below test
// what they change.
TEST_F(BuildReportTest, PageOfTheTruth) {
  const StatusOr<std::string> page = Build();
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_TRUE(testing::HasEverySection(*page));
  EXPECT_TRUE(testing::PlotsAreFinite(*page));
  EXPECT_NE(page->find("estimated here, robustly"), std::string::npos);
}

// A sigma the file lists in uncertainty.without_sigma is not shown, as
// calibrate's summary shows none; the others are.
TEST_F(BuildReportTest, NoSigmaWhereTheFileSaysTheDataDoNotSupportIt) {
  const CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(
      *io::CalibrationFromJson(file_, "cal.json"));
  Uncertainty u;
  u.names = blocks.Names();
  u.covariance = 1e-6 * Eigen::MatrixXd::Identity(u.names.size(),
                                                  u.names.size());
  file_["uncertainty"] = io::UncertaintyToJson(u);
  file_["uncertainty"]["without_sigma"] = {"mag.K00", "misalignment_x_deg"};
  const StatusOr<std::string> page = Build();
  ASSERT_TRUE(page.ok()) << page.status().message();
  // The table row of `name`, or "" when there is none.
  const auto row_of = [&](const std::string& name) {
    const size_t start = page->find("<tr><td>" + name + "</td>");
    if (start == std::string::npos) return std::string();
    return page->substr(start, page->find("</tr>", start) - start);
  };
  for (const std::string name : {"mag.K00", "misalignment_x_deg"}) {
    EXPECT_NE(row_of(name).find("&ndash;"), std::string::npos) << name;
  }
  for (const std::string name : {"acc.K00", "misalignment_y_deg"}) {
    EXPECT_FALSE(row_of(name).empty()) << name;
    EXPECT_EQ(row_of(name).find("&ndash;"), std::string::npos) << name;
  }
  EXPECT_NE(row_of("acc.K00").find("<td>0.001</td>"), std::string::npos);
  file_["uncertainty"]["without_sigma"] = 3;
  ExpectBadInput("without_sigma");
}

// Survey shots: each group's directions before (raw) and after (the
// truth) the calibration, along the file's pointing axis. Under the truth a
// group spreads by its noise alone (hundredths of a degree to tenths); raw,
// the hard iron spreads it by degrees.
TEST(BuildReport, SurveyGroupsBeforeAndAfter) {
  SimulationOptions options = FindScenario("survey")->simulation;
  const Simulation sim = Simulate(options);
  io::Recording recording;
  static_cast<fieldcal::Recording&>(recording) = RecordingOf(sim);
  for (int i = 0; i < sim.mag.cols(); ++i) recording.mag_lines.push_back(i + 2);
  nlohmann::json file = io::CalibrationToJson(sim.truth);
  SurveyOptions survey;
  survey.pointing_axis =
      TiltedAxis<double>(sim.named_axis, sim.pointing_tilt.data());
  file["survey"] = {{"pointing_axis", {survey.pointing_axis.x(),
                                       survey.pointing_axis.y(),
                                       survey.pointing_axis.z()}},
                    {"acc_reads_gravity", false}};
  const StatusOr<std::string> page = apps::report::BuildReport(
      file, "cal.json", recording, "rec.csv", SelectionOptions());
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_TRUE(testing::HasEverySection(*page));
  EXPECT_TRUE(testing::PlotsAreFinite(*page));
  ASSERT_NE(page->find("<section id=\"survey\">"), std::string::npos);
  for (int g = 0; g < 2; ++g) {
    const std::vector<std::vector<int>> members =
        GroupMembers(recording.group, 2, {});
    std::vector<Eigen::Vector3d> raw, calibrated;
    for (int i : members[g]) {
      raw.push_back(ShotDirection(Calibration(), sim.mag.col(i),
                                  sim.acc.col(i), survey));
      calibrated.push_back(ShotDirection(sim.truth, sim.mag.col(i),
                                         sim.acc.col(i), survey));
    }
    EXPECT_LT(GroupSpreadDeg(calibrated), 1.0);
    EXPECT_GT(GroupSpreadDeg(raw), 3 * GroupSpreadDeg(calibrated));
    char after[64];
    std::snprintf(after, sizeof after, "group_%d: spread %.3f deg", g,
                  GroupSpreadDeg(calibrated));
    EXPECT_NE(page->find(after), std::string::npos) << after;
  }
  // Without the file's pointing axis there is nothing to show.
  file.erase("survey");
  const StatusOr<std::string> plain = apps::report::BuildReport(
      file, "cal.json", recording, "rec.csv", SelectionOptions());
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  EXPECT_EQ(plain->find("<section id=\"survey\">"), std::string::npos);
}

// The noise levels: used when both are positive numbers; of another type
// they threw out of nlohmann::json (an abort through the tool).
TEST_F(BuildReportTest, NoiseLevelsMustBePositiveNumbers) {
  file_["noise"] = {{"mag", 0.02}, {"acc", 0.03}};
  const StatusOr<std::string> page = Build();
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_NE(page->find("from the calibration file"), std::string::npos);
  file_["noise"] = {{"mag", "0.02"}, {"acc", 0.03}};
  ExpectBadInput("cal.json: 'noise.mag' is not a finite number");
  file_["noise"] = {{"mag", 0.02}, {"acc", nullptr}};
  ExpectBadInput("cal.json: 'noise.acc' is not a finite number");
  file_["noise"] = {{"mag", 0.0}, {"acc", 0.03}};
  ExpectBadInput("cal.json: noise.mag and noise.acc must be positive");
}

// The rejected counts (the outlier share): whole numbers from 0 to INT_MAX
// whose sum is an int. A string threw, 1e300 was cast to int and INT_MAX + 1
// overflowed.
TEST_F(BuildReportTest, RejectedCountsMustBeCounts) {
  file_["samples"] = {{"rejected", 20}, {"init_rejected", 10}};
  const StatusOr<std::string> page = Build();
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_NE(page->find("15.0 %"), std::string::npos);  // 30 of 200
  for (const nlohmann::json& bad :
       {nlohmann::json("3"), nlohmann::json(1e300), nlohmann::json(2.5),
        nlohmann::json(-1)}) {
    file_["samples"] = {{"rejected", bad}};
    ExpectBadInput("cal.json: 'samples.rejected' is not");
  }
  file_["samples"] = {{"rejected", std::numeric_limits<int>::max()},
                      {"init_rejected", 1}};
  ExpectBadInput("add up beyond a count");
}

// Noise levels of 1e-300 make every residual about 1e300 sigmas: each is
// counted beyond the histogram (its bin was cast to int, undefined).
TEST_F(BuildReportTest, HugeResidualsAreCountedBeyondTheHistogram) {
  file_["noise"] = {{"mag", 1e-300}, {"acc", 1e-300}};
  const StatusOr<std::string> page = Build();
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_NE(page->find("200 samples, 200 beyond 5"), std::string::npos);
  EXPECT_TRUE(testing::PlotsAreFinite(*page));
}

// Times a whole double range apart, and 10^20 s apart by its resolution
// (one step of 16384 s): the time plots drew NaN positions, and their tick
// loop never ended.
TEST_F(BuildReportTest, ExtremeTimesDrawFinitePlots) {
  for (int i = 0; i < kSamples; ++i) {
    recording_.time[i] = 1.7e308 * (2.0 * i / (kSamples - 1) - 1);
  }
  StatusOr<std::string> page = Build();
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_TRUE(testing::PlotsAreFinite(*page));
  for (int i = 0; i < kSamples; ++i) recording_.time[i] = 1e20 + 16384.0 * i;
  page = Build();
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_TRUE(testing::PlotsAreFinite(*page));
}

// A range two representable doubles wide at 10^20: ticks as far apart as
// those doubles, so the tick loop (v += step) stood still.
TEST(PlotTest, NarrowRangeEndsItsTicks) {
  const double a = 1e20, b = std::nextafter(a, 2 * a);
  Plot plot(360, 260, {a, b}, {0, 1});
  plot.Points({{a, 0.5}, {b, 0.5}}, "#000");
  const std::string svg = plot.Svg();
  EXPECT_TRUE(testing::PlotsAreFinite(svg));
  EXPECT_NE(svg.find("<circle"), std::string::npos);
}

// Ranges beyond the largest double (a margin added to 1.7e308), NaN and
// inverted: finite positions, with equal aspect too.
TEST(PlotTest, UnboundedRangesDrawFinitePositions) {
  const Range huge = RangeOf({-1.7e308, 1.7e308});
  for (const Range& range :
       {huge, Range{NAN, 1.0}, Range{5.0, -5.0}, Range{-INFINITY, INFINITY}}) {
    for (bool equal_aspect : {false, true}) {
      Plot plot(360, 320, range, huge, equal_aspect);
      plot.Points({{1.7e308, -1.7e308}, {0, 0}}, "#000");
      plot.Line({{-1.7e308, 0}, {1.7e308, 1}}, "#000");
      plot.Rect(-1e308, -1e308, 1e308, 1e308, "#fff");
      EXPECT_TRUE(testing::PlotsAreFinite(plot.Svg()))
          << range.min << ".." << range.max << " " << equal_aspect;
    }
  }
}

}  // namespace
}  // namespace fieldcal
