// `zhskin bake --mpi` / `--batch`: the options, the MPI session and the per-rank threads.

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <thread>

#include "bake_distributed.hpp"
#include "command.hpp"
#include "stages.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"
#ifdef ZHSKIN_HAVE_MPI
#include "zhskin/mpi/bake_mpi.hpp"
#include "zhskin/runtime/threads.hpp"
#endif

namespace zhskin::cli {
namespace {

// The number of processes mpirun (Open MPI, MPICH, Slurm's PMI) started, 1 outside it.
int launcher_world_size() {
  for (const char* var : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"})
    if (const char* v = std::getenv(var)) return std::max(1, std::atoi(v));
  return 1;
}

#ifdef ZHSKIN_HAVE_MPI
int hardware_threads() { return static_cast<int>(std::max(1u, std::thread::hardware_concurrency())); }

// Runs body in an MPI session. When it throws (on every rank, with one message:
// collective_step), rank 0 prints the message before MPI_Finalize and every rank exits 1
// after it: a rank that exited first would have mpirun kill rank 0 before its line is out.
void with_session(const std::function<void(const mpi::Session&)>& body) {
  bool failed = false;
  {
    mpi::Session session(nullptr, nullptr);
    try {
      body(session);
    } catch (const Error& e) {
      if (session.rank() == 0) print_error(e.what());
      failed = true;
    }
  }
  if (failed) std::exit(1);
}
#endif

}  // namespace

std::shared_ptr<DistributedBakeOptions> add_distributed_bake_options(CLI::App* bake) {
  auto o = std::make_shared<DistributedBakeOptions>();
  bake->add_flag("--mpi", o->mpi,
                 "Spread the bake over the ranks of mpirun (-np N); rank 0 writes OUTPUT, each rank checkpoints "
                 "to OUTPUT.partial.r<rank>");
  bake->add_option("--batch", o->batch,
                   "Bake every job of a batch job file (JSON, docs/formats.md), skipping those already baked; "
                   "no FILE or -o then");
  bake->add_option("--mpi-unit", o->unit,
                   "With --batch --mpi: frame (each job over all ranks), job (whole jobs per rank), auto (job when "
                   "there are at least as many jobs as ranks)")
      ->check(CLI::IsMember({"auto", "frame", "job"}))
      ->capture_default_str();
  return o;
}

#ifdef ZHSKIN_HAVE_MPI
void run_bake_mpi(const mpi::Session& session, const std::string& input, const BakeSettings& settings, bool resume,
                  const std::string& output, bool quiet) {
  Character character;
  mpi::collective_step([&] { character = load_any_character(input); });
  mpi::DistributedBakeRun run;
  run.output = output;
  run.resume = resume;
  const mpi::DistributedBakeResult r = mpi::bake_distributed(character, settings, run);
  if (quiet || session.rank() != 0) return;
  const int rays = r.bake.settings.rays;
  const std::size_t baked = r.frames - r.resumed_frames;
  const double traced = double(baked) * double(r.vertices) * (rays / 2);
  std::printf("baked %s: %zu frames (%zu resumed) x %zu vertices, %d rays (%d traced) per vertex, over %d ranks\n",
              input.c_str(), r.frames, r.resumed_frames, r.vertices, rays, rays / 2, session.size());
  std::printf("  %.2f s, %.1f M rays/s -> %s\n", r.seconds, r.seconds > 0 ? traced / r.seconds / 1e6 : 0.0,
              output.c_str());
  for (std::size_t k = 0; k < r.ranks.size(); ++k) {
    const mpi::RankStats& s = r.ranks[k];
    const double rank_rays = double(s.frames) * double(r.vertices) * (rays / 2);
    std::printf("  rank %zu: %llu frames in %.2f s (%.1f M rays/s), sent %llu bytes\n", k,
                static_cast<unsigned long long>(s.frames), s.bake_seconds,
                s.bake_seconds > 0 ? rank_rays / s.bake_seconds / 1e6 : 0.0,
                static_cast<unsigned long long>(s.bytes_sent));
  }
  std::printf("  communication: %zu bytes per frame record (%zu vertices x 2 x 16 f32 + %zu f64 features + index)\n",
              r.record_bytes, r.vertices, r.bake.feature_spec.size());
}
#endif

bool run_distributed_bake(const DistributedBakeOptions& o, const BakeArgs& a) {
  const int world = launcher_world_size();
  if (!o.mpi && world > 1)
    throw Error("bake: running under mpirun with " + std::to_string(world) +
                " processes but without --mpi: every process would bake the whole job (add --mpi)");
  if (!o.batch.empty()) {
    if (!a.input.empty() || !a.output.empty())
      throw Error("bake: --batch takes its characters and outputs from the job file: give no FILE or -o");
  } else if (a.input.empty() || a.output.empty()) {
    throw Error("bake: FILE and -o OUTPUT are required (or --batch JOBS.json)");
  }
  if (!o.mpi && o.batch.empty()) return false;
  auto check = [&](const BatchSummary& s) {
    if (s.failed > 0)
      throw Error("bake: --batch " + o.batch + ": " + std::to_string(s.failed) + " of " +
                  std::to_string(s.baked + s.skipped + s.failed) + " jobs failed (see above)");
  };
#ifndef ZHSKIN_HAVE_MPI
  if (o.mpi)
    throw Error("bake: --mpi: this zhskin was built without MPI (install libopenmpi-dev and reconfigure with "
                "-DZHSKIN_WITH_MPI=ON)");
  check(run_batch(o.batch, a, nullptr));
#else
  if (!o.mpi) {
    check(run_batch(o.batch, a, nullptr));
    return true;
  }
  with_session([&](const mpi::Session& session) {
    // Each rank's threads: --threads, else this node's cores shared by its ranks.
    const int threads = a.threads > 0 ? a.threads : std::max(1, hardware_threads() / session.local_size());
    const ThreadLimit limit(threads);
    if (o.batch.empty()) {
      run_bake_mpi(session, a.input, a.settings, a.resume, a.output, false);
      return;
    }
    BakeArgs per_rank = a;
    per_rank.threads = threads;
    bool whole_jobs = o.unit == "job";
    if (o.unit == "auto") {
      // Whole jobs cost no gathering and balance well once there are enough of them.
      std::size_t count = 0;
      mpi::collective_step([&] { count = load_batch(o.batch, a.settings).size(); });
      whole_jobs = count >= std::size_t(session.size());
    }
    check(run_batch(o.batch, per_rank, &session, whole_jobs));
  });
#endif
  return true;
}

}  // namespace zhskin::cli
