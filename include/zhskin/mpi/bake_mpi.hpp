// Distributed bakes over MPI (docs/scaling.md): `mpirun -np N zhskin bake --mpi ...`.
//
// Every rank resolves the same job as a single-process bake (bake_visibility's frame list),
// the frames not yet baked are dealt round-robin to the ranks, and each rank bakes its share
// with all its threads (TBB), appending every finished frame to its own part file
// OUT.partial.r<rank> (the checkpoint format of docs/formats.md) and sending it to rank 0.
// Rank 0 gathers the frames and writes OUT with save_bake: the same bytes as a
// single-process bake of the same character and settings, whatever the number of ranks,
// because every frame is computed independently by the same code.
//
// A rank that dies loses only the frame it was baking: a run with `resume` (any number of
// ranks) reads every part file (and a single-process OUT.partial), keeps every complete
// record whose fingerprint matches, and deals out only the frames still missing.
//
// The MPI calls live in src/mpi; this header needs no mpi.h. Built only when CMake finds MPI
// (ZHSKIN_WITH_MPI).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "zhskin/offline/bake.hpp"

namespace zhskin::mpi {

// MPI_Init / MPI_Finalize (MPI_COMM_WORLD) for the life of the object; one per process.
class Session {
 public:
  Session(int* argc, char*** argv);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
  int rank() const { return rank_; }
  int size() const { return size_; }
  int local_size() const { return local_size_; }  // ranks on this node (shared memory)

 private:
  int rank_ = 0, size_ = 1, local_size_ = 1;
};

// Runs step on every rank. When it throws Error on any rank, it throws Error on every rank,
// all with the message of the lowest failing rank, so that the ranks stay in step (callers
// print it on rank 0 only). Collective.
void collective_step(const std::function<void()>& step);

// Rank 0 broadcasts value to every rank. Collective.
bool broadcast_flag(bool value);

// Element-wise sum over all ranks, the result on every rank. Collective.
void sum_over_ranks(std::vector<std::uint64_t>& values);

struct DistributedBakeRun {
  std::string output;   // the bake file rank 0 writes; part files beside it
  bool resume = false;  // reuse the part files of an earlier run (same settings only)
};

struct RankStats {
  std::uint64_t frames = 0;      // frames this rank baked
  double bake_seconds = 0;       // its time inside bake_visibility
  std::uint64_t bytes_sent = 0;  // frame records it sent to rank 0
};

struct DistributedBakeResult {
  Bake bake;                        // rank 0: the whole bake (as written); other ranks: empty
  std::size_t frames = 0, vertices = 0;
  std::size_t resumed_frames = 0;   // frames taken from part files
  std::size_t record_bytes = 0;     // bytes of one frame on the wire
  double seconds = 0;               // wall time of the whole call
  std::vector<RankStats> ranks;     // rank 0: one entry per rank
};

// Bakes c with settings across all ranks of MPI_COMM_WORLD and writes run.output on rank 0
// (atomically), then removes the part files. Collective: every rank passes the same
// character and settings. Errors before and after the bake are thrown on every rank (see
// collective_step); an error during it (a part file that cannot be written) aborts the job
// with MPI_Abort after printing it, leaving the part files for a resume.
DistributedBakeResult bake_distributed(const Character& c, const BakeSettings& settings,
                                       const DistributedBakeRun& run);

// The part files of a distributed bake of `output` that exist now: OUT.partial.r<k> for any
// k, and OUT.partial (a single-process checkpoint). Sorted.
std::vector<std::string> part_files(const std::string& output);
std::string part_file(const std::string& output, int rank);

}  // namespace zhskin::mpi
