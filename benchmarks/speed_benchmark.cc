// Speed of each stage over the number of samples (Google Benchmark):
// reading and loading a CSV recording, the ellipsoid fit, the projection fit, the joint
// solve (known noise; it runs on one thread), its covariance, the Cramer-Rao bound
// and the latent ML; and the whole calibration (Calibrate(), the tool's
// default: selection, robust start, joint with estimated noise and
// covariance, diagnosis) on an in-memory recording. Timings are reported,
// never asserted.
//
//   speed_benchmark --benchmark_filter=Joint --benchmark_min_time=0.2
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/recording.h"
#include "fieldcal/io/table.h"
#include "apps/memory.h"
#include "fieldcal/estimator/bound.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/own_norm.h"
#include "fieldcal/estimator/ml.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"

namespace fieldcal {
namespace {

constexpr int kSmallestCount = 100;
constexpr int kLargestCount = 1000000;
// The latent ML keeps one attitude block per sample; at 10^6 samples one
// solve takes minutes and gigabytes, so it stops at 10^5.
constexpr int kLargestMlCount = 1000000;

// The seed paper's simulation at n samples, made once per n.
const Simulation& SimulationOf(int n) {
  static std::map<int, std::unique_ptr<Simulation>> cache;
  std::unique_ptr<Simulation>& sim = cache[n];
  if (!sim) {
    SimulationOptions options;
    options.samples = n;
    sim = std::make_unique<Simulation>(Simulate(options));
  }
  return *sim;
}

const Calibration& TwoStepOf(int n) {
  static std::map<int, Calibration> cache;
  if (!cache.count(n)) {
    const Simulation& sim = SimulationOf(n);
    cache[n] = CalibrateTwoStep(sim.mag, sim.acc, TwoStepOptions()).value();
  }
  return cache.at(n);
}

JointOptions KnownNoise(const Simulation& sim, int threads) {
  JointOptions options;
  options.mag_noise = sim.mag_noise;
  options.acc_noise = sim.acc_noise;
  options.num_threads = threads;
  options.compute_covariance = false;
  return options;
}

void SetItems(benchmark::State& state) {
  state.SetItemsProcessed(state.iterations() * state.range(0));
}

// The recording as the simulate subcommand writes it (a plain numeric CSV,
// 17 significant digits), made once per n.
const std::string& CsvOf(int n) {
  static std::map<int, std::string> cache;
  std::string& text = cache[n];
  if (text.empty()) {
    const Simulation& sim = SimulationOf(n);
    std::ostringstream csv;
    csv.precision(17);
    csv << "t,mx,my,mz,ax,ay,az\n";
    for (int i = 0; i < sim.mag.cols(); ++i) {
      csv << i * 0.01 << "," << sim.mag(0, i) << "," << sim.mag(1, i) << ","
          << sim.mag(2, i) << "," << sim.acc(0, i) << "," << sim.acc(1, i)
          << "," << sim.acc(2, i) << "\n";
    }
    text = csv.str();
  }
  return text;
}

// CsvOf(n) in a temporary file while it lives.
class TemporaryCsv {
 public:
  explicit TemporaryCsv(int n)
      : path_((std::filesystem::temp_directory_path() /
               ("fieldcal_bench_" + std::to_string(n) + ".csv"))
                  .string()) {
    CHECK(io::WriteFileAtomically(path_, CsvOf(n)).ok());
  }
  ~TemporaryCsv() { std::filesystem::remove(path_); }
  const std::string& path() const { return path_; }

 private:
  const std::string path_;
};

void SetBytes(benchmark::State& state) {
  state.SetBytesProcessed(state.iterations() * CsvOf(state.range(0)).size());
  state.counters["MB"] = CsvOf(state.range(0)).size() / 1e6;
}

// The table reader on the file (block reads and the parse: the loading
// target is >= 500 MB/s on one core) and on its text in memory.
void BM_ReadTable(benchmark::State& state) {
  const TemporaryCsv file(state.range(0));
  for (auto _ : state) {
    StatusOr<io::Table> table = io::ReadTable(file.path());
    CHECK(table.ok()) << table.status().message();
    benchmark::DoNotOptimize(table->values.data());
  }
  SetBytes(state);
}

void BM_ParseTable(benchmark::State& state) {
  const std::string& text = CsvOf(state.range(0));
  for (auto _ : state) {
    StatusOr<io::Table> table = io::ParseTable(text, "memory.csv");
    CHECK(table.ok()) << table.status().message();
    benchmark::DoNotOptimize(table->values.data());
  }
  SetBytes(state);
}

// The whole of loading: the table read, ordered in time, split into sensors.
void BM_LoadRecording(benchmark::State& state) {
  const TemporaryCsv file(state.range(0));
  io::InputOptions options;
  options.mag_path = file.path();
  options.time_column = "t";
  for (auto _ : state) {
    StatusOr<io::Recording> recording = io::LoadRecording(options);
    CHECK(recording.ok()) << recording.status().message();
    benchmark::DoNotOptimize(recording->mag.data());
  }
  SetItems(state);
  SetBytes(state);
}

void BM_FitEllipsoid(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  for (auto _ : state) {
    benchmark::DoNotOptimize(FitEllipsoid(sim.mag, 1.0).value().K(0, 0));
  }
  SetItems(state);
}

// The own-norm reference of the norm pull and the decoupling (own_norm.h).
void BM_FitOwnNorm(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        FitOwnNorm(sim.mag, {}, 1.0, RefinementOptions()).value().sigma);
  }
  SetItems(state);
}

void BM_FitProjection(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  const SensorCalibration mag = TwoStepOf(state.range(0)).mag;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        FitProjection(sim.mag, sim.acc, mag, TwoStepOptions())
            .value()
            .angle_rad);
  }
  SetItems(state);
}

void BM_TwoStep(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        CalibrateTwoStep(sim.mag, sim.acc, TwoStepOptions()).value().angle_rad);
  }
  SetItems(state);
}

// One evaluation of the joint cost's residuals and Jacobian over all samples
// at the two-step start, batches as the solver has them: the work of one LM
// iteration that autodiff does (count instructions with callgrind on this).
void BM_JointJacobian(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  CalibrationBlocks blocks =
      CalibrationBlocks::FromCalibration(TwoStepOf(state.range(0)));
  const NoiseModel noise{sim.mag_noise, sim.acc_noise, 1.0, 1.0};
  const int n = static_cast<int>(sim.mag.cols());
  const int batch = kSamplesPerBatch;
  std::vector<double> residuals(3 * batch);
  std::vector<std::vector<double>> jacobians;
  for (int size : blocks.Sizes()) jacobians.emplace_back(3 * batch * size);
  std::vector<double*> jacobian_pointers;
  for (auto& j : jacobians) jacobian_pointers.push_back(j.data());
  const std::vector<double*> parameters = blocks.Pointers();
  for (auto _ : state) {
    for (int begin = 0; begin < n; begin += batch) {
      const SampleBatchCost cost(
          sim.mag, sim.acc, begin, std::min(n, begin + batch), blocks.mag_form,
          blocks.acc_form, noise, nullptr, nullptr, nullptr);
      CHECK(cost.Evaluate(parameters.data(), residuals.data(),
                          jacobian_pointers.data()));
    }
    benchmark::DoNotOptimize(jacobians[0].data());
  }
  SetItems(state);
}

// Args: samples, threads.
void BM_JointSolve(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  const Calibration& initial = TwoStepOf(state.range(0));
  const JointOptions options = KnownNoise(sim, 1);  // the solve's one thread
  int iterations = 0;
  for (auto _ : state) {
    StatusOr<JointResult> result =
        CalibrateJoint(sim.mag, sim.acc, initial, options);
    CHECK(result.ok()) << result.status().message();
    iterations = result->iterations;
  }
  SetItems(state);
  state.counters["lm_iterations"] = iterations;
}

// Args: samples, threads. Only the covariance, timed by the estimator.
void BM_Covariance(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  JointOptions options = KnownNoise(sim, state.range(1));
  options.compute_covariance = true;
  // Start at the solution so the solve is short; its time is not counted.
  const Calibration start =
      CalibrateJoint(sim.mag, sim.acc, TwoStepOf(state.range(0)), options)
          .value()
          .calibration;
  for (auto _ : state) {
    StatusOr<JointResult> result =
        CalibrateJoint(sim.mag, sim.acc, start, options);
    CHECK(result.ok()) << result.status().message();
    state.SetIterationTime(result->covariance_seconds);
  }
  SetItems(state);
}

void BM_Bound(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  for (auto _ : state) {
    StatusOr<Uncertainty> bound =
        CramerRaoBound(sim.truth, sim.attitude, sim.mag_noise, sim.acc_noise,
                       Gauge::kMagUpper);
    CHECK(bound.ok()) << bound.status().message();
    benchmark::DoNotOptimize(bound->covariance(0, 0));
  }
  SetItems(state);
}

// From the joint solution, known noise, with its covariance and bias
// correction; the threads are those of the work outside the solve, which
// runs on one (MlOptions::num_threads).
void BM_Ml(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  const Calibration initial =
      CalibrateJoint(sim.mag, sim.acc, TwoStepOf(state.range(0)),
                     KnownNoise(sim, 2))
          .value()
          .calibration;
  MlOptions options;
  options.mag_noise = sim.mag_noise;
  options.acc_noise = sim.acc_noise;
  options.num_threads = state.range(1);
  for (auto _ : state) {
    StatusOr<MlResult> result = CalibrateMl(sim.mag, sim.acc, initial, options);
    CHECK(result.ok()) << result.status().message();
    benchmark::DoNotOptimize(result->calibration.angle_rad);
  }
  SetItems(state);
}

// The whole pipeline with the tool's defaults, as `fieldcal calibrate
// --select_static=false` runs it after loading (simulated random attitudes
// are never still).
void BM_Calibrate(benchmark::State& state) {
  const Simulation& sim = SimulationOf(state.range(0));
  Recording recording;
  recording.mag = sim.mag;
  recording.acc = sim.acc;
  CalibrationOptions options;
  options.selection.select_static = false;
  options.refinement.num_threads = state.range(1);
  for (auto _ : state) {
    StatusOr<CalibrationResult> result = Calibrate(recording, options);
    CHECK(result.ok()) << result.status().message();
    benchmark::DoNotOptimize(result->calibration.angle_rad);
  }
  SetItems(state);
}

void SampleCounts(benchmark::internal::Benchmark* b, int max_samples,
                  bool threads) {
  for (int n = kSmallestCount; n <= max_samples; n *= 10) {
    if (threads) {
      b->Args({n, 1})->Args({n, 2});
    } else {
      b->Arg(n);
    }
  }
  b->Unit(benchmark::kMillisecond);
}

BENCHMARK(BM_ReadTable)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_ParseTable)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_LoadRecording)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_FitEllipsoid)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_FitOwnNorm)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_FitProjection)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_TwoStep)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_JointJacobian)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_JointSolve)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_Covariance)->UseManualTime()->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, true);
});
BENCHMARK(BM_Bound)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, false);
});
BENCHMARK(BM_Ml)->Apply([](auto* b) {
  SampleCounts(b, kLargestMlCount, true);
});
BENCHMARK(BM_Calibrate)->Apply([](auto* b) {
  SampleCounts(b, kLargestCount, true);
});

}  // namespace
}  // namespace fieldcal

// The tool's allocator policy (apps/memory.h), so that the large sizes are
// timed as the tool runs them.
int main(int argc, char** argv) {
  fieldcal::apps::SetAllocatorPolicy();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
