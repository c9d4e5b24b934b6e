#include "bake_checkpoint.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {
namespace {

constexpr char kCheckpointMagic[9] = "ZHSKPART";
// Version 2: a synthetic pose's record holds no cosine-weighted block (version 1 padded it
// with zeros, which made the checkpoint twice the bake file).
constexpr std::uint32_t kCheckpointVersion = 2;
constexpr std::size_t kHeaderBytes = 8 + 4 + 8 * 4;

void write_all(int fd, const std::uint8_t* p, std::size_t n, const std::string& path) {
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      fail(ErrorKind::io, path, std::string("cannot write checkpoint: ") + std::strerror(errno));
    }
    p += w;
    n -= static_cast<std::size_t>(w);
  }
}

}  // namespace

std::uint64_t bake_fingerprint(const Bake& bake) {
  BinaryWriter w;
  write_bake_settings(w, bake.settings);
  w.put(kBakeKernelVersion);
  for (const auto& f : bake.frames) {
    w.put(f.animation);
    w.put(f.index);
    w.put(f.time);
  }
  for (int j : bake.feature_spec.joints) w.put<std::int32_t>(j);
  write_character(w, bake.character);
  return fnv1a64(w.bytes().data(), w.bytes().size());
}

BakeCheckpoint::BakeCheckpoint(std::string path, std::uint64_t fingerprint, std::size_t frames, std::size_t vertices,
                               std::size_t feature_width)
    : path_(std::move(path)), fingerprint_(fingerprint), frames_(frames), vertices_(vertices),
      feature_width_(feature_width) {}

BakeCheckpoint::~BakeCheckpoint() {
  if (fd_ >= 0) ::close(fd_);
}

std::size_t BakeCheckpoint::record_bytes(bool with_cos) const {
  return 4 + feature_width_ * 8 + vertices_ * kShCoeffs * 4 * (with_cos ? 2 : 1) + 8;
}

void BakeCheckpoint::start() {
  BinaryWriter w;
  w.put_header(kCheckpointMagic, kCheckpointVersion);
  w.put(fingerprint_);
  w.put<std::uint64_t>(frames_);
  w.put<std::uint64_t>(vertices_);
  w.put<std::uint64_t>(feature_width_);
  // Appended to for the whole bake and read back by --resume: a regular file, never written
  // through to a device or a FIFO.
  const OutputTarget out = resolve_output_file(path_);
  if (out.kind != OutputTarget::Kind::replace)
    fail(ErrorKind::io, path_, "not a regular file: a bake's checkpoint must be one (remove it)");
  write_file_atomic(path_, w.bytes());
  if (fd_ >= 0) ::close(fd_);
  fd_ = ::open(out.target.c_str(), O_WRONLY | O_APPEND | O_NOFOLLOW | O_CLOEXEC);
  if (fd_ < 0) fail(ErrorKind::io, path_, std::string("cannot open checkpoint: ") + std::strerror(errno));
}

std::size_t BakeCheckpoint::resume(Bake& bake, std::vector<bool>& done) {
  struct stat ls;
  if (::lstat(path_.c_str(), &ls) != 0 && errno == ENOENT) {  // nothing there (a dangling link is something)
    start();
    return 0;
  }
  const std::vector<std::uint8_t> bytes = read_file(path_);  // refuses what is not a regular file
  BinaryReader r(bytes, path_);
  const std::uint32_t version = r.expect_header(kCheckpointMagic, "zhskin bake checkpoint");
  if (version < kCheckpointVersion)
    fail(path_, "checkpoint version " + std::to_string(version) + " was made by an older zhskin; run without --resume "
                "to start over");
  r.expect_version(version, kCheckpointVersion, kCheckpointVersion, "checkpoint");
  const auto fp = r.get<std::uint64_t>();
  const auto nf = r.get<std::uint64_t>(), nv = r.get<std::uint64_t>(), fw = r.get<std::uint64_t>();
  if (fp != fingerprint_ || nf != frames_ || nv != vertices_ || fw != feature_width_)
    fail(path_, "checkpoint was made with other settings or another character; refusing to resume "
                "(run without --resume to start over)");
  std::size_t good = kHeaderBytes, count = 0;
  while (r.remaining() >= 4) {
    const std::uint8_t* rec = bytes.data() + r.position();
    std::uint32_t frame;
    std::memcpy(&frame, rec, 4);
    if (frame >= frames_) break;  // a damaged record: stop here
    const bool with_cos = frame < bake.cos_frame_count();  // a synthetic pose has no cosine-weighted block
    const std::size_t rb = record_bytes(with_cos);
    if (r.remaining() < rb) break;  // torn
    std::uint64_t stored;
    std::memcpy(&stored, rec + rb - 8, 8);
    if (stored != fnv1a64(rec, rb - 8)) break;  // torn or damaged
    (void)r.get<std::uint32_t>();
    r.get_array(&bake.features[frame * fw], fw);
    r.get_array(&bake.visibility[frame * nv * kShCoeffs], nv * kShCoeffs);
    if (with_cos) r.get_array(&bake.visibility_cos[frame * nv * kShCoeffs], nv * kShCoeffs);
    (void)r.get<std::uint64_t>();
    if (!done[frame]) ++count;
    done[frame] = true;
    good = r.position();
  }
  if (::truncate(path_.c_str(), static_cast<off_t>(good)) != 0)
    fail(path_, std::string("cannot truncate checkpoint: ") + std::strerror(errno));
  fd_ = ::open(path_.c_str(), O_WRONLY | O_APPEND | O_CLOEXEC);
  if (fd_ < 0) fail(ErrorKind::io, path_, std::string("cannot open checkpoint: ") + std::strerror(errno));
  return count;
}

void BakeCheckpoint::append(const Bake& bake, std::size_t frame) {
  BinaryWriter w;
  const std::size_t nv = vertices_, fw = feature_width_;
  w.put<std::uint32_t>(static_cast<std::uint32_t>(frame));
  w.put_array(&bake.features[frame * fw], fw);
  w.put_array(&bake.visibility[frame * nv * kShCoeffs], nv * kShCoeffs);
  if (frame < bake.cos_frame_count()) w.put_array(&bake.visibility_cos[frame * nv * kShCoeffs], nv * kShCoeffs);
  w.put(fnv1a64(w.bytes().data(), w.bytes().size()));
  write_all(fd_, w.bytes().data(), w.bytes().size(), path_);
  if (::fsync(fd_) != 0) fail(path_, std::string("cannot sync checkpoint: ") + std::strerror(errno));
}

void BakeCheckpoint::remove() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  std::error_code ec;
  std::filesystem::remove(path_, ec);
}

}  // namespace zhskin
