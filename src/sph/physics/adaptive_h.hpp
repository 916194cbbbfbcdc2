#pragma once
// An adaptive smoothing length: each particle its own h_i, tied to its density by
// h_i = eta (m_i / rho_i)^(1/D) (Price 2012, JCP 231, 759, eq. 10; Springel & Hernquist 2002,
// MNRAS 333, 649, eq. 6), so that every particle keeps about the same number of neighbours
// where the fluid thins out (a star's outer shell) or is compressed. The equations of motion
// carry the "grad-h" terms Omega that follow from h depending on rho, which keeps momentum and
// energy conserved (Price 2012, sec. 2.4).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>

#include "sph/core/particles.hpp"
#include "sph/kernels/kernels.hpp"
#include "sph/neighbours/batch.hpp"
#include "sph/physics/momentum.hpp"

namespace sph {

// dW/dh for W = sigma h^-D f(r/h): -(D W + r dW/dr) / h (Price 2012, eq. 29), from W and dW/dr
// at r (the pass has them).
template <int D>
double kernel_dh(double w, double r, double dw_dr, double inv_h) {
  return -(D * w + r * dw_dr) * inv_h;
}

// One Newton-Raphson iteration of rho_i and h_i (Price 2012, eqs. 19-23): the summed density
// rho_i = sum_j m_j W(r_ij, h_i) (self term included) and its derivative by h_i at the current
// h_i, then h_i moved toward the root of f(h) = rho_sum(h) - m_i (eta / h)^D, where
// f'(h) = d rho_sum / dh + D m_i (eta / h)^D / h. A particle whose h moved by less than
// `tolerance` (relative) keeps it: its rho, Omega and neighbour count are those of its h. The
// caller repeats the pass until no particle moves (Reduction::moved == 0). h stays within
// [h / 2, 2 h] in one iteration; one without a neighbour in its support doubles (a lone
// particle's root is at infinity: it never converges). Where `below` and `above` are given (per
// particle, 0 at the solve's start), each pass keeps the last h at which f < 0 and the last at
// which f > 0; once both are known the root lies between them (f is continuous in h), and a
// Newton step that leaves them is replaced by bisection (Press et al. 2007, Numerical Recipes,
// sec. 9.4, rtsafe), as Phantom does (Price et al. 2018, PASA 35, e031, sec. 2.1.4): Newton
// alone could cycle where neighbours enter and leave the support (a close pair in 1D).
// Each target searches only its own support (a gather with h_i), and marks in `moved` whether
// its h moved (the next pass takes only those).
template <int D, SmoothingKernel K>
struct AdaptiveDensity {
  ParticleSet<D>& ps;
  K kernel;
  double eta = 1.2;
  double tolerance = 1e-4;
  std::span<std::uint8_t> moved{};     // per particle, if given: 1 where this pass moved h
  std::span<double> below{}, above{};  // per particle, if given: an h with f < 0, one with f > 0

  double search_radius(std::size_t i) const { return K::support * ps.h[i]; }

  struct Acc {
    double rho = 0.0, drho_dh = 0.0, h = 0.0;
    std::int32_t count = 0;
  };
  Acc begin(std::size_t i) const {
    const double h = ps.h[i], w0 = kernel.value(0.0, h);
    return {ps.m[i] * w0, ps.m[i] * kernel_dh<D>(w0, 0.0, 0.0, 1.0 / h), h, 0};
  }
  void pairs(Acc& acc, std::size_t, const NeighbourBatch<D>& b) const {
    const double* __restrict m = ps.m.data();
    const std::uint32_t* __restrict bj = b.j.data();
    const double* __restrict br2 = b.r2.data();
    const double h = acc.h, inv_h = 1.0 / h, reach2 = K::support * K::support * h * h;
    // A plain loop: under `#pragma omp simd` (GCC 12, -O3 -march=native) this loop's summed
    // density came out wrong in the engine (0.441 against 0.328 summed pair by pair, for one batch
    // of 18), though the same loop alone vectorised right; built with clang 14 the same loop
    // under the pragma passes AdaptiveH's tests, so likely a GCC bug: each of the two sums alone
    // under the pragma passes (rho from the kernel's branching value, d rho / dh from its
    // branch-free derivative), both in one loop fail; as two vectorised loops they passed but
    // measured no faster on the 3D star (the pass is bound by its search). Those tests hold the
    // result to brute force.
    double rho = 0.0, drho_dh = 0.0;
    std::int32_t count = 0;
    for (std::size_t k = 0; k < b.n; ++k) {
      const double r = std::sqrt(br2[k]), m_j = m[bj[k]], w = kernel.value(r, h);
      rho += m_j * w;
      drho_dh += m_j * kernel_dh<D>(w, r, kernel.derivative(r, h), inv_h);
      count += br2[k] < reach2 ? 1 : 0;
    }
    acc.rho += rho, acc.drho_dh += drho_dh, acc.count += count;
  }
  struct Reduction {
    std::int64_t moved = 0;  // particles whose h this iteration changed
    double h_max = 0.0;      // the largest h after it
    void merge(const Reduction& o) { moved += o.moved, h_max = std::max(h_max, o.h_max); }
  };
  Reduction total{};
  void finish(std::size_t i, const Acc& acc, Reduction& red) const {
    const double h = acc.h, m = ps.m[i];
    const double rho_h = m * std::pow(eta / h, D);  // the density h stands for
    ps.rho[i] = acc.rho;
    // Omega_i = 1 - (dh/drho) sum_j m_j dW_ij(h_i)/dh, dh/drho = -h / (D rho) (Price 2012, eq. 28).
    ps.omega[i] = 1.0 + h / (D * acc.rho) * acc.drho_dh;
    if (i < ps.neighbours.size()) ps.neighbours[i] = acc.count;
    const double f = acc.rho - rho_h, fp = acc.drho_dh + D * rho_h / h;
    // Newton's step where f' > 0. Without a neighbour within the support the root lies beyond
    // the nearest one, farther than the support, and Newton on the self term alone grows h by
    // only 1 + 1/D per pass (a particle 10^6 h out took over 50 passes in 3D): the largest step
    // instead. Where f' <= 0 (Omega <= 0: a close pair whose two self terms outweigh the
    // density h stands for, f > 0 down to its tiny root) Newton would step away from the root,
    // and the fixed point h = eta (m / rho_sum)^(1/D) took a tenth off per pass: the largest
    // step toward it, by the sign of f, until the bracket below takes over.
    double next = acc.count == 0 ? 2.0 * h : fp > 0.0 ? h - f / fp : f > 0.0 ? 0.5 * h : 2.0 * h;
    next = std::clamp(next, 0.5 * h, 2.0 * h);
    if (!below.empty()) {
      (f < 0.0 ? below[i] : above[i]) = h;
      const double lo = std::min(below[i], above[i]), hi = std::max(below[i], above[i]);
      // (A step within the tolerance is kept: it ends the particle's passes.)
      if (lo > 0.0 && !(next > lo && next < hi) && std::abs(next - h) > tolerance * h)
        next = 0.5 * (lo + hi);
    }
    const bool moves = std::abs(next - h) > tolerance * h;
    if (moves) ps.h[i] = next, ++red.moved;
    if (!moved.empty()) moved[i] = moves;
    red.h_max = std::max(red.h_max, ps.h[i]);
  }
};

// The forces with each particle's own h (Price 2012, eqs. 34, 35 and 37; Springel & Hernquist
// 2002, eqs. 7 and 9): a_i = -sum_j m_j [P_i / (Omega_i rho_i^2) grad_i W_ij(h_i) + P_j /
// (Omega_j rho_j^2) grad_i W_ij(h_j) + Pi_ij grad_i Wbar_ij], with Monaghan's artificial
// viscosity Pi_ij (ArtificialViscosity, mu_ij with hbar = (h_i + h_j) / 2: Monaghan 1992, ARA&A
// 30, eq. 4.2) on the mean of the two gradients, grad Wbar = (grad W(h_i) + grad W(h_j)) / 2;
// d rho_i / dt = (1 / Omega_i) sum_j m_j v_ij . grad_i W_ij(h_i) (eq. 34, a diagnostic: the
// density is summed). With an ideal gas, du_i/dt = P_i / (Omega_i rho_i^2) sum_j m_j v_ij .
// grad_i W_ij(h_i) + sum_j m_j (Pi_ij / 2) v_ij . grad_i Wbar_ij, plus the artificial
// conductivity of EnergyEquation on grad Wbar. The neighbours are every particle within the
// pass's radius or the target's own support, whichever is larger, and those whose own support
// is wider still (found from their side: WidePairs), each pair weighed with both supports.
template <int D, SmoothingKernel K>
struct AdaptiveForces {
  ParticleSet<D>& ps;
  std::span<const Vec<D>> vel;
  K kernel;
  ArtificialViscosity viscosity{};
  EnergyEquation energy{};
  double cell_radius = 0.0;  // the pass's radius: the wider particles' pairs come from their side
  // MomentumAndContinuity's extremes, and the pairs the pass evaluated (within its search:
  // what the cells' size costs).
  struct Reduction : MomentumAndContinuity<D, K>::Reduction {
    std::int64_t evaluated = 0;
    void merge(const Reduction& o) {
      MomentumAndContinuity<D, K>::Reduction::merge(o);
      evaluated += o.evaluated;
    }
  };
  Reduction total{};

  double search_radius(std::size_t i) const { return std::max(K::support * ps.h[i], cell_radius); }

  struct Acc {
    Vec<D> a{}, v{};
    double drho = 0.0, du = 0.0, mu = 0.0;
    double r2_min = std::numeric_limits<double>::infinity();
    std::int64_t evaluated = 0;
    double rho = 0.0, p_term = 0.0, p = 0.0, cs = 0.0, h = 0.0, u = 0.0;
  };
  Acc begin(std::size_t i) const {
    Acc acc;
    acc.v = vel[i], acc.rho = ps.rho[i], acc.p = ps.p[i], acc.cs = ps.cs[i], acc.h = ps.h[i];
    acc.p_term = acc.p / (ps.omega[i] * acc.rho * acc.rho);
    if (energy.active()) acc.u = ps.u[i];
    return acc;
  }
  void pairs(Acc& acc, std::size_t, const NeighbourBatch<D>& b) const {
    if (energy.active())
      pairs_impl<true>(acc, b);
    else
      pairs_impl<false>(acc, b);
  }
  // One loop over the batch that the compiler vectorises (`omp simd`, the neighbours' values
  // gathered; the pair-by-pair test holds it to Price's equations).
  template <bool Thermal>
  void pairs_impl(Acc& acc, const NeighbourBatch<D>& b) const {
    const double alpha = viscosity.alpha, beta = viscosity.beta, alpha_u = energy.conductivity;
    const double inv_gm1 = Thermal ? 1.0 / (energy.gamma - 1.0) : 0.0;
    const Vec<D>* __restrict v = vel.data();
    const double* __restrict hh = ps.h.data();
    const double* __restrict rho = ps.rho.data();
    const double* __restrict p = ps.p.data();
    const double* __restrict om = ps.omega.data();
    const double* __restrict cs = ps.cs.data();
    const double* __restrict m = ps.m.data();
    const double* __restrict bdx[D];
    for (int c = 0; c < D; ++c) bdx[c] = b.dx[c].data();
    const double* __restrict br2 = b.r2.data();
    const std::uint32_t* __restrict bj = b.j.data();
    const double h_i = acc.h, rho_i = acc.rho, p_i = acc.p, cs_i = acc.cs, pt_i = acc.p_term,
                 u_i = acc.u, reach_i2 = K::support * K::support * h_i * h_i;
    double vi[D];
    for (int c = 0; c < D; ++c) vi[c] = acc.v[c];
    double a0 = 0.0, a1 = 0.0, a2 = 0.0, drho = 0.0, du = 0.0, mu_max = acc.mu, r2min = acc.r2_min;
    const std::size_t count = b.n;
#pragma omp simd reduction(+ : a0, a1, a2, drho, du) reduction(max : mu_max) reduction(min : r2min)
    for (std::size_t k = 0; k < count; ++k) {
      const std::uint32_t j = bj[k];
      const double r2 = br2[k], r = std::sqrt(r2), h_j = hh[j];
      // grad_i W_ij(h) = x_ij dW/dr / r; 0 for two particles on one point (no direction).
      const double inv_r = r2 > 0.0 ? 1.0 / r : 0.0;
      const double fw_i = kernel.derivative(r, h_i) * inv_r;
      const double fw_j = kernel.derivative(r, h_j) * inv_r;
      const double fw_bar = 0.5 * (fw_i + fw_j);
      double vr = 0.0;
      for (int c = 0; c < D; ++c) vr += (vi[c] - v[j][c]) * bdx[c][k];
      const double rho_j = rho[j], m_j = m[j], p_j = p[j];
      const double p_term_j = p_j / (om[j] * rho_j * rho_j);
      const double hbar = 0.5 * (h_i + h_j), rbar = 0.5 * (rho_i + rho_j);
      const double mu = vr < 0.0 ? hbar * vr / (r2 + 0.01 * hbar * hbar) : 0.0;
      const double visc = (-alpha * 0.5 * (cs_i + cs[j]) * mu + beta * mu * mu) / rbar;
      const double fa = -m_j * (pt_i * fw_i + p_term_j * fw_j + visc * fw_bar);
      a0 += fa * bdx[0][k];
      if constexpr (D > 1) a1 += fa * bdx[1][k];
      if constexpr (D > 2) a2 += fa * bdx[2][k];
      drho += m_j * vr * fw_i;
      if constexpr (Thermal) {
        const double u_j = p_j / rho_j * inv_gm1;  // ghosts carry p and rho, not u
        const double vsig = std::sqrt(std::abs(p_i - p_j) / rbar);
        du += m_j * (pt_i * vr * fw_i + 0.5 * visc * vr * fw_bar +
                     alpha_u * vsig * (u_i - u_j) / rbar * r * fw_bar);
      }
      // The time step's and the pairing's extremes over the pairs that interact (within either
      // support), not over whatever else the search brought (that depends on the cells' size).
      const double reach_j = K::support * h_j;
      const bool within = r2 < std::max(reach_i2, reach_j * reach_j);
      mu_max = std::max(mu_max, within ? -mu : 0.0);
      // (the largest finite value, not infinity, in the select: see MomentumAndContinuity)
      r2min = std::min(r2min, within ? r2 : std::numeric_limits<double>::max());
    }
    acc.a[0] += a0;
    if constexpr (D > 1) acc.a[1] += a1;
    if constexpr (D > 2) acc.a[2] += a2;
    acc.drho += drho, acc.du += du, acc.mu = mu_max;
    acc.evaluated += static_cast<std::int64_t>(count);
    if (r2min < std::numeric_limits<double>::max()) acc.r2_min = r2min;  // else none interacted
  }
  void finish(std::size_t i, const Acc& acc, Reduction& red) const {
    ps.a[i] = acc.a;
    ps.drho[i] = acc.drho / ps.omega[i];
    if (energy.active()) ps.du[i] = acc.du;
    Reduction mine;
    mine.mu_max = acc.mu, mine.r2_min = acc.r2_min, mine.evaluated = acc.evaluated;
    mine.paired = MomentumAndContinuity<D, K>::is_paired(acc.r2_min, ps.m[i] / acc.rho) ? 1 : 0;
    red.merge(mine);
  }
};

}  // namespace sph
