#pragma once
// `mpirun -np N dem run|study|calibrate ...`: rank 0 runs the command as one process would; the
// series it has to run (and the beds, and a calibration's batches of points) are handed out one
// at a time to whichever rank asks next, rank 0 included (dynamic assignment: series differ in
// length by 2-5x). Every rank stores the impacts it runs under their keys, in the same
// directories, so the ranks must share a file system (checked: a rank that does not see rank 0's
// files fails its units with a message); rank 0 then assembles the results from the store, as a
// resumed run does, and writes every output. Results are the same as one process's: a series is
// deterministic and depends only on its key; wall-clock fields alone differ.
// Without MPI at build time, or run without a launcher, dem is one process as before.
#include <memory>

#include "cases/lib/work_units.hpp"

namespace dem::app {

class MpiRuntime {
 public:
  // Starts MPI when this process was launched by mpirun or srun; else does nothing.
  MpiRuntime(int& argc, char**& argv);
  ~MpiRuntime();  // rank 0: releases the other ranks; every rank: MPI_Finalize
  MpiRuntime(const MpiRuntime&) = delete;
  MpiRuntime& operator=(const MpiRuntime&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  // Ranks > 0: runs the units rank 0 hands out until it says stop; the process's exit code.
  int serve();
  // Rank 0 of several: the pool that spreads the work; otherwise nullptr (all in this process).
  cases::WorkPool* pool() { return pool_.get(); }

 private:
  bool started_ = false;
  int rank_ = 0, size_ = 1;
  std::unique_ptr<cases::WorkPool> pool_;
};

}  // namespace dem::app
