// The import's isolation from hostile files (docs/robustness.md, findings 3-5): assimp and
// zhskin's conversion run in a forked child (a crash inside assimp becomes an Error, a
// CPU-time limit bounds a file that sends it looping), on a thread with a 1 GiB stack
// (assimp's parsers recurse once per node level). Private to src/offline.
#pragma once

#include <functional>
#include <string>

#include "zhskin/offline/import.hpp"

namespace zhskin::import_detail {

// assimp's messages can quote the rest of the file: one line, cut to 240 characters.
std::string short_message(std::string why);

// Runs f on a thread with a 1 GiB stack (on this one when no thread can be made); rethrows
// what it throws.
void run_with_large_stack(const std::function<void()>& f);

// Runs work in a forked child and returns its result; the child's Error comes back as the
// same Error, a child killed by a signal (a crash inside assimp) as "the importer
// crashed", one past cpu_seconds (0: no limit) as "ran past its CPU-time limit". Without
// a pipe or a fork, work runs here.
ImportedCharacter run_isolated(const std::string& path, int cpu_seconds, const std::function<ImportedCharacter()>& work);

}  // namespace zhskin::import_detail
