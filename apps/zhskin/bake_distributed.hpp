// `zhskin bake --mpi` and `zhskin bake --batch FILE` (bake_mpi_cli.cpp, bake_batch.cpp):
// the options cmd_bake.cpp adds, and the runner its callback tries first.
#pragma once

#include <CLI/CLI.hpp>
#include <memory>
#include <string>
#include <vector>

#include "zhskin/offline/bake.hpp"

namespace zhskin::mpi {
class Session;  // zhskin/mpi/bake_mpi.hpp (built with MPI only)
}

namespace zhskin::cli {

struct DistributedBakeOptions {
  bool mpi = false;   // --mpi: one bake spread over the ranks of mpirun
  std::string batch;  // --batch FILE: the jobs of a batch job file
  // --mpi-unit with --batch --mpi: "frame" (every job over all ranks), "job" (whole jobs
  // per rank), "auto" (job when the batch has at least as many jobs as ranks).
  std::string unit = "auto";
};
std::shared_ptr<DistributedBakeOptions> add_distributed_bake_options(CLI::App* bake);

// The plain `zhskin bake` arguments, which a batch uses as the defaults of its jobs.
struct BakeArgs {
  std::string input, output;
  BakeSettings settings;
  int threads = 0;
  bool resume = false;
};

// Runs `zhskin bake` with --mpi and/or --batch and returns true; returns false (doing
// nothing) for a plain bake, after checking that FILE and -o were given.
bool run_distributed_bake(const DistributedBakeOptions& options, const BakeArgs& args);

// One job of a batch file (docs/formats.md "Batch job file").
struct BatchJob {
  std::string character, output;  // paths, relative ones resolved against the batch file
  BakeSettings settings;
};
// Reads and validates a batch file; `defaults` (the command line's settings) fill in what
// neither the file's "settings" nor the job give. Throws Error naming the file.
std::vector<BatchJob> load_batch(const std::string& path, const BakeSettings& defaults);

// What happened to each job of a batch.
struct BatchSummary {
  std::size_t baked = 0, skipped = 0, failed = 0;
};

// One distributed bake job (collective; MPI builds only). Prints its summary on rank 0
// unless quiet.
void run_bake_mpi(const mpi::Session& session, const std::string& input, const BakeSettings& settings, bool resume,
                  const std::string& output, bool quiet);

// The batch loop, with or without MPI (session null: this process alone). Every job is
// attempted; a job that fails is reported on its own line. Under MPI, whole_jobs gives
// each rank whole jobs (job k to rank k mod N, each baked by one process); otherwise every
// job is spread over all ranks. The summary counts every rank's jobs.
BatchSummary run_batch(const std::string& batch_path, const BakeArgs& args, const mpi::Session* session,
                       bool whole_jobs = false);

}  // namespace zhskin::cli
