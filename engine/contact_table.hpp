#pragma once
// Per material pair contact parameters, symmetric. Set from physical quantities:
// the deformability rule (E*, kappa) or stiffnesses given directly (kn, ks).
#include <cstdint>
#include <string>
#include <vector>

#include "errors.hpp"
#include "kernels/contact_params.hpp"

namespace dem {

class ContactTable {
 public:
  explicit ContactTable(int materials = 1)
      : n_(materials), table_(std::size_t(materials) * std::size_t(materials)) {}

  int materials() const { return n_; }
  void resize(int materials);
  void set(int a, int b, const PairParams& p);
  const PairParams& operator()(int a, int b) const {
    return table_[std::size_t(a) * std::size_t(n_) + std::size_t(b)];
  }
  const PairParams* data() const { return table_.data(); }
  bool uniform() const;  // every pair has the same parameters: kernels may broadcast

 private:
  int n_;
  std::vector<PairParams> table_;
};

}  // namespace dem
