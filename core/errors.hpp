#pragma once
// The error kinds a run can end with; each maps to one exit status of the CLI.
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

}  // namespace granpack
