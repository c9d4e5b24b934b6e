// `zhskin bake --batch FILE`: the batch job file (docs/formats.md "Batch job file") and the
// loop over its jobs, skipping those already baked from the same inputs.
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "bake_distributed.hpp"
#include "stages.hpp"
#include "zhskin/offline/bake_up_to_date.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#ifdef ZHSKIN_HAVE_MPI
#include "zhskin/mpi/bake_mpi.hpp"
#endif

namespace zhskin::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Applies the settings keys of one JSON object ("settings" or a job) to s; `where` names
// the object in errors. Returns false for a key that is not a setting.
bool apply_setting(const std::string& file, const std::string& where, const std::string& key, const json& v,
                   BakeSettings& s) {
  auto bad = [&](const char* want) { fail(file, where + ": \"" + key + "\" must be " + want); };
  if (key == "frames" || key == "rays") {
    if (!v.is_number_integer()) bad("an integer");
    const auto n = v.get<long long>();
    if (n < 0 || n > (1 << 30)) bad("a non-negative integer");
    (key == "frames" ? s.frames : s.rays) = static_cast<int>(n);
  } else if (key == "seed") {
    if (!v.is_number_unsigned()) bad("a non-negative integer");
    s.seed = v.get<std::uint64_t>();
  } else if (key == "offset") {
    if (!v.is_number()) bad("a number");
    s.offset_fraction = v.get<double>();
  } else if (key == "augment" || key == "holdout") {
    if (!v.is_string()) bad("a string");
    if (key == "augment") {
      try {
        s.augment = parse_bake_augment(v.get<std::string>());
      } catch (const Error& e) {
        fail(file, where + ": " + e.what());
      }
    } else {
      s.holdout = v.get<std::string>();
    }
  } else if (key == "augment_rays") {
    if (!v.is_number_integer()) bad("an integer");
    const auto n = v.get<long long>();
    if (n < 0 || n > (1 << 30)) bad("a non-negative integer");
    s.augment_rays = static_cast<int>(n);
  } else if (key == "animations") {
    if (!v.is_array()) bad("an array of clip names");
    s.animations.clear();
    for (const json& a : v) {
      if (!a.is_string()) bad("an array of clip names");
      s.animations.push_back(a.get<std::string>());
    }
  } else {
    return false;
  }
  return true;
}

std::string resolve_path(const std::string& batch_file, const std::string& p) {
  const fs::path path(p);
  if (path.is_absolute()) return p;
  return (fs::path(batch_file).parent_path() / path).lexically_normal().string();
}

int session_size(const mpi::Session* session) {
#ifdef ZHSKIN_HAVE_MPI
  return session ? session->size() : 1;
#else
  (void)session;
  return 1;
#endif
}

int session_rank(const mpi::Session* session) {
#ifdef ZHSKIN_HAVE_MPI
  return session ? session->rank() : 0;
#else
  (void)session;
  return 0;
#endif
}

}  // namespace

std::vector<BatchJob> load_batch(const std::string& path, const BakeSettings& defaults) {
  const std::vector<std::uint8_t> bytes = read_file(path);
  json j;
  try {
    j = json::parse(bytes.begin(), bytes.end());
  } catch (const json::exception& e) {
    fail(path, std::string("not a valid JSON batch job file: ") + e.what());
  }
  if (!j.is_object() || !j.contains("jobs")) fail(path, "a batch job file is a JSON object with a \"jobs\" array");
  BakeSettings base = defaults;
  for (const auto& [key, v] : j.items()) {
    if (key == "jobs" || key == "comment") continue;
    if (key != "settings") fail(path, "unknown top-level key \"" + key + "\" (expected settings, jobs, comment)");
    if (!v.is_object()) fail(path, "\"settings\" must be an object");
    for (const auto& [k, x] : v.items())
      if (!apply_setting(path, "settings", k, x, base))
        fail(path, "settings: unknown key \"" + k + "\" (expected animations, frames, rays, seed, offset)");
  }
  const json& list = j["jobs"];
  if (!list.is_array() || list.empty()) fail(path, "\"jobs\" must be a non-empty array");
  if (list.size() > 1000000) fail(path, "absurd number of jobs");
  std::vector<BatchJob> jobs;
  std::set<std::string> outputs;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string where = "job " + std::to_string(i + 1);
    const json& o = list[i];
    if (!o.is_object()) fail(path, where + ": must be an object with \"character\" and \"output\"");
    BatchJob job;
    job.settings = base;
    for (const auto& [k, x] : o.items()) {
      if (k == "character" || k == "output") {
        if (!x.is_string() || x.get<std::string>().empty()) fail(path, where + ": \"" + k + "\" must be a non-empty path");
        (k == "character" ? job.character : job.output) = resolve_path(path, x.get<std::string>());
      } else if (k != "comment" && !apply_setting(path, where, k, x, job.settings)) {
        fail(path, where + ": unknown key \"" + k +
                       "\" (expected character, output, animations, frames, rays, seed, offset, comment)");
      }
    }
    if (job.character.empty() || job.output.empty()) fail(path, where + ": needs \"character\" and \"output\"");
    if (!outputs.insert(fs::absolute(job.output).lexically_normal().string()).second)
      fail(path, where + ": output " + job.output + " is already written by an earlier job");
    jobs.push_back(std::move(job));
  }
  return jobs;
}

BatchSummary run_batch(const std::string& batch_path, const BakeArgs& args, const mpi::Session* session,
                       bool whole_jobs) {
  const int rank = session_rank(session), ranks = session_size(session);
  // shared: every job is baked by all ranks together (bake_distributed); otherwise each
  // process bakes whole jobs alone, job k on rank k mod ranks.
  const bool shared = session != nullptr && !whole_jobs;
  const bool speaker = !shared || rank == 0;  // prints the lines of the jobs it runs
  // With shared jobs every step that can fail runs on all ranks together
  // (collective_step), so that they agree on what failed and stay in step.
  auto step = [&](const std::function<void()>& f) {
#ifdef ZHSKIN_HAVE_MPI
    if (shared) return mpi::collective_step(f);
#endif
    f();
  };
  std::vector<BatchJob> jobs;
#ifdef ZHSKIN_HAVE_MPI
  if (session) mpi::collective_step([&] { jobs = load_batch(batch_path, args.settings); });
  else
#endif
    jobs = load_batch(batch_path, args.settings);

  BatchSummary sum;
  for (std::size_t k = 0; k < jobs.size(); ++k) {
    if (!shared && std::size_t(rank) != k % std::size_t(ranks)) continue;
    const BatchJob& job = jobs[k];
    std::string tag = "[" + std::to_string(k + 1) + "/" + std::to_string(jobs.size()) + "]";
    if (session && !shared) tag += " rank " + std::to_string(rank);
    try {
      Character character;
      step([&] { character = load_any_character(job.character); });
      // One process reads the existing output; with shared jobs every rank follows rank 0.
      bool current = false;
      std::string why;
      step([&] {
        if (!speaker) return;
        current = bake_up_to_date(job.output, character, job.settings, &why);
        if (!current && fs::path(job.output).has_parent_path()) fs::create_directories(fs::path(job.output).parent_path());
      });
#ifdef ZHSKIN_HAVE_MPI
      if (shared) current = mpi::broadcast_flag(current);
#endif
      if (current) {
        if (speaker) std::printf("batch %s: skipped %s (already baked from the same inputs)\n", tag.c_str(), job.output.c_str());
        ++sum.skipped;
        continue;
      }
      if (speaker) std::printf("batch %s: baking %s (%s)\n", tag.c_str(), job.output.c_str(), why.c_str());
      std::fflush(stdout);
#ifdef ZHSKIN_HAVE_MPI
      if (shared) {
        run_bake_mpi(*session, job.character, job.settings, args.resume, job.output, false);
        ++sum.baked;
        continue;
      }
#endif
      run_bake(job.character, job.settings, args.threads, args.resume, job.output, false);
      ++sum.baked;
    } catch (const Error& e) {
      ++sum.failed;
      if (speaker) std::fprintf(stderr, "zhskin: error: batch %s: %s\n", tag.c_str(), e.what());
    }
  }
#ifdef ZHSKIN_HAVE_MPI
  if (session && !shared) {
    std::vector<std::uint64_t> counts = {sum.baked, sum.skipped, sum.failed};
    mpi::sum_over_ranks(counts);
    sum = {counts[0], counts[1], counts[2]};
  }
#endif
  if (rank == 0)
    std::printf("batch %s: %zu baked, %zu skipped, %zu failed\n", batch_path.c_str(), sum.baked, sum.skipped,
                sum.failed);
  return sum;
}

}  // namespace zhskin::cli
