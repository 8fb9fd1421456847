// Work split over threads.
#pragma once

#include <functional>

namespace fieldcal {

/// Runs body(0), ..., body(count - 1) on num_threads threads (each index
/// once; order unspecified). after(done) is called, serialised, after each.
/// For results that do not depend on the thread count, each index writes
/// its own slot and the slots are combined in index order afterwards.
void ParallelFor(int count, int num_threads,
                 const std::function<void(int)>& body,
                 const std::function<void(int)>& after = nullptr);

}  // namespace fieldcal
