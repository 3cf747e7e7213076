#pragma once
// The error kinds a run can end with; each maps to one exit status of the CLI.
// Each is raised on every rank of a run at once, never on one rank alone.
#include <stdexcept>
#include <string>

namespace granpack {

// Bad input: campaign, data file, arguments. Exit status 2.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The run became numerically unstable. Exit status 3.
class InstabilityError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// An operation failed (a file could not be written, say). Exit status 1. Like the kinds
// above it is raised on every rank of a run together (Domain::on_root); any other
// exception on a run of several ranks ends the whole job at once (MPI_Abort), since the
// other ranks would wait for the one that stopped.
class RunError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace granpack
