// Wall-clock timing of the estimators' stages.
#pragma once

#include <chrono>

namespace fieldcal {

/// Wall-clock seconds from `since` to now (steady clock).
inline double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since)
      .count();
}

}  // namespace fieldcal
