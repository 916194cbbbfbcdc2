#pragma once
// The pair forces of the SPH Euler equation and the continuity equation, in one pass over pairs.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>

#include "sph/core/particles.hpp"
#include "sph/kernels/kernels.hpp"

namespace sph {

// Monaghan's artificial viscosity (Monaghan 1992, ARA&A 30, sec. 4):
// Pi_ij = (-alpha cbar mu + beta mu^2) / rhobar for v_ij . x_ij < 0, else 0, with
// mu = h v_ij . x_ij / (r^2 + eta^2), eta^2 = 0.01 h^2.
struct ArtificialViscosity {
  double alpha = 0.0, beta = 0.0;
  bool active() const { return alpha != 0.0 || beta != 0.0; }
  // Returns Pi_ij and writes mu (for the time-step condition).
  double operator()(double vr, double r2, double h, double cbar, double rhobar, double& mu) const {
    if (vr >= 0.0) {
      mu = 0.0;
      return 0.0;
    }
    mu = h * vr / (r2 + 0.01 * h * h);
    return (-alpha * cbar * mu + beta * mu * mu) / rhobar;
  }
};

template <int D, SmoothingKernel K>
struct MomentumAndContinuity {
  ParticleSet<D>& ps;
  std::span<const Vec<D>> vel;  // velocities used in the viscosity and continuity terms
  std::span<double> mu_max;     // out: max |mu_ij| per particle (viscous time-step condition)
  K kernel;
  double h;
  ArtificialViscosity viscosity;

  struct Acc {
    Vec<D> a{};
    double drho = 0.0;
    double mu = 0.0;
    std::int32_t count = 0;
  };
  Acc begin(std::size_t) const { return {}; }
  void pair(Acc& acc, std::size_t i, std::size_t j, const Vec<D>& dx, double r2) const {
    if (j == i) return;
    const double r = std::sqrt(r2);
    const Vec<D> gradW = dx * (kernel.derivative(r, h) / r);
    const Vec<D> vij = vel[i] - vel[j];
    // Symmetric pressure term (Monaghan 1992, ARA&A 30, sec. 3; Mocz 2011, sec. 3).
    double term = ps.p[i] / (ps.rho[i] * ps.rho[i]) + ps.p[j] / (ps.rho[j] * ps.rho[j]);
    if (viscosity.active()) {
      double mu = 0.0;
      term += viscosity(dot(vij, dx), r2, h, 0.5 * (ps.cs[i] + ps.cs[j]),
                        0.5 * (ps.rho[i] + ps.rho[j]), mu);
      acc.mu = std::max(acc.mu, std::abs(mu));
    }
    acc.a -= gradW * (ps.m[j] * term);
    // Continuity equation d rho_i/dt = sum_j m_j v_ij . grad_i W_ij (Monaghan 1992, ARA&A 30, sec.
    // 2).
    acc.drho += ps.m[j] * dot(vij, gradW);
    ++acc.count;
  }
  void finish(std::size_t i, const Acc& acc) const {
    ps.a[i] = acc.a;
    ps.drho[i] = acc.drho;
    ps.neighbours[i] = acc.count;
    mu_max[i] = acc.mu;
  }
};

}  // namespace sph
