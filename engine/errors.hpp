#pragma once
#include <stdexcept>
#include <string>

namespace dem {

// Every refusal of bad input or an impossible state throws this, with a message that names
// the problem and where it is.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace dem
