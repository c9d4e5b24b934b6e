// The distributed bake (zhskin/mpi/bake_mpi.hpp): frames dealt round-robin to the ranks, part
// files per rank, rank 0 gathers and writes the bake file.
#include "zhskin/mpi/bake_mpi.hpp"

#include <mpi.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <list>
#include <thread>

#include "bake_checkpoint.hpp"  // src/offline: bake_fingerprint, BakeCheckpoint
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/output_file.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin::mpi {
namespace {

constexpr int kFrameTag = 14;

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// One frame on the wire: u32 frame index, its features (f64 × w), then its unweighted and
// cosine-weighted visibility (f32 × V·16 each), as in a checkpoint record without checksum.
struct FrameRecord {
  std::size_t vertices, feature_width;
  std::size_t bytes() const { return 4 + feature_width * 8 + 2 * vertices * kShCoeffs * 4; }

  std::vector<std::uint8_t> pack(const Bake& b, std::size_t f) const {
    std::vector<std::uint8_t> out(bytes());
    std::uint8_t* p = out.data();
    const auto frame = static_cast<std::uint32_t>(f);
    const std::size_t nv = vertices * kShCoeffs;
    std::memcpy(p, &frame, 4), p += 4;
    std::memcpy(p, b.frame_features(f), feature_width * 8), p += feature_width * 8;
    std::memcpy(p, &b.visibility[f * nv], nv * 4), p += nv * 4;
    if (f < b.cos_frame_count()) std::memcpy(p, &b.visibility_cos[f * nv], nv * 4);  // else zeros: a synthetic pose
    return out;
  }
  std::uint32_t frame_of(const std::vector<std::uint8_t>& rec) const {
    std::uint32_t f;
    std::memcpy(&f, rec.data(), 4);
    return f;
  }
  void unpack(const std::vector<std::uint8_t>& rec, Bake& b) const {
    const std::size_t f = frame_of(rec), nv = vertices * kShCoeffs;
    const std::uint8_t* p = rec.data() + 4;
    std::memcpy(&b.features[f * feature_width], p, feature_width * 8), p += feature_width * 8;
    std::memcpy(&b.visibility[f * nv], p, nv * 4), p += nv * 4;
    if (f < b.cos_frame_count()) std::memcpy(&b.visibility_cos[f * nv], p, nv * 4);
  }
  void copy(const Bake& from, Bake& to, std::size_t f) const {
    const std::size_t nv = vertices * kShCoeffs;
    std::copy_n(from.frame_features(f), feature_width, &to.features[f * feature_width]);
    std::copy_n(&from.visibility[f * nv], nv, &to.visibility[f * nv]);
    if (f < from.cos_frame_count()) std::copy_n(&from.visibility_cos[f * nv], nv, &to.visibility_cos[f * nv]);
  }
};

// A barrier that waits by polling with short sleeps: Open MPI's blocking calls spin, which
// would take a core from ranks still baking on the same node.
void gentle_barrier() {
  MPI_Request request;
  MPI_Ibarrier(MPI_COMM_WORLD, &request);
  for (int done = 0;;) {
    MPI_Test(&request, &done, MPI_STATUS_IGNORE);
    if (done) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

[[noreturn]] void abort_job(int rank, const std::string& message) {
  std::fprintf(stderr, "zhskin: error: rank %d: %s\n", rank, message.c_str());
  std::fflush(stderr);
  MPI_Abort(MPI_COMM_WORLD, 1);
  std::abort();
}

// Rank 0's side of the gather: frame records from the other ranks, each checked against
// the assignment before it lands in the bake.
class Gatherer {
 public:
  Gatherer(const FrameRecord& rec, const std::vector<int>& owner, Bake& bake)
      : rec_(rec), owner_(owner), bake_(bake), got_(owner.size(), false) {
    for (int o : owner) expected_ += o > 0;
  }
  // Receives what has arrived (blocking: until every frame of the other ranks is in).
  void receive(bool blocking) {
    while (received_ < expected_) {
      int flag = 0;
      MPI_Status st;
      MPI_Iprobe(MPI_ANY_SOURCE, kFrameTag, MPI_COMM_WORLD, &flag, &st);
      if (!flag && !blocking) return;
      if (!flag) {
        // Waiting: poll gently rather than spin in MPI_Probe, which would take a core from
        // ranks still baking on this node.
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        continue;
      }
      int count = 0;
      MPI_Get_count(&st, MPI_BYTE, &count);
      if (std::size_t(count) != rec_.bytes()) abort_job(0, "frame record of the wrong size from rank " + std::to_string(st.MPI_SOURCE));
      buffer_.resize(rec_.bytes());
      MPI_Recv(buffer_.data(), count, MPI_BYTE, st.MPI_SOURCE, kFrameTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
      const std::size_t f = rec_.frame_of(buffer_);
      if (f >= owner_.size() || owner_[f] != st.MPI_SOURCE || got_[f])
        abort_job(0, "unexpected frame " + std::to_string(f) + " from rank " + std::to_string(st.MPI_SOURCE));
      rec_.unpack(buffer_, bake_);
      got_[f] = true;
      ++received_;
    }
  }

 private:
  const FrameRecord& rec_;
  const std::vector<int>& owner_;
  Bake& bake_;
  std::vector<bool> got_;
  std::vector<std::uint8_t> buffer_;
  std::size_t expected_ = 0, received_ = 0;
};

// A worker's side: non-blocking sends, so that baking goes on while rank 0 is busy.
class Sender {
 public:
  void send(std::vector<std::uint8_t> record) {
    bytes_ += record.size();
    pending_.push_back({std::move(record), MPI_REQUEST_NULL});
    auto& p = pending_.back();
    MPI_Isend(p.bytes.data(), static_cast<int>(p.bytes.size()), MPI_BYTE, 0, kFrameTag, MPI_COMM_WORLD, &p.request);
    // Free what has gone.
    for (auto it = pending_.begin(); it != pending_.end();) {
      int done = 0;
      MPI_Test(&it->request, &done, MPI_STATUS_IGNORE);
      it = done ? pending_.erase(it) : std::next(it);
    }
  }
  void finish() {  // polls gently, as Gatherer::receive does
    while (!pending_.empty()) {
      int done = 0;
      MPI_Test(&pending_.front().request, &done, MPI_STATUS_IGNORE);
      if (done) pending_.pop_front();
      else std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  std::uint64_t bytes() const { return bytes_; }

 private:
  struct Pending {
    std::vector<std::uint8_t> bytes;
    MPI_Request request;
  };
  std::list<Pending> pending_;
  std::uint64_t bytes_ = 0;
};

}  // namespace

std::string part_file(const std::string& output, int rank) { return output + ".partial.r" + std::to_string(rank); }

std::vector<std::string> part_files(const std::string& output) {
  namespace fs = std::filesystem;
  const fs::path out(output);
  const fs::path dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  const std::string stem = out.filename().string() + ".partial";
  std::vector<std::string> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    const std::string path = out.has_parent_path() ? (dir / name).string() : name;  // as `output` spells it
    if (name == stem) {
      found.push_back(path);
    } else if (name.size() > stem.size() + 2 && name.compare(0, stem.size() + 2, stem + ".r") == 0) {
      const std::string digits = name.substr(stem.size() + 2);
      if (std::all_of(digits.begin(), digits.end(), [](char ch) { return ch >= '0' && ch <= '9'; }))
        found.push_back(path);
    }
  }
  std::sort(found.begin(), found.end());
  return found;
}

DistributedBakeResult bake_distributed(const Character& c, const BakeSettings& settings,
                                       const DistributedBakeRun& run) {
  const auto t0 = Clock::now();
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  DistributedBakeResult result;

  // 1. The job, on every rank: exactly the single-process bake's frame list, baking none.
  Bake job;
  collective_step([&] {
    BakeRun plan;
    plan.frame_filter = [](std::size_t) { return false; };
    job = bake_visibility(c, settings, plan).bake;
  });
  const std::size_t nf = job.frame_count();
  const FrameRecord rec{job.vertex_count(), job.feature_spec.size()};
  result.frames = nf, result.vertices = rec.vertices, result.record_bytes = rec.bytes();

  // 2. What is done already (rank 0 reads every part file), told to every rank.
  std::vector<char> done(nf, 0);
  collective_step([&] {
    // Every rank must be able to write its part file beside the output (else fail here,
    // together, rather than abort the job once baking has started).
    check_output_file(run.output);  // zhskin/runtime/output_file.hpp: type, directory, a probe
    if (writes_through(run.output))
      fail(ErrorKind::bad_argument, run.output, "an MPI bake needs a file output (its part files go beside it)");
    if (rank != 0) return;
    const std::vector<std::string> parts = part_files(run.output);
    if (!run.resume) {
      for (const auto& p : parts)
        if (p != run.output + ".partial") std::filesystem::remove(p);
      return;
    }
    const std::uint64_t fingerprint = bake_fingerprint(job);
    std::vector<bool> have(nf, false);
    for (const auto& p : parts) {
      BakeCheckpoint part(p, fingerprint, nf, rec.vertices, rec.feature_width);
      part.resume(job, have);
    }
    for (std::size_t f = 0; f < nf; ++f) done[f] = have[f];
  });
  MPI_Bcast(done.data(), static_cast<int>(nf), MPI_CHAR, 0, MPI_COMM_WORLD);
  result.resumed_frames = static_cast<std::size_t>(std::count(done.begin(), done.end(), 1));

  // 3. The frames still missing, dealt round-robin: neighbouring frames cost about the same,
  //    so every rank gets a like share of cheap and dear poses (owner -1: done already).
  std::vector<int> owner(nf, -1);
  std::size_t dealt = 0;
  for (std::size_t f = 0; f < nf; ++f)
    if (!done[f]) owner[f] = static_cast<int>(dealt++ % std::size_t(size));

  // 4. Bake this rank's share, checkpointing each frame to its part file; workers send each
  //    frame as soon as it is checkpointed, rank 0 takes in what has arrived between frames.
  RankStats mine;
  Sender sender;
  std::unique_ptr<Gatherer> gatherer;
  if (rank == 0) gatherer = std::make_unique<Gatherer>(rec, owner, job);
  const auto tb = Clock::now();
  try {
    BakeRun br;
    br.checkpoint = part_file(run.output, rank);
    br.resume = run.resume;
    br.frame_filter = [&](std::size_t f) { return owner[f] == rank; };
    br.frame_baked = [&](const Bake& b, std::size_t f) {
      ++mine.frames;
      if (rank == 0) {
        rec.copy(b, job, f);
        gatherer->receive(false);
      } else {
        sender.send(rec.pack(b, f));
      }
    };
    (void)bake_visibility(c, settings, br);
  } catch (const std::exception& e) {
    abort_job(rank, e.what());
  }
  // Guards the contract with bake_visibility (frame_filter honoured, frame_baked called once
  // per baked frame): a rank that baked other than its share must not yield a file.
  const auto share = static_cast<std::uint64_t>(std::count(owner.begin(), owner.end(), rank));
  if (mine.frames != share)
    abort_job(rank, "internal error: baked " + std::to_string(mine.frames) + " frames, dealt " + std::to_string(share));
  mine.bake_seconds = seconds_since(tb);
  sender.finish();
  mine.bytes_sent = sender.bytes();

  // 5. Rank 0: the rest of the frames, then the bake file; the part files go.
  if (rank == 0) gatherer->receive(true);
  gentle_barrier();
  result.ranks.resize(std::size_t(size));
  MPI_Gather(&mine, sizeof(RankStats), MPI_BYTE, result.ranks.data(), sizeof(RankStats), MPI_BYTE, 0, MPI_COMM_WORLD);
  collective_step([&] {
    if (rank != 0) return;
    save_bake(run.output, job);
    for (const auto& p : part_files(run.output)) std::filesystem::remove(p);
  });
  if (rank == 0) result.bake = std::move(job);
  else result.ranks.clear();
  result.seconds = seconds_since(t0);
  return result;
}

}  // namespace zhskin::mpi
