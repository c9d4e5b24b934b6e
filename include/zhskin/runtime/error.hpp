// zhskin's one error type: every failure the user can cause (a bad file, a bad
// option, bad numbers) is thrown as zhskin::Error with a one-line message that
// names the file (when there is one) and the problem. The CLI prints it and exits 1.
#pragma once

#include <stdexcept>
#include <string>

namespace zhskin {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "path: problem" when path is non-empty, else "problem".
[[noreturn]] void fail(const std::string& path, const std::string& problem);
// A problem that belongs to no file (a bad argument, an inconsistent call): throws Error(problem).
[[noreturn]] void fail(const std::string& problem);

}  // namespace zhskin
