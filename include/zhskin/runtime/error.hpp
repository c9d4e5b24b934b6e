// zhskin's one error type: every failure the user can cause (a bad file, a bad
// option, bad numbers) is thrown as zhskin::Error with a one-line message that
// names the file (when there is one) and the problem, and a kind that callers and
// tests can branch on without reading the message. The CLI prints it and exits 1.
#pragma once

#include <stdexcept>
#include <string>

namespace zhskin {

enum class ErrorKind {
  bad_input,     // a file's contents: wrong magic or version, truncated, inconsistent, NaN
  bad_argument,  // a value given by the caller: an option, a spec string, sizes that disagree
  io,            // the file system: missing, unreadable, not a regular file, write or rename failed
  internal,      // a broken invariant of zhskin itself (a bug)
};
const char* error_kind_name(ErrorKind k);  // "bad input", "bad argument", "I/O", "internal"

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message, ErrorKind kind = ErrorKind::bad_argument)
      : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const { return kind_; }

 private:
  ErrorKind kind_;
};

// "path: problem" when path is non-empty, else "problem". With a path the kind is bad_input
// (what a file holds); without, bad_argument.
[[noreturn]] void fail(const std::string& path, const std::string& problem);
// A problem that belongs to no file (a bad argument, an inconsistent call): Error(problem).
[[noreturn]] void fail(const std::string& problem);
// Any kind, e.g. fail(ErrorKind::io, path, "cannot open: ...") ("path: problem", or problem
// alone for an empty path).
[[noreturn]] void fail(ErrorKind kind, const std::string& path, const std::string& problem);

}  // namespace zhskin
