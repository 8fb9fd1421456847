// Stretches of a recording that hold flagged samples (readings a robust
// step rejected), named by time or sample index for messages and reports.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace fieldcal {

/// Where the columns of a fit come from in their recording.
struct SampleOrigin {
  /// Recording sample per column (empty: the column index itself).
  std::vector<int> index;
  /// Seconds per column (empty: the recording has no time column).
  Eigen::VectorXd time;
};

/// Recording samples [first, last] of one stretch, `count` of them flagged;
/// the times are NaN without a time column.
struct SampleRange {
  int first = 0;
  int last = 0;
  double first_time = 0.0;
  double last_time = 0.0;
  int count = 0;
};

/// Flagged runs separated by at most this many unflagged columns are one
/// stretch: readings that happen to fit inside a disturbed stretch (a
/// shifted shell crosses the true one) do not split it.
constexpr int kRangeGap = 5;

/// The stretches of flagged columns, in recording order.
std::vector<SampleRange> FlaggedRanges(const std::vector<bool>& flagged,
                                       const SampleOrigin& origin,
                                       int max_gap = kRangeGap);

/// "t 4.80-8.38 s (170)" per stretch ("t 9.10 s" for one sample), or
/// "samples 240-419 (170)" ("sample 455") without times: the `max_listed`
/// largest in recording order, then "and K more (M samples)".
std::string DescribeRanges(const std::vector<SampleRange>& ranges,
                           int max_listed);

}  // namespace fieldcal
