// MPI start-up and the collective error handling of distributed bakes (zhskin/mpi/bake_mpi.hpp).
#include <mpi.h>

#include <algorithm>
#include <string>

#include "zhskin/mpi/bake_mpi.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin::mpi {

Session::Session(int* argc, char*** argv) {
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (initialized) throw Error("mpi: MPI is already initialised in this process");
  if (MPI_Init(argc, argv) != MPI_SUCCESS) throw Error("mpi: MPI_Init failed");
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
  MPI_Comm local;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &local);
  MPI_Comm_size(local, &local_size_);
  MPI_Comm_free(&local);
}

Session::~Session() { MPI_Finalize(); }

void collective_step(const std::function<void()>& step) {
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  std::string message;
  bool failed = false;
  try {
    step();
  } catch (const Error& e) {
    failed = true, message = e.what();
  } catch (const std::bad_alloc&) {
    failed = true, message = "out of memory";
  } catch (const std::exception& e) {
    failed = true, message = e.what();
  }
  // The lowest failing rank (size: none) tells every rank its message.
  int mine = failed ? rank : size, first = size;
  MPI_Allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  if (first == size) return;
  unsigned long long length = message.size();
  MPI_Bcast(&length, 1, MPI_UNSIGNED_LONG_LONG, first, MPI_COMM_WORLD);
  message.resize(length);
  MPI_Bcast(message.data(), static_cast<int>(length), MPI_CHAR, first, MPI_COMM_WORLD);
  throw Error(message);
}

bool broadcast_flag(bool value) {
  int v = value ? 1 : 0;
  MPI_Bcast(&v, 1, MPI_INT, 0, MPI_COMM_WORLD);
  return v != 0;
}

void sum_over_ranks(std::vector<std::uint64_t>& values) {
  std::vector<unsigned long long> in(values.begin(), values.end()), out(values.size());
  MPI_Allreduce(in.data(), out.data(), static_cast<int>(in.size()), MPI_UNSIGNED_LONG_LONG, MPI_SUM, MPI_COMM_WORLD);
  std::copy(out.begin(), out.end(), values.begin());
}

}  // namespace zhskin::mpi
