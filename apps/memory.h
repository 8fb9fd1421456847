// The process's allocator policy, for the tool and its benchmarks alike.
#pragma once

#include <malloc.h>

namespace fieldcal::apps {

/// Keep freed memory for the next allocation instead of returning it to the
/// system: each stage of a large calibration (the table, the joint problem,
/// the latent problem) then reuses the pages the last one touched. Page
/// faults, slow on virtual machines, were a fifth of a 10^6-sample ML run;
/// the peak resident memory is unchanged. Call once, first thing in main.
inline void RetainFreedMemory() {
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 64 << 20);
}

}  // namespace fieldcal::apps
