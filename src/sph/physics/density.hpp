#pragma once
// Density by kernel summation: rho_i = sum_j m_j W(x_i - x_j, h) (Monaghan 1992, ARA&A 30, sec. 2;
// Mocz 2011, sec. 3), the self term included. Also counts neighbours (j != i inside the support).
#include <cmath>
#include <cstdint>

#include "sph/core/particles.hpp"
#include "sph/kernels/kernels.hpp"

namespace sph {

template <int D, SmoothingKernel K>
struct DensitySummation {
  ParticleSet<D>& ps;
  K kernel;
  double h;

  struct Acc {
    double rho = 0.0;
    std::int32_t count = 0;
  };
  Acc begin(std::size_t) const { return {}; }
  void pair(Acc& acc, std::size_t i, std::size_t j, const Vec<D>&, double r2) const {
    acc.rho += ps.m[j] * kernel.value(std::sqrt(r2), h);
    acc.count += (j != i);
  }
  void finish(std::size_t i, const Acc& acc) const {
    ps.rho[i] = acc.rho;
    ps.neighbours[i] = acc.count;
  }
};

}  // namespace sph
