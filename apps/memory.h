// The process's allocator policy, for the tool and its benchmarks alike, and
// the memory a calibration may use.
#pragma once

#include <malloc.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>

namespace fieldcal::apps {

/// Serve every allocation from one heap that keeps freed memory for reuse
/// and is backed by transparent huge pages. Each stage of a large
/// calibration (the table, the joint problem, the latent problem) then
/// reuses the pages the last one touched, and a first touch maps 2 MiB
/// instead of 4 KiB. Page faults cost about 11 us each on a virtual machine
/// like the CI's and were a fifth of a 10^6-sample ML run; with huge pages
/// the run's 600,000 faults drop to 2,000 (benchmarks/RESULTS.md, Speed).
/// The peak resident memory is unchanged. Call once, first thing in main.
inline void SetAllocatorPolicy() {
  mallopt(M_MMAP_MAX, 0);         // no block of its own, however large
  mallopt(M_TRIM_THRESHOLD, -1);  // never give the heap's top back
  mallopt(M_TOP_PAD, 64 << 20);
#if !defined(__SANITIZE_ADDRESS__)  // its allocator is not glibc's
  // Grow the heap by address space for half the machine's memory, not
  // touched, so not resident, and ask for huge pages in it; freed, it stays
  // the heap's top. Where the system has no huge pages the call is refused
  // and nothing changes.
  const long pages = sysconf(_SC_PHYS_PAGES), page_size = sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page_size <= 0) return;
  const size_t size = static_cast<size_t>(pages) * page_size / 2;
  void* reserved = std::malloc(size);
  if (reserved == nullptr) return;
  constexpr uintptr_t kHugePage = uintptr_t{2} << 20;
  const uintptr_t begin = reinterpret_cast<uintptr_t>(reserved);
  const uintptr_t first = (begin + kHugePage - 1) & ~(kHugePage - 1);
  const uintptr_t last = (begin + size) & ~(kHugePage - 1);
  if (first < last) {
    madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
  }
  std::free(reserved);
#endif
}

/// Peak address space per sample of `calibrate` (the table read, the
/// recording and the estimate), measured at 10^5 samples under ulimit -v:
/// the ml's latent problem, and the two-step's or joint's.
constexpr double kMlBytesPerSample = 4000;
constexpr double kJointBytesPerSample = 2000;

/// Bytes this process may use: the physical memory, or its address-space
/// limit (ulimit -v) where that is lower.
inline double MemoryLimit() {
  double limit = static_cast<double>(sysconf(_SC_PHYS_PAGES)) *
                 static_cast<double>(sysconf(_SC_PAGESIZE));
  struct rlimit address_space;
  if (getrlimit(RLIMIT_AS, &address_space) == 0 &&
      address_space.rlim_cur != RLIM_INFINITY) {
    limit = std::min(limit, static_cast<double>(address_space.rlim_cur));
  }
  return limit;
}

}  // namespace fieldcal::apps
