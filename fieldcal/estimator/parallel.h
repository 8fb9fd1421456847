// Work split over threads.
#pragma once

#include <functional>

namespace fieldcal {

/// Runs body(0), ..., body(count - 1) on num_threads threads (each index
/// once; order unspecified). after(done) is called, serialised, after each.
/// For results that do not depend on the thread count, each index writes
/// its own slot and the slots are combined in index order afterwards.
/// Threads the system cannot start are done without: their indices run on
/// the others (at worst all on the caller's).
void ParallelFor(int count, int num_threads,
                 const std::function<void(int)>& body,
                 const std::function<void(int)>& after = nullptr);

/// The most threads per core ThreadCount gives.
constexpr int kThreadsPerCore = 4;

/// A requested thread count (--num_threads): 0 means all cores; at most
/// kThreadsPerCore per core.
int ThreadCount(int requested);

/// Indices per chunk of ParallelForChunks.
constexpr int kIndicesPerChunk = 16384;

/// Number of chunks ParallelForChunks splits [0, count) into.
int NumChunks(int count, int indices_per_chunk = kIndicesPerChunk);

/// ParallelFor over fixed chunks of [0, count): body(chunk, begin, end) for
/// chunk c = [c k, min(count, (c + 1) k)), k = indices_per_chunk.
/// The chunks do not depend on num_threads, so neither do per-chunk results
/// combined in chunk order.
void ParallelForChunks(
    int count, int num_threads,
    const std::function<void(int chunk, int begin, int end)>& body,
    int indices_per_chunk = kIndicesPerChunk);

}  // namespace fieldcal
