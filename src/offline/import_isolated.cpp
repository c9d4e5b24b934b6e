// The import's isolation (import_isolated.hpp): a forked child with a CPU-time limit, a
// thread with a large stack, and the trip of the result back through a pipe.
#include "import_isolated.hpp"

#include <pthread.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <exception>
#include <fcntl.h>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/character_file.hpp"

namespace zhskin::import_detail {

namespace {

constexpr std::size_t kImportStackBytes = std::size_t(1) << 30;  // reserved lazily

// The import's result as bytes, for the trip from the isolated child to the caller.
void put_import(BinaryWriter& w, const ImportedCharacter& r) {
  write_character(w, r.character);
  const ImportReport& p = r.report;
  for (std::size_t v : {p.meshes, p.raw_vertices, p.welded_vertices, p.raw_triangles, p.triangles, p.skin_bones,
                        p.bone_joints})
    w.put<std::uint64_t>(v);
  w.put_vector(p.split_to_welded);
  w.put<std::uint64_t>(p.warnings.size());
  for (const auto& s : p.warnings) w.put_string(s);
}

ImportedCharacter get_import(BinaryReader& r) {
  ImportedCharacter out;
  out.character = read_character(r);
  ImportReport& p = out.report;
  for (std::size_t* v : {&p.meshes, &p.raw_vertices, &p.welded_vertices, &p.raw_triangles, &p.triangles,
                         &p.skin_bones, &p.bone_joints})
    *v = r.get<std::uint64_t>();
  p.split_to_welded = r.get_vector<std::uint32_t>();
  const auto n = r.get<std::uint64_t>();
  if (n > r.remaining() / 8) r.truncated();
  for (std::uint64_t i = 0; i < n; ++i) p.warnings.push_back(r.get_string());
  return out;
}

}  // namespace

std::string short_message(std::string why) {
  std::replace(why.begin(), why.end(), '\n', ' ');
  std::replace(why.begin(), why.end(), '\r', ' ');
  if (why.size() > 240) why = why.substr(0, 240) + "...";
  return why;
}

void run_with_large_stack(const std::function<void()>& f) {
  struct Job {
    const std::function<void()>* f;
    std::exception_ptr error;
  } job{&f, nullptr};
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr, kImportStackBytes);
  pthread_t thread;
  auto body = [](void* p) -> void* {
    auto* j = static_cast<Job*>(p);
    try {
      (*j->f)();
    } catch (...) {
      j->error = std::current_exception();
    }
    return nullptr;
  };
  const int rc = pthread_create(&thread, &attr, body, &job);
  pthread_attr_destroy(&attr);
  if (rc != 0) {
    f();  // no thread (resource limits): import on this one
    return;
  }
  pthread_join(thread, nullptr);
  if (job.error) std::rethrow_exception(job.error);
}

ImportedCharacter run_isolated(const std::string& path, int cpu_seconds, const std::function<ImportedCharacter()>& work) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return work();
  std::fflush(stdout);
  std::fflush(stderr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return work();
  }
  if (pid == 0) {
    ::close(fds[0]);
    if (cpu_seconds > 0) {
      const rlimit cpu{rlim_t(cpu_seconds), rlim_t(cpu_seconds) + 5};
      (void)::setrlimit(RLIMIT_CPU, &cpu);
    }
    BinaryWriter w;
    try {
      const ImportedCharacter r = work();
      w.put<std::uint8_t>(1);
      put_import(w, r);
    } catch (const Error& e) {
      w.put<std::uint8_t>(0);
      w.put_string(e.what());
    } catch (const std::exception& e) {
      w.put<std::uint8_t>(0);
      w.put_string(path + ": cannot import: " + short_message(e.what()));
    }
    const std::uint8_t* p = w.bytes().data();
    std::size_t left = w.bytes().size();
    while (left > 0) {
      const ssize_t k = ::write(fds[1], p, left);
      if (k < 0 && errno == EINTR) continue;
      if (k <= 0) ::_exit(3);
      p += k;
      left -= static_cast<std::size_t>(k);
    }
    ::_exit(0);  // no atexit handlers or static destructors of the parent's state
  }
  ::close(fds[1]);
  std::vector<std::uint8_t> bytes;
  std::uint8_t buf[65536];
  for (;;) {
    const ssize_t k = ::read(fds[0], buf, sizeof buf);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) break;
    bytes.insert(bytes.end(), buf, buf + k);
  }
  ::close(fds[0]);
  int st = 0;
  while (::waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  if (WIFSIGNALED(st) && (WTERMSIG(st) == SIGXCPU || WTERMSIG(st) == SIGKILL))
    fail(path, "cannot import: the importer (assimp) ran past its CPU-time limit (" + std::to_string(cpu_seconds) +
                   " s) on this file (try another format: export it as glTF 2 (.glb) or FBX)");
  if (WIFSIGNALED(st))
    fail(path, std::string("cannot import: the importer (assimp) crashed on this file (") + ::strsignal(WTERMSIG(st)) +
                   "; try another format: export it as glTF 2 (.glb) or FBX)");
  if (!WIFEXITED(st) || WEXITSTATUS(st) != 0 || bytes.empty())
    fail(path, "cannot import: the importer (assimp) failed on this file (exit status " +
                   std::to_string(WIFEXITED(st) ? WEXITSTATUS(st) : -1) + ")");
  BinaryReader r(bytes, path);
  if (r.get<std::uint8_t>() == 0) throw Error(r.get_string());
  return get_import(r);
}


}  // namespace zhskin::import_detail
