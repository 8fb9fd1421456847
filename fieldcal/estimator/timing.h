// Wall-clock and CPU timing of the estimators' and the tool's stages.
#pragma once

#include <time.h>

#include <chrono>
#include <string>
#include <utility>
#include <vector>

namespace fieldcal {

/// Wall-clock seconds from `since` to now (steady clock).
inline double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since)
      .count();
}

/// CPU seconds used by the calling thread so far.
inline double ThreadCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

/// Wall and thread-CPU time of one stage.
struct StageTime {
  std::string stage;  ///< "load", "selection", "two_step", "joint", ...
  double seconds = 0.0;
  double cpu_seconds = 0.0;
};

/// Times the scope it lives in: appends its stage to `timings` when it ends.
class StageTimer {
 public:
  StageTimer(std::string stage, std::vector<StageTime>* timings)
      : stage_(std::move(stage)),
        timings_(timings),
        wall_(std::chrono::steady_clock::now()),
        cpu_(ThreadCpuSeconds()) {}
  ~StageTimer() {
    timings_->push_back({stage_, Seconds(wall_), ThreadCpuSeconds() - cpu_});
  }
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;

 private:
  const std::string stage_;
  std::vector<StageTime>* timings_;
  const std::chrono::steady_clock::time_point wall_;
  const double cpu_;
};

}  // namespace fieldcal
