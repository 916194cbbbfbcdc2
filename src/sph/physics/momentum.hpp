#pragma once
// The pair forces of the SPH Euler equation and the continuity equation, in one pass over pairs.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>

#include "sph/core/particles.hpp"
#include "sph/eos/eos.hpp"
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

// Laminar viscosity of Morris, Fox & Zhu 1997 (JCP 136, 214, eq. 8), with mu = rho nu:
// a_i += sum_j m_j (mu_i + mu_j) (x_ij . grad_i W_ij) / (rho_i rho_j (r^2 + eta^2)) v_ij.
struct LaminarViscosity {
  double nu = 0.0;  // kinematic viscosity
  bool active() const { return nu > 0.0; }
};

// Density diffusion, the delta-SPH term of Fourtakas et al. 2019 (Comput. Fluids 190, 346,
// eq. 9) in the form of DualSPHysics: d rho_i/dt += 2 delta h c0 sum_j V_j psi_ij
// (x_ij . grad_i W_ij) / (r^2 + eta^2), psi_ij = (rho_i - rho_j) - rho^H_ij, where
// rho^H_ij = rho0 g (z_j - z_i) / c0^2 is the hydrostatic density difference (the Tait relation
// linearised: exact to O((rho0 g dz / B)^2), below 1e-6 for water). Fluid pairs only.
struct DensityDiffusion {
  double delta = 0.0;
  double c0 = 0.0;    // reference sound speed
  double rho0 = 1.0;  // rest density
  bool active() const { return delta > 0.0; }
};

// Particle shifting (Lind et al. 2012, JCP 231, 1499, eq. 17, with the velocity-scaled
// diffusion coefficient of Skillen et al. 2013, CMAME 265, 163): particles move down the gradient
// of their concentration C_i = sum_j V_j W_ij, which keeps the distribution regular where the flow
// stretches it (the tensile instability, the voids and clumps of Taylor-Green and of negative
// pressure). The pass gathers grad C_i = sum_j V_j (1 + R (W_ij / W(dp))^n) grad_i W_ij, whose
// extra factor is Lind's anti-clumping term (R = 0.2, n = 4, after Monaghan 2000), and the
// divergence of position div r_i = -sum_j V_j x_ij . grad_i W_ij, which is about D inside the
// fluid and drops at a free surface (where the shift is switched off: DualSPHysics'
// free-surface threshold, Crespo et al. 2015).
struct Shifting {
  double coefficient = 0.0;  // A in delta r = -A h U dt grad C; 0: off
  double speed = 0.0;        // U: the flow's speed scale; 0: each particle's own |v|
  double w_dp = 1.0;         // W(dp) of the kernel
  double threshold = 0.0;    // div r below this: free surface, no shift
  bool active() const { return coefficient > 0.0; }
};

// Everything that acts between particle pairs in one pass: the pressure gradient, artificial and
// laminar viscosity (Euler / Navier-Stokes equations), and the continuity equation with density
// diffusion. Only fluid particles are targets; walls (kind 1) act on them as neighbours with the
// pressure and density the wall pass gave them.
template <int D, SmoothingKernel K>
struct MomentumAndContinuity {
  ParticleSet<D>& ps;
  std::span<const Vec<D>> vel;  // velocities used in the viscosity and continuity terms
  std::span<double> mu_max;     // out: max |mu_ij| per particle (viscous time-step condition)
  K kernel;
  double h;
  ArtificialViscosity viscosity;
  LaminarViscosity laminar{};
  DensityDiffusion diffusion{};
  Vec<D> gravity{};           // for the hydrostatic part of density diffusion
  bool wall_friction = true;  // no-slip walls: viscous terms with wall neighbours
  Shifting shifting{};
  std::span<Vec<D>> grad_c{};   // out, with shifting: grad C_i
  std::span<double> div_r{};    // out, with shifting: div r_i
  std::span<double> nearest{};  // out: squared distance to the nearest fluid neighbour
  // Multiphase (more than one entry): each phase's equation of state and kinematic viscosity.
  std::span<const Tait> phases{};
  std::span<const double> phase_nu{};

  struct Acc {
    Vec<D> a{};
    double drho = 0.0;
    double mu = 0.0;
    std::int32_t count = 0;
    Vec<D> grad_c{};
    double div_r = 0.0;
    double r2_min = std::numeric_limits<double>::infinity();
  };
  Acc begin(std::size_t) const { return {}; }
  void pair(Acc& acc, std::size_t i, std::size_t j, const Vec<D>& dx, double r2) const {
    if (j == i) return;
    const double r = std::sqrt(r2);
    const Vec<D> gradW = dx * (kernel.derivative(r, h) / r);
    const Vec<D> vij = vel[i] - vel[j];
    const bool wall = ps.kind[j] != static_cast<std::int8_t>(ParticleKind::fluid);
    if (!wall) acc.r2_min = std::min(acc.r2_min, r2);
    const bool multi = phases.size() > 1;
    // Symmetric pressure term (Monaghan 1992, ARA&A 30, sec. 3; Mocz 2011, sec. 3); multiphase:
    // m_i a_i = -sum_j (p_i V_i^2 + p_j V_j^2) grad_i W_ij with V = m / rho, which keeps the
    // interface between fluids of different density sharp (Hu & Adams 2006, JCP 213, 844).
    double term = 0.0, pressure = 0.0;
    if (multi) {
      const double Vi = ps.m[i] / ps.rho[i], Vj = ps.m[j] / ps.rho[j];
      pressure = (ps.p[i] * Vi * Vi + ps.p[j] * Vj * Vj) / ps.m[i];
    } else {
      term = ps.p[i] / (ps.rho[i] * ps.rho[i]) + ps.p[j] / (ps.rho[j] * ps.rho[j]);
    }
    if (viscosity.active() && (!wall || wall_friction)) {
      double mu = 0.0;
      term += viscosity(dot(vij, dx), r2, h, 0.5 * (ps.cs[i] + ps.cs[j]),
                        0.5 * (ps.rho[i] + ps.rho[j]), mu);
      acc.mu = std::max(acc.mu, std::abs(mu));
    }
    acc.a -= gradW * (multi ? pressure + ps.m[j] * term : ps.m[j] * term);
    const double xgrad = dot(dx, gradW);
    const double eta2 = 0.01 * h * h;
    if ((laminar.active() || multi) && (!wall || wall_friction)) {
      // A wall's velocity here is the no-slip extrapolation of the wall pass (Adami 2012).
      // Multiphase: mu_i + mu_j with mu = rho nu of each particle's phase (Morris et al. 1997).
      const Vec<D> v_ij = wall ? vel[i] - ps.v_wall[j] : vij;
      const double nu_i = multi ? phase_nu[ps.phase[i]] : laminar.nu;
      const double mu_sum =
          multi ? ps.rho[i] * nu_i + ps.rho[j] * (wall ? nu_i : phase_nu[ps.phase[j]])
                : laminar.nu * (ps.rho[i] + ps.rho[j]);
      const double coef = ps.m[j] * mu_sum * xgrad / (ps.rho[i] * ps.rho[j] * (r2 + eta2));
      acc.a += v_ij * coef;
    }
    // Continuity equation d rho_i/dt = sum_j m_j v_ij . grad_i W_ij (Monaghan 1992, ARA&A 30,
    // sec. 2); multiphase: rho_i sum_j V_j v_ij . grad_i W_ij, which does not mix the masses of
    // the two sides of an interface (Colagrossi & Landrini 2003, JCP 191, 448).
    acc.drho += (multi ? ps.rho[i] * ps.m[j] / ps.rho[j] : ps.m[j]) * dot(vij, gradW);
    // Multiphase: density diffusion between particles of one phase only, with its rho0 and c0.
    const bool diffuse = diffusion.active() && !wall && (!multi || ps.phase[i] == ps.phase[j]);
    if (diffuse) {
      const double c0 = multi ? phases[ps.phase[i]].c0 : diffusion.c0;
      const double rho0 = multi ? phases[ps.phase[i]].rho0 : diffusion.rho0;
      const double hydro = rho0 * dot(gravity, dx) / (c0 * c0);
      const double psi = (ps.rho[i] - ps.rho[j]) - hydro;
      acc.drho +=
          2.0 * diffusion.delta * h * c0 * (ps.m[j] / ps.rho[j]) * psi * xgrad / (r2 + eta2);
    }
    if (shifting.active()) {
      const double V = ps.m[j] / ps.rho[j];
      const double f = kernel.value(r, h) / shifting.w_dp, f2 = f * f;
      acc.grad_c += gradW * (V * (1.0 + 0.2 * f2 * f2));
      acc.div_r -= V * xgrad;
    }
    ++acc.count;
  }
  void finish(std::size_t i, const Acc& acc) const {
    if (shifting.active()) grad_c[i] = acc.grad_c, div_r[i] = acc.div_r;
    nearest[i] = acc.r2_min;
    ps.a[i] = acc.a;
    ps.drho[i] = acc.drho;
    ps.neighbours[i] = acc.count;
    mu_max[i] = acc.mu;
  }
};

}  // namespace sph
