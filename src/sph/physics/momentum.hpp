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
  // Returns Pi_ij and writes mu (for the time-step condition); inv_r2 = 1 / (r^2 + eta^2).
  double operator()(double vr, double inv_r2, double h, double cbar, double rhobar,
                    double& mu) const {
    if (vr >= 0.0) {
      mu = 0.0;
      return 0.0;
    }
    mu = h * vr * inv_r2;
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
    // The target's own values, read once per target rather than once per pair.
    Vec<D> v{};
    double rho = 0.0, inv_rho = 0.0, p_rho2 = 0.0, cs = 0.0, m = 0.0, nu = 0.0;
    double diffusion_coef = 0.0, hydro_coef = 0.0;  // 2 delta h c0; rho0 / c0^2 (its phase)
    std::int8_t phase = 0;
  };
  Acc begin(std::size_t i) const {
    Acc acc;
    acc.v = vel[i];
    acc.rho = ps.rho[i], acc.inv_rho = 1.0 / acc.rho, acc.cs = ps.cs[i], acc.m = ps.m[i];
    acc.p_rho2 = ps.p[i] * acc.inv_rho * acc.inv_rho;
    acc.phase = ps.phase[i];
    const bool multi = phases.size() > 1;
    acc.nu = multi ? phase_nu[acc.phase] : laminar.nu;
    if (diffusion.active()) {
      const double c0 = multi ? phases[acc.phase].c0 : diffusion.c0;
      const double rho0 = multi ? phases[acc.phase].rho0 : diffusion.rho0;
      acc.diffusion_coef = 2.0 * diffusion.delta * h * c0;
      acc.hydro_coef = rho0 / (c0 * c0);
    }
    return acc;
  }
  void pair(Acc& acc, std::size_t i, std::size_t j, const Vec<D>& dx, double r2) const {
    if (j == i) return;
    const double r = std::sqrt(r2);
    const Vec<D> gradW = dx * (kernel.derivative(r, h) / r);
    const Vec<D> vij = acc.v - vel[j];
    const bool wall = ps.kind[j] != static_cast<std::int8_t>(ParticleKind::fluid);
    if (!wall) acc.r2_min = std::min(acc.r2_min, r2);
    const bool multi = phases.size() > 1;
    const double rho_j = ps.rho[j], inv_rho_j = 1.0 / rho_j, m_j = ps.m[j], V_j = m_j * inv_rho_j;
    // 1 / (r^2 + eta^2), eta^2 = 0.01 h^2: shared by both viscosities and the diffusion.
    const double inv_r2 = 1.0 / (r2 + 0.01 * h * h);
    // Symmetric pressure term (Monaghan 1992, ARA&A 30, sec. 3; Mocz 2011, sec. 3); multiphase:
    // m_i a_i = -sum_j (p_i V_i^2 + p_j V_j^2) grad_i W_ij with V = m / rho, which keeps the
    // interface between fluids of different density sharp (Hu & Adams 2006, JCP 213, 844).
    double term = 0.0, pressure = 0.0;
    if (multi) {
      const double Vi = acc.m * acc.inv_rho;
      pressure = (ps.p[i] * Vi * Vi + ps.p[j] * V_j * V_j) / acc.m;
    } else {
      term = acc.p_rho2 + ps.p[j] * inv_rho_j * inv_rho_j;
    }
    if (viscosity.active() && (!wall || wall_friction)) {
      double mu = 0.0;
      term += viscosity(dot(vij, dx), inv_r2, h, 0.5 * (acc.cs + ps.cs[j]), 0.5 * (acc.rho + rho_j),
                        mu);
      acc.mu = std::max(acc.mu, std::abs(mu));
    }
    acc.a -= gradW * (multi ? pressure + m_j * term : m_j * term);
    const double xgrad = dot(dx, gradW);
    if ((laminar.active() || multi) && (!wall || wall_friction)) {
      // A wall's velocity here is the no-slip extrapolation of the wall pass (Adami 2012).
      // Multiphase: mu_i + mu_j with mu = rho nu of each particle's phase (Morris et al. 1997).
      const Vec<D> v_ij = wall ? acc.v - ps.v_wall[j] : vij;
      const double mu_sum = multi
                                ? acc.rho * acc.nu + rho_j * (wall ? acc.nu : phase_nu[ps.phase[j]])
                                : laminar.nu * (acc.rho + rho_j);
      acc.a += v_ij * (m_j * mu_sum * xgrad * acc.inv_rho * inv_rho_j * inv_r2);
    }
    // Continuity equation d rho_i/dt = sum_j m_j v_ij . grad_i W_ij (Monaghan 1992, ARA&A 30,
    // sec. 2); multiphase: rho_i sum_j V_j v_ij . grad_i W_ij, which does not mix the masses of
    // the two sides of an interface (Colagrossi & Landrini 2003, JCP 191, 448).
    acc.drho += (multi ? acc.rho * V_j : m_j) * dot(vij, gradW);
    // Multiphase: density diffusion between particles of one phase only, with its rho0 and c0.
    const bool diffuse = diffusion.active() && !wall && (!multi || acc.phase == ps.phase[j]);
    if (diffuse) {
      const double psi = (acc.rho - rho_j) - acc.hydro_coef * dot(gravity, dx);
      acc.drho += acc.diffusion_coef * V_j * psi * xgrad * inv_r2;
    }
    if (shifting.active()) {
      const double f = kernel.value(r, h) / shifting.w_dp, f2 = f * f;
      acc.grad_c += gradW * (V_j * (1.0 + 0.2 * f2 * f2));
      acc.div_r -= V_j * xgrad;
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
