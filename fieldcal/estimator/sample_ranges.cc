#include "fieldcal/estimator/sample_ranges.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <glog/logging.h>

namespace fieldcal {

std::vector<SampleRange> FlaggedRanges(const std::vector<bool>& flagged,
                                       const SampleOrigin& origin,
                                       int max_gap) {
  const int n = static_cast<int>(flagged.size());
  CHECK(origin.index.empty() || origin.index.size() == flagged.size());
  CHECK(origin.time.size() == 0 || origin.time.size() == n);
  const auto sample = [&](int column) {
    return origin.index.empty() ? column : origin.index[column];
  };
  const auto time = [&](int column) {
    return origin.time.size() ? origin.time[column] : NAN;
  };
  std::vector<SampleRange> ranges;
  int last = 0;  // last flagged column
  for (int i = 0; i < n; ++i) {
    if (!flagged[i]) continue;
    if (ranges.empty() || i - last > max_gap + 1) {
      ranges.push_back({sample(i), sample(i), time(i), time(i), 0});
    }
    SampleRange& range = ranges.back();
    range.last = sample(i);
    range.last_time = time(i);
    ++range.count;
    last = i;
  }
  return ranges;
}

std::string DescribeRanges(const std::vector<SampleRange>& ranges,
                           int max_listed) {
  std::vector<int> order(ranges.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return ranges[a].count > ranges[b].count;
  });
  const int listed = std::min<int>(max_listed, order.size());
  std::sort(order.begin(), order.begin() + listed);
  std::string out;
  char text[96];
  for (int k = 0; k < listed; ++k) {
    const SampleRange& r = ranges[order[k]];
    if (std::isnan(r.first_time) && r.first == r.last) {
      std::snprintf(text, sizeof text, "sample %d", r.first);
    } else if (std::isnan(r.first_time)) {
      std::snprintf(text, sizeof text, "samples %d-%d (%d)", r.first, r.last,
                    r.count);
    } else if (r.first == r.last) {
      std::snprintf(text, sizeof text, "t %.2f s", r.first_time);
    } else {
      std::snprintf(text, sizeof text, "t %.2f-%.2f s (%d)", r.first_time,
                    r.last_time, r.count);
    }
    out += (k ? ", " : "") + std::string(text);
  }
  int more = 0;
  for (size_t k = listed; k < order.size(); ++k) more += ranges[order[k]].count;
  if (listed < static_cast<int>(order.size())) {
    std::snprintf(text, sizeof text, ", and %d more (%d samples)",
                  static_cast<int>(order.size()) - listed, more);
    out += text;
  }
  return out;
}

}  // namespace fieldcal
